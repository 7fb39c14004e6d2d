//! Georegistration: ENU frame, poses from NavSatFix + Imu, intrinsics, pixel → ground, and
//! bad input (missing GPS, poses far from the origin, bad attitude, rays above the horizon).

use bags::{CameraInfo, Header, Imu, NavSatFix, Quaternion, Time};
use mapping::uav::UavError;
use mapping::uav::geo::{
    CameraPose, DEFAULT_MAX_RANGE_M, EnuOrigin, Georegistration, Intrinsics, attitude_at,
    body_from_camera_nadir, enu_from_body_of, fix_at, georegister_at,
};
use nalgebra::{UnitQuaternion, Vector3};

fn origin() -> EnuOrigin {
    EnuOrigin::new(36.1423377, -115.2338076, 600.0).unwrap()
}

fn fix(lat: f64, lon: f64, alt: f64, t: f64) -> NavSatFix {
    NavSatFix {
        header: Header {
            stamp: Time::from_nanos((t * 1e9) as u64),
            frame_id: "gps".into(),
        },
        latitude: lat,
        longitude: lon,
        altitude: alt,
        ..Default::default()
    }
}

#[test]
fn enu_round_trip_and_scale() {
    let o = origin();
    let p = Vector3::new(350.0, -420.0, 120.0);
    let (lat, lon, alt) = o.geodetic_from_enu(&p);
    let back = o.enu_from_geodetic(lat, lon, alt);
    assert!((back - p).norm() < 1e-6, "{back:?}");
    // One arc-second of latitude is about 30.8 m here; of longitude about 25.0 m.
    let north = o.enu_from_geodetic(o.lat_deg + 1.0 / 3600.0, o.lon_deg, o.alt_m);
    let east = o.enu_from_geodetic(o.lat_deg, o.lon_deg + 1.0 / 3600.0, o.alt_m);
    assert!(
        (north.y - 30.82).abs() < 0.05 && north.x.abs() < 1e-6,
        "{north:?}"
    );
    assert!(
        (east.x - 24.98).abs() < 0.05 && east.y.abs() < 0.01,
        "{east:?}"
    );
}

#[test]
fn nadir_pixel_to_ground() {
    let k = Intrinsics::from_hfov(640, 480, 60.0).unwrap();
    let geo = Georegistration {
        intrinsics: k,
        pose: CameraPose::nadir(Vector3::new(100.0, -50.0, 120.0), 0.0),
        ground_z: 0.0,
    };
    // Centre pixel is straight below.
    let c = geo.ground_from_pixel("t", [320.0, 240.0]).unwrap();
    assert!((c[0] - 100.0).abs() < 1e-9 && (c[1] + 50.0).abs() < 1e-9);
    // Heading east, the image top points east and the image right points south.
    let top = geo.ground_from_pixel("t", [320.0, 0.0]).unwrap();
    let right = geo.ground_from_pixel("t", [640.0, 240.0]).unwrap();
    assert!(
        top[0] > 100.0 + 40.0 && (top[1] + 50.0).abs() < 1e-9,
        "{top:?}"
    );
    assert!(
        right[1] < -50.0 - 60.0 && (right[0] - 100.0).abs() < 1e-9,
        "{right:?}"
    );
    // Half-width on the ground is altitude × tan(30°).
    assert!(((-50.0 - right[1]) - 120.0 * (30f64).to_radians().tan()).abs() < 1e-6);
    // Round trip through the projection.
    let px = geo.pixel_from_ground([110.0, -60.0]).unwrap();
    let g = geo.ground_from_pixel("t", px).unwrap();
    assert!((g[0] - 110.0).abs() < 1e-9 && (g[1] + 60.0).abs() < 1e-9);
    // Heading west flips the image.
    let west = Georegistration {
        pose: CameraPose::nadir(Vector3::new(100.0, -50.0, 120.0), std::f64::consts::PI),
        ..geo
    };
    let top_w = west.ground_from_pixel("t", [320.0, 0.0]).unwrap();
    assert!(top_w[0] < 100.0 - 40.0);
}

