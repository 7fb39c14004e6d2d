//! Sample messages of every supported type, shared by the round-trip tests.
#![allow(dead_code)]

use bags::msgs::{MARKER_SPHERE, MARKER_TEXT_VIEW_FACING};
use bags::*;

pub fn header(t: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_nanos(t),
        frame_id: frame.into(),
    }
}

pub fn cloud(t: u64) -> PointCloud2 {
    // x y z float32, padding, intensity uint16, ring uint8: point_step 20, one NaN point.
    let fields = vec![
        PointField {
            name: "x".into(),
            offset: 0,
            datatype: 7,
            count: 1,
        },
        PointField {
            name: "y".into(),
            offset: 4,
            datatype: 7,
            count: 1,
        },
        PointField {
            name: "z".into(),
            offset: 8,
            datatype: 7,
            count: 1,
        },
        PointField {
            name: "intensity".into(),
            offset: 16,
            datatype: 4,
            count: 1,
        },
        PointField {
            name: "ring".into(),
            offset: 18,
            datatype: 2,
            count: 1,
        },
    ];
    let mut data = Vec::new();
    for i in 0..6u32 {
        let x = if i == 3 { f32::NAN } else { i as f32 * 0.5 };
        data.extend_from_slice(&x.to_le_bytes());
        data.extend_from_slice(&(-(i as f32)).to_le_bytes());
        data.extend_from_slice(&1.25f32.to_le_bytes());
        data.extend_from_slice(&[0xAA; 4]);
        data.extend_from_slice(&(100 + i as u16).to_le_bytes());
        data.push(i as u8);
        data.push(0);
    }
    PointCloud2 {
        header: header(t, "velodyne"),
        height: 2,
        width: 3,
        fields,
        is_bigendian: false,
        point_step: 20,
        row_step: 60,
        data: data.into(),
        is_dense: false,
    }
}

pub fn scan(t: u64) -> LaserScan {
    LaserScan {
        header: header(t, "laser"),
        angle_min: -1.5,
        angle_max: 1.5,
        angle_increment: 0.5,
        time_increment: 0.001,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 30.0,
        ranges: vec![1.0, 2.0, f32::INFINITY, 4.0, 5.0, 6.0, 7.0],
        intensities: vec![],
    }
}

pub fn image(t: u64) -> Image {
    Image {
        header: header(t, "camera"),
        height: 2,
        width: 2,
        encoding: "bgr8".into(),
        is_bigendian: 0,
        step: 8,
        data: vec![1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0].into(),
    }
}

pub fn depth(t: u64) -> Image {
    Image {
        header: header(t, "camera"),
        height: 1,
        width: 2,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: 4,
        data: vec![0xE8, 0x03, 0xD0, 0x07].into(),
    }
}

pub fn png(t: u64) -> CompressedImage {
    let img = image::RgbImage::from_fn(4, 3, |x, y| image::Rgb([x as u8 * 60, y as u8 * 80, 7]));
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).unwrap();
    CompressedImage {
        header: header(t, "camera"),
        format: "png".into(),
        data: buf.into_inner().into(),
    }
}

pub fn camera_info(t: u64) -> CameraInfo {
    CameraInfo {
        header: header(t, "camera"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![0.1, -0.2, 0.0, 0.0, 0.01],
        k: [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            525.0, 0.0, 319.5, 0.0, 0.0, 525.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest {
            x_offset: 1,
            y_offset: 2,
            height: 3,
            width: 4,
            do_rectify: true,
        },
    }
}

pub fn pose(x: f64) -> Pose {
    Pose {
        position: Point { x, y: 2.0, z: 3.0 },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.38268343236508984,
            w: 0.9238795325112867,
        },
    }
}

pub fn odometry(t: u64) -> Odometry {
    let mut cov = [0.0; 36];
    cov[0] = 0.01;
    cov[35] = 0.02;
    Odometry {
        header: header(t, "odom"),
        child_frame_id: "base_link".into(),
        pose: pose(t as f64 * 1e-9),
        pose_covariance: cov,
        twist: Twist {
            linear: Vector3 {
                x: 1.0,
                y: 0.0,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.1,
            },
        },
        twist_covariance: cov,
    }
}

pub fn tf(t: u64) -> TfMessage {
    TfMessage {
        transforms: vec![TransformStamped {
            header: header(t, "odom"),
            child_frame_id: "base_link".into(),
            transform: Transform {
                translation: Vector3 {
                    x: t as f64 * 1e-9,
                    y: 0.0,
                    z: 0.0,
                },
                rotation: Quaternion::default(),
            },
        }],
    }
}

pub fn navsat(t: u64) -> NavSatFix {
    NavSatFix {
        header: header(t, "gps"),
        status: 0,
        service: 1,
        latitude: 39.95,
        longitude: -75.19,
        altitude: 12.5,
        position_covariance: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 4.0],
        position_covariance_type: 2,
    }
}

pub fn imu(t: u64) -> Imu {
    Imu {
        header: header(t, "imu"),
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
        orientation_covariance: [0.1; 9],
        angular_velocity: Vector3 {
            x: 0.01,
            y: 0.02,
            z: 0.03,
        },
        angular_velocity_covariance: [0.2; 9],
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.81,
        },
        linear_acceleration_covariance: [0.3; 9],
    }
}

pub fn pose_stamped(t: u64) -> PoseStamped {
    PoseStamped {
        header: header(t, "map"),
        pose: pose(1.5),
    }
}

pub fn markers(t: u64) -> MarkerArray {
    MarkerArray {
        markers: vec![
            Marker {
                header: header(t, "map"),
                ns: "regions".into(),
                id: 1,
                marker_type: MARKER_SPHERE,
                pose: pose(0.0),
                scale: Vector3 {
                    x: 1.0,
                    y: 1.0,
                    z: 1.0,
                },
                color: ColorRgba {
                    r: 0.1,
                    g: 0.5,
                    b: 0.9,
                    a: 1.0,
                },
                ..Default::default()
            },
            Marker {
                header: header(t, "map"),
                ns: "labels".into(),
                id: 2,
                marker_type: MARKER_TEXT_VIEW_FACING,
                text: "kitchen".into(),
                points: vec![Point {
                    x: 1.0,
                    y: 2.0,
                    z: 0.0,
                }],
                colors: vec![ColorRgba::default()],
                ..Default::default()
            },
        ],
    }
}
