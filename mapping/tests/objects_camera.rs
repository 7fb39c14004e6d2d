//! Camera-side glue: `CameraView` (which map points a camera sees), the map ← camera
//! transform of localised detections, and the real TUM RGB-D frame through detector →
//! depth → tracker → object nodes.

mod common;

use mapping::objects::{
    AlwaysClear, CameraView, MapperConfig, ObjectMapper, Tracker, TrackerConfig,
    observations_from_detections,
};
use models::localize::{
    DepthImage, Intrinsics, LocalizeOptions, LocalizedDetection, Pose, localize_detections,
};
use models::{DetectOptions, Detection, Detector, SessionOptions, Yolox};
use semantic_map::{DeltaBatch, DeltaOp, Node, SemanticMap};

/// Camera optical frame (x right, y down, z forward) looking along map +x from (1, 2, 0.5).
fn map_from_camera() -> Pose {
    Pose {
        rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
        translation: [1.0, 2.0, 0.5],
    }
}

#[test]
fn camera_view_and_frames() {
    let view = CameraView::new(map_from_camera(), Intrinsics::TUM, 640, 480);
    let ahead = [4.0, 2.0, 0.5];
    let p = view.point_in_camera(ahead);
    assert!((p[0]).abs() < 1e-12 && (p[1]).abs() < 1e-12 && (p[2] - 3.0).abs() < 1e-12);
    // point_in_camera inverts map_from_camera.
    let q = map_from_camera().apply([0.3, -0.2, 2.5]);
    let back = view.point_in_camera(q);
    for (a, b) in back.iter().zip([0.3, -0.2, 2.5]) {
        assert!((a - b).abs() < 1e-12);
    }
    assert!(view.contains(ahead));
    assert!(!view.contains([-2.0, 2.0, 0.5]), "behind");
    assert!(!view.contains([20.0, 2.0, 0.5]), "beyond max_range");
    assert!(!view.contains([2.0, 6.0, 0.5]), "outside the image");
}

#[test]
fn localized_detections_become_map_observations() {
    let det = |label: &str, z: Option<f64>| LocalizedDetection {
        detection: Detection {
            label: label.into(),
            class: label.into(),
            score: 0.7,
            box_xyxy: [0.0, 0.0, 10.0, 10.0],
        },
        position_camera: z.map(|z| [0.0, 0.0, z]),
        position_map: None,
        depth_stats: None,
    };
    let obs = observations_from_detections(
        &[det("chair", Some(2.0)), det("bottle", None)],
        &map_from_camera(),
        0.03,
    );
    assert_eq!(obs.len(), 1, "no depth: skipped");
    assert_eq!(obs[0].label, "chair");
    assert_eq!(obs[0].point_in_map, [3.0, 2.0, 0.5]);
    assert_eq!(obs[0].sigma, Some([0.06; 3]));
}

#[test]
fn tum_frame_to_object_nodes() {
    let (Some(color), Some(depth), Some(dir)) = (
        common::shared("rgbd/TUM_color.png"),
        common::shared("rgbd/TUM_depth.png"),
        common::shared("models/yolox"),
    ) else {
        return;
    };
    if let Err(e) = models::runtime::environment() {
        eprintln!("SKIPPED: ONNX Runtime not available: {e}");
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        return;
    }
    let image = models::imaging::load_image(&color).unwrap();
    let depth = DepthImage::load_png(&depth, 1.0 / 5000.0).unwrap();
    let mut yolox = Yolox::from_dir(&dir, &SessionOptions::default()).unwrap();
    let labels = vec!["chair".to_string(), "bottle".to_string()];
    let found = yolox
        .detect(&image, &labels, &DetectOptions::default())
        .unwrap();
    let localized = localize_detections(
        &found.detections,
        image.dimensions(),
        &depth,
        &Intrinsics::TUM,
        None,
        &LocalizeOptions::default(),
    )
    .unwrap();
    let pose = map_from_camera();
    let obs = observations_from_detections(&localized, &pose, 0.03);
    assert!(obs.len() >= 4, "{obs:?}");
    // The same frame eight times, with the camera's view for misses. Bottles 0.18 m apart
    // keep swapped hypotheses alive; ids come once 95 % of the probability agrees.
    let view = CameraView::new(pose, Intrinsics::TUM, 640, 480);
    let mut tracker = Tracker::new(TrackerConfig::default(), &labels).unwrap();
    for i in 0..8 {
        tracker
            .update_in_view(i as f64 * 0.1, &obs, &|p| view.contains(p))
            .unwrap();
    }
    let tracks = tracker.tracks();
    for t in &tracks {
        println!(
            "track {} {} {:.2?} hits {}",
            t.id, t.label, t.point_in_map, t.hits
        );
    }
    assert_eq!(tracks.len(), obs.len(), "one track per localised detection");
    let mut map = SemanticMap::new();
    let mut add = DeltaBatch::new("jackal_1_regions", 1, 0.0);
    add.ops.push(DeltaOp::AddNodes(vec![
        Node::region("ground_0", 1.0, 2.0),
        Node::region("ground_1", 4.0, 2.0),
    ]));
    map.apply(&add).unwrap();
    let mut mapper = ObjectMapper::new("jackal_1", 1, MapperConfig::default()).unwrap();
    let batch = mapper
        .update(&map, &tracks, 0.8, &AlwaysClear)
        .unwrap()
        .unwrap();
    map.apply(&batch).unwrap();
    println!("{}", semantic_map::render::render_batch(&batch));
    assert!(map.contains("discovered_chair_0") && map.contains("discovered_chair_1"));
    assert!(map.contains("discovered_bottle_0"));
    for o in map.objects() {
        assert_eq!(map.regions_seeing(&o.name).unwrap().len(), 1, "{}", o.name);
        // In front of the camera (map +x), 1.5–3 m away.
        assert!(o.position.x > 2.4 && o.position.x < 4.1, "{o:?}");
    }
}
