//! The onboard pipeline's bad-input corpus: each bad message gives exactly one warning, with
//! its exact text naming topic and stamp; nothing is mapped from it; the pipeline keeps
//! running (the good message after it is used).

use bags::{
    CameraInfo, CompressedImage, Header, Image, Odometry, PointCloud2, PointField, TfMessage,
    TransformStamped,
};
use mapping::pipeline::{
    FrameDetections, OnboardPipeline, PipelineConfig, PipelineStats, SensorMessage,
};

const T0: u64 = 1_000_000_000;
const W: u32 = 64;
const H: u32 = 48;

fn info(frame: &str, w: u32, h: u32, fx: f64) -> CameraInfo {
    CameraInfo {
        header: Header::new(frame, T0),
        width: w,
        height: h,
        k: [
            fx,
            0.0,
            w as f64 / 2.0,
            0.0,
            fx,
            h as f64 / 2.0,
            0.0,
            0.0,
            1.0,
        ],
        ..Default::default()
    }
}

fn odom(t: u64) -> Odometry {
    let mut o = Odometry {
        header: Header::new("odom", t),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    o.pose.orientation.w = 1.0;
    o
}

/// base_link → camera: 1 m up, optical axes (z forward = base x).
fn camera_tf() -> TfMessage {
    let mut t = TransformStamped {
        header: Header::new("base_link", 0),
        child_frame_id: "camera".into(),
        ..Default::default()
    };
    t.transform.translation.z = 1.0;
    t.transform.rotation = bags::Quaternion {
        x: -0.5,
        y: 0.5,
        z: -0.5,
        w: 0.5,
    };
    TfMessage {
        transforms: vec![t],
    }
}

fn depth(frame: &str, t: u64, w: u32, h: u32, encoding: &str) -> Image {
    let bpp = if encoding == "16UC1" { 2 } else { 3 };
    let mut data = Vec::new();
    for _ in 0..w * h {
        if encoding == "16UC1" {
            data.extend(2000u16.to_le_bytes()); // a wall 2 m ahead
        } else {
            data.extend([0u8; 3]);
        }
    }
    Image {
        header: Header::new(frame, t),
        width: w,
        height: h,
        encoding: encoding.into(),
        step: w * bpp,
        data: data.into(),
        ..Default::default()
    }
}

fn color(frame: &str, t: u64, w: u32, h: u32, encoding: &str) -> Image {
    Image {
        header: Header::new(frame, t),
        width: w,
        height: h,
        encoding: encoding.into(),
        step: w * 3,
        data: vec![90u8; (w * h * 3) as usize].into(),
        ..Default::default()
    }
}

fn cloud(fields: &[&str], t: u64) -> PointCloud2 {
    let fields: Vec<PointField> = fields
        .iter()
        .enumerate()
        .map(|(i, n)| PointField {
            name: n.to_string(),
            offset: 4 * i as u32,
            datatype: 7,
            count: 1,
        })
        .collect();
    let step = 4 * fields.len() as u32;
    PointCloud2 {
        header: Header::new("camera", t),
        height: 1,
        width: 2,
        point_step: step,
        row_step: 2 * step,
        data: vec![0u8; 2 * step as usize].into(),
        fields,
        ..Default::default()
    }
}

/// A pipeline with odometry for 0..3 s, the camera extrinsic and both calibrations.
fn ready(with_infos: bool) -> OnboardPipeline {
    let mut p = OnboardPipeline::new(PipelineConfig {
        detection_period: 0.0,
        ..PipelineConfig::default()
    })
    .unwrap();
    for k in 0..=30u64 {
        let t = T0 + k * 100_000_000;
        p.push("/odom", t, SensorMessage::Odometry(odom(t)));
    }
    p.push("/tf_static", 0, SensorMessage::TfStatic(camera_tf()));
    if with_infos {
        p.push(
            "/color/info",
            T0,
            SensorMessage::ColorInfo(info("camera", W, H, 50.0)),
        );
        p.push(
            "/depth/info",
            T0,
            SensorMessage::DepthInfo(info("camera", W, H, 50.0)),
        );
    }
    p
}

/// (case, calibrations given, bad message (topic, message), expected warning)
fn corpus() -> Vec<(
    &'static str,
    bool,
    &'static str,
    SensorMessage,
    &'static str,
)> {
    let t = T0 + 500_000_000;
    let jpeg = CompressedImage {
        header: Header::new("camera", t),
        format: "jpeg".into(),
        data: vec![0xff, 0xd8, 0xff, 0x00, 1, 2, 3].into(),
    };
    let tiff = CompressedImage {
        header: Header::new("camera", t),
        format: "tiff".into(),
        data: vec![1, 2, 3].into(),
    };
    vec![
        (
            "colour image without CameraInfo",
            false,
            "/color",
            SensorMessage::ColorImage(color("camera", t, W, H, "rgb8")),
            "/color at 1500000000 ns: no CameraInfo for the colour camera yet; frame not mapped",
        ),
        (
            "depth image without CameraInfo",
            false,
            "/depth",
            SensorMessage::DepthImage(depth("camera", t, W, H, "16UC1")),
            "/depth at 1500000000 ns: no CameraInfo for the depth camera yet; depth not mapped",
        ),
        (
            "depth of another size than its CameraInfo",
            true,
            "/depth",
            SensorMessage::DepthImage(depth("camera", t, 32, 20, "16UC1")),
            "/depth at 1500000000 ns: depth image is 32x20 but its CameraInfo says 64x48; depth not mapped",
        ),
        (
            "colour of another size than its CameraInfo",
            true,
            "/color",
            SensorMessage::ColorImage(color("camera", t, 32, 24, "rgb8")),
            "/color at 1500000000 ns: image is 32x24 but its CameraInfo says 64x48; frame not mapped",
        ),
        (
            "unknown colour encoding",
            true,
            "/color",
            SensorMessage::ColorImage(color("camera", t, W, H, "yuv422")),
            "/color at 1500000000 ns: Image (yuv422): unsupported encoding \"yuv422\"; frame not mapped",
        ),
        (
            "colour encoding on the depth topic",
            true,
            "/depth",
            SensorMessage::DepthImage(depth("camera", t, W, H, "rgb8")),
            "/depth at 1500000000 ns: encoding \"rgb8\" is not a depth encoding (16UC1 millimetres, 32FC1 metres); depth not mapped",
        ),
        (
            "compressed bytes that are no image",
            true,
            "/color/compressed",
            SensorMessage::ColorCompressed(jpeg),
            "/color/compressed at 1500000000 ns: CompressedImage (jpeg): 7 bytes do not decode: ",
        ),
        (
            "compressed format neither JPEG nor PNG",
            true,
            "/color/compressed",
            SensorMessage::ColorCompressed(tiff),
            "/color/compressed at 1500000000 ns: format \"tiff\" is not JPEG or PNG; frame not mapped",
        ),
        (
            "TF gap: stamp far past the odometry",
            true,
            "/depth",
            SensorMessage::DepthImage(depth("camera", T0 + 9_000_000_000, W, H, "16UC1")),
            "/depth at 10000000000 ns: no pose for frame \"camera\" in \"odom\": lookup of \"odom\"<-\"base_link\" at 10000000000 ns: extrapolation of 6000000000 ns beyond the data (1000000000..4000000000 ns) exceeds the limit of 500000000 ns; not mapped",
        ),
        (
            "TF gap: unknown camera frame",
            true,
            "/color",
            SensorMessage::ColorImage(color("ghost", t, W, H, "rgb8")),
            "/color at 1500000000 ns: no pose for frame \"ghost\" in \"odom\": unknown frame \"ghost\" (known frames: base_link, camera, odom); not mapped",
        ),
        (
            "cloud without x y z",
            true,
            "/points",
            SensorMessage::PointCloud(cloud(&["a", "b", "c"], t)),
            "/points at 1500000000 ns: fields are [\"a\", \"b\", \"c\"], without x y z; skipped",
        ),
        (
            "cloud whose data is short",
            true,
            "/points",
            SensorMessage::PointCloud({
                let mut c = cloud(&["x", "y", "z"], t);
                c.data = vec![0u8; 5].into();
                c
            }),
            "/points at 1500000000 ns: PointCloud2 data: 5 bytes of data, but 1×2 points with point_step 12 and row_step 24 need 24; skipped",
        ),
    ]
}

fn mapped(s: &PipelineStats) -> (usize, usize, usize) {
    (s.frames_offered, s.depth_scans, s.batches)
}

#[test]
fn bad_messages_warn_with_topic_and_stamp_and_map_nothing() {
    let corpus = corpus();
    assert!(corpus.len() >= 10);
    for (case, infos, topic, msg, expected) in corpus {
        let mut p = ready(infos);
        let before = mapped(p.stats());
        let is_cloud = matches!(msg, SensorMessage::PointCloud(_));
        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| p.push(topic, 0, msg)))
            .unwrap_or_else(|_| panic!("{case}: panicked"));
        let texts: Vec<String> = out.warnings.iter().map(|w| w.to_string()).collect();
        assert_eq!(texts.len(), 1, "{case}: {texts:?}");
        assert!(
            texts[0].starts_with(expected),
            "{case}:\n got  {:?}\n want {expected:?}",
            texts[0]
        );
        assert!(out.batches.is_empty(), "{case}: mapped something");
        let after = mapped(p.stats());
        assert_eq!(
            (after.0, after.1),
            (before.0, before.1),
            "{case}: something was mapped"
        );
        assert!(
            p.take_detection_frame().is_none(),
            "{case}: a frame was offered"
        );
        // The pipeline keeps running: a good depth image + colour frame after it are used
        // (a cloud, even a bad one, makes the LiDAR the free-space source).
        let mut p = if infos { p } else { ready(true) };
        let t = T0 + 2_000_000_000;
        let out = p.push(
            "/depth",
            t,
            SensorMessage::DepthImage(depth("camera", t, W, H, "16UC1")),
        );
        assert!(out.warnings.is_empty(), "{case}: {:?}", out.warnings);
        if !is_cloud {
            assert_eq!(p.stats().depth_scans, 1, "{case}");
        }
        let out = p.push(
            "/color",
            t,
            SensorMessage::ColorImage(color("camera", t, W, H, "rgb8")),
        );
        assert!(out.warnings.is_empty(), "{case}: {:?}", out.warnings);
        let f = p
            .take_detection_frame()
            .unwrap_or_else(|| panic!("{case}: no frame offered"));
        assert_eq!(f.stamp_ns, t);
    }
}

#[test]
fn detections_for_a_frame_never_offered_are_a_warning() {
    let mut p = ready(true);
    let out = p.add_detections(FrameDetections {
        stamp_ns: 42,
        ..Default::default()
    });
    let texts: Vec<String> = out.warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(
        texts,
        [
            "detections at 42 ns: no frame waits for detections at this stamp (never offered, or dropped as stale); ignored"
        ]
    );
}