#[test]
fn oblique_camera_and_horizon() {
    let k = Intrinsics::from_hfov(640, 480, 60.0).unwrap();
    // Pitch the body 30° nose-down... i.e. the nadir camera tilts 30° forward (towards east).
    let enu_from_body = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -30f64.to_radians());
    let pose = CameraPose {
        enu_from_camera: enu_from_body.to_rotation_matrix() * body_from_camera_nadir(),
        position_enu: Vector3::new(0.0, 0.0, 100.0),
    };
    let geo = Georegistration {
        intrinsics: k,
        pose,
        ground_z: 0.0,
    };
    let c = geo.ground_from_pixel("oblique", [320.0, 240.0]).unwrap();
    // Tilting a downward camera about y by −30° moves the view to the west or east by
    // 100 × tan 30°.
    assert!(
        (c[0].abs() - 100.0 * 30f64.to_radians().tan()).abs() < 1e-6,
        "{c:?}"
    );
    assert!(c[1].abs() < 1e-9);
    // A camera looking at the horizon: its upper rows never meet the ground.
    let level = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -90f64.to_radians());
    let geo = Georegistration {
        pose: CameraPose {
            enu_from_camera: level.to_rotation_matrix() * body_from_camera_nadir(),
            position_enu: Vector3::new(0.0, 0.0, 100.0),
        },
        ..geo
    };
    let mut above = 0;
    for v in [0.0, 240.0, 480.0] {
        match geo.ground_from_pixel("level", [320.0, v]) {
            Err(UavError::NoGroundIntersection { what, .. }) => {
                assert_eq!(what, "level");
                above += 1;
            }
            Ok(_) => {}
            Err(e) => panic!("{e}"),
        }
    }
    assert!(above >= 1);
}

#[test]
fn intrinsics_from_camera_info() {
    let mut info = CameraInfo {
        width: 640,
        height: 480,
        k: [500.0, 0.0, 319.5, 0.0, 502.0, 239.5, 0.0, 0.0, 1.0],
        p: [
            490.0, 0.0, 320.0, 0.0, 0.0, 491.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        d: vec![0.0; 5],
        ..Default::default()
    };
    let k = Intrinsics::from_camera_info(&info).unwrap();
    assert_eq!((k.fx, k.fy, k.cx, k.cy), (500.0, 502.0, 320.0, 240.0));
    info.d[0] = -0.2;
    let k = Intrinsics::from_camera_info(&info).unwrap();
    assert_eq!(
        (k.fx, k.fy),
        (490.0, 491.0),
        "distorted: the rectified P is used"
    );
    info.p = [0.0; 12];
    let e = Intrinsics::from_camera_info(&info).unwrap_err().to_string();
    assert!(e.contains("focal lengths"), "{e}");
    info.width = 0;
    assert!(Intrinsics::from_camera_info(&info).is_err());
}

#[test]
fn pose_from_fix_and_imu() {
    let o = origin();
    let target = Vector3::new(200.0, -150.0, 120.0);
    let (lat, lon, alt) = o.geodetic_from_enu(&(target + Vector3::new(0.0, 0.0, o.alt_m) * 0.0));
    let imu = Imu {
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: (0.25f64).sin(),
            w: (0.25f64).cos(),
        },
        ..Default::default()
    };
    let q = enu_from_body_of(&imu).unwrap();
    let pose = CameraPose::from_fix(
        &o,
        &fix(lat, lon, alt, 1.0),
        &q,
        &body_from_camera_nadir(),
        DEFAULT_MAX_RANGE_M,
    )
    .unwrap();
    assert!((pose.position_enu - target).norm() < 1e-6);
    let expected = CameraPose::nadir(target, 0.5);
    assert!((pose.enu_from_camera.matrix() - expected.enu_from_camera.matrix()).norm() < 1e-9);
}

#[test]
fn missing_gps_is_an_error_naming_the_stamp() {
    let o = origin();
    let q = UnitQuaternion::identity();
    let mut f = fix(36.14, -115.23, 700.0, 12.5);
    f.status = -1;
    let e = CameraPose::from_fix(&o, &f, &q, &body_from_camera_nadir(), DEFAULT_MAX_RANGE_M)
        .unwrap_err();
    assert!(matches!(e, UavError::MissingGps { .. }), "{e}");
    assert!(
        e.to_string().contains("12.500 s") && e.to_string().contains("status -1"),
        "{e}"
    );
    let mut f = fix(f64::NAN, -115.23, 700.0, 3.0);
    f.status = 0;
    let e = CameraPose::from_fix(&o, &f, &q, &body_from_camera_nadir(), DEFAULT_MAX_RANGE_M)
        .unwrap_err();
    assert!(matches!(e, UavError::MissingGps { .. }), "{e}");
    // Image stamps with no fix near them.
    let fixes = vec![
        (0.0, fix(36.14, -115.23, 700.0, 0.0)),
        (1.0, fix(36.1401, -115.23, 700.0, 1.0)),
    ];
    let mid = fix_at(&fixes, 0.5, 0.5).unwrap();
    assert!((mid.latitude - 36.14005).abs() < 1e-9, "interpolated");
    let e = fix_at(&fixes, 5.0, 0.5).unwrap_err().to_string();
    assert!(
        e.contains("image at 5.000 s") && e.contains("nearest fix is 4.000 s away"),
        "{e}"
    );
    let e = fix_at(&[], 1.0, 0.5).unwrap_err().to_string();
    assert!(e.contains("missing GPS") && e.contains("none of 0"), "{e}");
    let mut nofix = fix(36.14, -115.23, 700.0, 1.0);
    nofix.status = -1;
    assert!(fix_at(&[(1.0, nofix)], 1.0, 0.5).is_err());
}

