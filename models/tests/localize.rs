#![allow(clippy::needless_range_loop)]
mod common;

use models::localize::{
    DepthImage, Intrinsics, LocalizeOptions, Pose, Projection, localize_box, localize_box_lidar,
};
use models::{
    DetectOptions, Detector, MiniLmEmbedder, OpenVocabYolox, SessionOptions, Yolox,
    imaging::load_image,
};

const K: Intrinsics = Intrinsics::TUM;

/// A wall at 3 m with a box-shaped object at 1.5 m covering 40% of the detection box.
fn scene() -> (DepthImage, [f32; 4]) {
    let (w, h) = (640u32, 480u32);
    let mut d = vec![3.0f32; (w * h) as usize];
    let mut state = 12345u32;
    for y in 0..h {
        for x in 0..w {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let noise = ((state >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 0.02;
            let i = (y * w + x) as usize;
            if (300..380).contains(&x) && (200..300).contains(&y) {
                d[i] = 1.5 + noise;
            } else {
                d[i] = 3.0 + noise;
            }
            if (x + y) % 7 == 0 {
                d[i] = 0.0; // holes
            }
        }
    }
    // The detection box is larger than the object: background fills most of it.
    (
        DepthImage::new(w, h, d).unwrap(),
        [220.0, 130.0, 460.0, 370.0],
    )
}

#[test]
fn background_inside_the_box_does_not_win() {
    let (d, b) = scene();
    let r = localize_box(b, &d, &K, None, &LocalizeOptions::default())
        .unwrap()
        .unwrap();
    eprintln!("{r:?}");
    assert!((r.stats.depth - 1.5).abs() < 0.02, "{:?}", r.stats);
    assert!(
        r.stats.median_all > 2.5,
        "most of the box is background: {:?}",
        r.stats
    );
    assert!(r.stats.clusters >= 2);
    // Centre of the object (339.5, 249.5) back-projected at 1.5 m.
    let want = K.back_project(339.5, 249.5, 1.5);
    for i in 0..3 {
        assert!(
            (r.position_camera[i] - want[i]).abs() < 0.03,
            "{:?} vs {want:?}",
            r.position_camera
        );
    }
}

#[test]
fn pose_moves_the_point_into_the_map() {
    let (d, b) = scene();
    // Camera optical frame → map: z forward becomes x forward, camera 1 m up at (2, 3).
    let map_from_cam = Pose {
        rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
        translation: [2.0, 3.0, 1.0],
    };
    let r = localize_box(b, &d, &K, Some(&map_from_cam), &LocalizeOptions::default())
        .unwrap()
        .unwrap();
    let m = r.position_map.unwrap();
    let c = r.position_camera;
    assert!(
        (m[0] - (2.0 + c[2])).abs() < 1e-9
            && (m[1] - (3.0 - c[0])).abs() < 1e-9
            && (m[2] - (1.0 - c[1])).abs() < 1e-9
    );
    // Quaternion path: 90° about z.
    let q = Pose::from_quaternion(
        [
            0.0,
            0.0,
            std::f64::consts::FRAC_1_SQRT_2,
            std::f64::consts::FRAC_1_SQRT_2,
        ],
        [1.0, 0.0, 0.0],
    );
    let p = q.apply([1.0, 0.0, 0.0]);
    assert!((p[0] - 1.0).abs() < 1e-9 && (p[1] - 1.0).abs() < 1e-9);
    let id = q.compose(&Pose::IDENTITY);
    assert_eq!(id.apply([0.3, 0.2, 0.1]), q.apply([0.3, 0.2, 0.1]));
}

#[test]
fn bad_inputs_are_errors_or_none() {
    let (d, _) = scene();
    let o = LocalizeOptions::default();
    assert!(localize_box([10.0, 10.0, 5.0, 20.0], &d, &K, None, &o).is_err());
    assert!(localize_box([f32::NAN, 10.0, 50.0, 20.0], &d, &K, None, &o).is_err());
    assert!(localize_box([700.0, 500.0, 800.0, 600.0], &d, &K, None, &o).is_err());
    let empty = DepthImage::new(64, 64, vec![0.0; 64 * 64]).unwrap();
    assert!(
        localize_box([0.0, 0.0, 64.0, 64.0], &empty, &K, None, &o)
            .unwrap()
            .is_none()
    );
    assert!(DepthImage::new(64, 64, vec![0.0; 10]).is_err());
    assert!(DepthImage::from_u16(2, 1, &[1, 2], 0.0).is_err());
    assert!(Intrinsics::parse("525,525,319.5").is_err());
    assert_eq!(Intrinsics::parse("525, 525, 319.5, 239.5").unwrap(), K);
    let missing = std::path::Path::new("/nonexistent/depth.png");
    let e = DepthImage::load_png(missing, 1.0 / 5000.0).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/depth.png"), "{e}");
}

#[test]
fn lidar_points_through_a_projection() {
    // Points already in the camera frame (identity extrinsics), K as a 3x4 P.
    let p: Projection = [
        [K.fx, 0.0, K.cx, 0.0],
        [0.0, K.fy, K.cy, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let mut pts = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            let (x, y) = (i as f32 * 0.02 - 0.2, j as f32 * 0.02 - 0.2);
            pts.push([x, y, 5.0]); // object
            pts.push([x * 4.0, y * 4.0, 12.0]); // building behind, more points
            pts.push([x * 4.1, y * 4.1, 12.5]);
        }
    }
    let r = localize_box_lidar(
        [280.0, 200.0, 360.0, 280.0],
        &pts,
        &Pose::IDENTITY,
        &p,
        None,
        &LocalizeOptions::default(),
    )
    .unwrap()
    .unwrap();
    assert!((r.position_camera[2] - 5.0).abs() < 1e-6, "{r:?}");
    assert!(r.stats.median_all > 5.0);
}

#[test]
fn tum_detections_localised_consistently_with_depth() {
    let (Some(c), Some(dp), Some(yd), Some(md)) = (
        common::shared("rgbd/TUM_color.png"),
        common::shared("rgbd/TUM_depth.png"),
        common::shared("models/yolox"),
        common::shared("models/minilm"),
    ) else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let o = SessionOptions::default();
    let mut det = OpenVocabYolox::new(
        Yolox::from_dir(&yd, &o).unwrap(),
        Box::new(MiniLmEmbedder::from_dir(&md, &o).unwrap()),
    )
    .unwrap();
    let img = load_image(&c).unwrap();
    let depth = DepthImage::load_png(&dp, 1.0 / 5000.0).unwrap();
    assert_eq!((depth.width, depth.height), (img.width(), img.height()));
    let labels: Vec<String> = ["chair", "bottle", "table"].map(String::from).into();
    let r = det
        .detect(&img, &labels, &DetectOptions::default())
        .unwrap();
    let lo = LocalizeOptions::default();
    let mut seen = std::collections::BTreeSet::new();
    for d in &r.detections {
        let Some(l) = localize_box(d.box_xyxy, &depth, &K, None, &lo).unwrap() else {
            eprintln!("{} {:?}: no depth", d.label, d.box_xyxy);
            continue;
        };
        let p = l.position_camera;
        eprintln!(
            "{:>6} {:.2} box {:?} -> {:.3?} {:?}",
            d.label,
            d.score,
            d.box_xyxy.map(|v| v.round()),
            p,
            l.stats
        );
        seen.insert(d.label.clone());
        assert!(p[2] > 0.3 && p[2] < 6.0);
        // The 3D point projects back into its box.
        let (u, v) = K.project(p).unwrap();
        let [x1, y1, x2, y2] = d.box_xyxy;
        assert!(
            u >= x1 as f64 && u <= x2 as f64 && v >= y1 as f64 && v <= y2 as f64,
            "{u},{v} outside {:?}",
            d.box_xyxy
        );
        // Consistent with the back-projected depth: the foreground depth is never behind
        // the box's overall median (background cannot win), and a real share of the box's
        // pixels lie at that depth.
        assert!(l.stats.depth <= l.stats.median_all + 1e-9);
        assert!(l.stats.cluster_fraction >= 0.15);
        // Depth image around the projected pixel agrees (object surface, not a hole).
        let mut near = 0;
        let mut tot = 0;
        for dy in -12i32..=12 {
            for dx in -12i32..=12 {
                if let Some(z) =
                    depth.at((u as i32 + dx).max(0) as u32, (v as i32 + dy).max(0) as u32)
                {
                    tot += 1;
                    if (z as f64 - p[2]).abs() < 0.15 * p[2] {
                        near += 1;
                    }
                }
            }
        }
        assert!(
            tot > 0 && near * 4 >= tot,
            "{}: only {near}/{tot} depths near {:.2} m around the projection",
            d.label,
            p[2]
        );
    }
    for l in ["chair", "bottle", "table"] {
        assert!(seen.contains(l), "no localised {l}");
    }
}

#[test]
fn detections_localised_at_half_depth_resolution() {
    let (d, b) = scene();
    // Depth at half resolution, intrinsics scaled accordingly.
    let (w, h) = (d.width / 2, d.height / 2);
    let mut half = vec![0f32; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            half[(y * w + x) as usize] = d.data[((2 * y + 1) * d.width + 2 * x + 1) as usize];
        }
    }
    let half = DepthImage::new(w, h, half).unwrap();
    let k2 = Intrinsics {
        fx: K.fx / 2.0,
        fy: K.fy / 2.0,
        cx: (K.cx - 0.5) / 2.0,
        cy: (K.cy - 0.5) / 2.0,
    };
    let det = models::Detection {
        label: "box".into(),
        class: "box".into(),
        score: 0.9,
        box_xyxy: b,
    };
    let r = models::localize::localize_detections(
        std::slice::from_ref(&det),
        (640, 480),
        &half,
        &k2,
        None,
        &LocalizeOptions::default(),
    )
    .unwrap();
    let p = r[0].position_camera.unwrap();
    assert!((p[2] - 1.5).abs() < 0.03, "{p:?}");
    let j = serde_json::to_value(&r[0]).unwrap();
    assert_eq!(j["label"], "box");
    assert!(j["position_camera"].is_array() && j["box_xyxy"].is_array());
    // Mismatched aspect ratio is refused.
    let e = models::localize::localize_detections(
        &[det],
        (640, 360),
        &half,
        &k2,
        None,
        &LocalizeOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("register"), "{e}");
}