#[test]
fn poses_far_from_the_origin_are_refused() {
    let o = origin();
    let q = UnitQuaternion::identity();
    // Half a degree north: about 55 km.
    let f = fix(o.lat_deg + 0.5, o.lon_deg, 700.0, 2.0);
    let e = CameraPose::from_fix(&o, &f, &q, &body_from_camera_nadir(), DEFAULT_MAX_RANGE_M)
        .unwrap_err();
    match &e {
        UavError::FarFromOrigin {
            distance_m,
            limit_m,
            what,
        } => {
            assert!(*distance_m > 50_000.0 && *limit_m == DEFAULT_MAX_RANGE_M);
            assert!(what.contains("2.000 s"));
        }
        other => panic!("{other}"),
    }
    assert!(
        e.to_string().contains("pick an origin near the flight"),
        "{e}"
    );
    assert!(EnuOrigin::new(95.0, 0.0, 0.0).is_err());
    assert!(EnuOrigin::new(0.0, f64::INFINITY, 0.0).is_err());
}

#[test]
fn bad_attitude_is_refused() {
    let imu = Imu {
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        },
        ..Default::default()
    };
    let e = enu_from_body_of(&imu).unwrap_err().to_string();
    assert!(e.contains("not a unit quaternion"), "{e}");
    // ROS marks "no orientation" with covariance[0] = -1.
    let mut imu = Imu::default();
    imu.orientation_covariance[0] = -1.0;
    assert!(enu_from_body_of(&imu).is_err());
}

#[test]
fn camera_below_ground_is_refused() {
    let geo = Georegistration {
        intrinsics: Intrinsics::from_hfov(64, 48, 60.0).unwrap(),
        pose: CameraPose::nadir(Vector3::new(0.0, 0.0, -1.0), 0.0),
        ground_z: 0.0,
    };
    let e = geo
        .ground_from_pixel("img 3", [32.0, 24.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("img 3") && e.contains("above the ground"), "{e}");
}

#[test]
fn georegister_an_image_stamp_from_fixes_and_attitudes() {
    let o = origin();
    let fixes: Vec<(f64, NavSatFix)> = (0..5)
        .map(|k| {
            let t = k as f64;
            let (lat, lon, alt) = o.geodetic_from_enu(&Vector3::new(10.0 * t, 0.0, 100.0));
            (t, fix(lat, lon, alt, t))
        })
        .collect();
    let att: Vec<(f64, UnitQuaternion<f64>)> = (0..5)
        .map(|k| {
            (
                k as f64,
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * k as f64),
            )
        })
        .collect();
    let q = attitude_at(&att, 2.5, 0.5).unwrap();
    assert!((q.angle() - 0.25).abs() < 1e-9, "slerp");
    let k = Intrinsics::from_hfov(64, 48, 60.0).unwrap();
    let g = georegister_at(
        &o,
        &fixes,
        &att,
        2.5,
        k,
        &body_from_camera_nadir(),
        0.0,
        0.5,
        DEFAULT_MAX_RANGE_M,
    )
    .unwrap();
    let c = g.ground_from_pixel("img", [32.0, 24.0]).unwrap();
    assert!((c[0] - 25.0).abs() < 1e-3 && c[1].abs() < 1e-3, "{c:?}");
    // An image after the last fix and attitude: missing GPS, naming the stamp.
    let e = georegister_at(
        &o,
        &fixes,
        &att,
        9.0,
        k,
        &body_from_camera_nadir(),
        0.0,
        0.5,
        DEFAULT_MAX_RANGE_M,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("missing GPS") && e.contains("9.000 s"), "{e}");
    let e = attitude_at(&[], 1.0, 0.5).unwrap_err().to_string();
    assert!(e.contains("no attitude samples"), "{e}");
}
