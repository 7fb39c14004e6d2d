#![allow(clippy::needless_range_loop)]
mod common;

use models::{
    DetectOptions, Detector, MiniLmEmbedder, ModelError, OpenVocabYolox, SessionOptions,
    TextEmbedder, Yolox, imaging::load_image,
};

fn detector() -> Option<OpenVocabYolox> {
    let yd = common::shared("models/yolox")?;
    let md = common::shared("models/minilm")?;
    if !common::runtime_ok() {
        return None;
    }
    let o = SessionOptions::default();
    let y = Yolox::from_dir(&yd, &o).unwrap();
    let e = MiniLmEmbedder::from_dir(&md, &o).unwrap();
    Some(OpenVocabYolox::new(y, Box::new(e)).unwrap())
}

#[test]
fn minilm_embeddings_are_normalised_and_semantic() {
    let Some(md) = common::shared("models/minilm") else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let mut e = MiniLmEmbedder::from_dir(&md, &SessionOptions::default()).unwrap();
    let v = e
        .embed(&[
            "car",
            "automobile",
            "banana",
            "a much longer sentence about robots",
        ])
        .unwrap();
    assert_eq!(v.len(), 4);
    for x in &v {
        assert_eq!(x.len(), 384);
        let n: f32 = x.iter().map(|a| a * a).sum();
        assert!((n - 1.0).abs() < 1e-4);
    }
    let car_auto = models::embed::cosine(&v[0], &v[1]);
    let car_banana = models::embed::cosine(&v[0], &v[2]);
    assert!(
        car_auto > 0.8 && car_banana < car_auto - 0.2,
        "{car_auto} {car_banana}"
    );
    // Batching must not change results (padding is masked out).
    let single = e.embed(&["car"]).unwrap();
    assert!(models::embed::cosine(&single[0], &v[0]) > 0.9999);
}

#[test]
fn kitti_synonyms_find_cars_and_unknown_labels_are_reported() {
    let Some(mut d) = detector() else { return };
    let Some(p) = common::shared("images/kitti_000008.png") else {
        return;
    };
    let img = load_image(&p).unwrap();
    let labels: Vec<String> = ["automobile", "parked car", "unicorn", "traffic cone"]
        .map(String::from)
        .into();
    let r = d.detect(&img, &labels, &DetectOptions::default()).unwrap();
    for m in &r.matches {
        eprintln!("{m:?}");
    }
    for l in ["automobile", "parked car"] {
        let n = r
            .detections
            .iter()
            .filter(|x| x.label == l && x.class == "car" && x.score >= 0.4)
            .count();
        assert!(n >= 6, "{l}: {n} cars");
    }
    assert_eq!(
        r.not_detectable,
        vec!["unicorn".to_string(), "traffic cone".to_string()]
    );
    assert!(!r.detections.iter().any(|x| x.label == "unicorn"));
}

#[test]
fn vehicle_reaches_several_classes_and_exact_names_win() {
    let Some(mut d) = detector() else { return };
    let m = d.matcher.match_label("vehicle").unwrap();
    assert!(
        m.classes.contains(&"car".to_string()) && m.classes.contains(&"truck".to_string()),
        "{m:?}"
    );
    let m = d.matcher.match_label("  Dining Table ").unwrap();
    assert_eq!(m.classes, vec!["diningtable".to_string()]);
    let m = d.matcher.match_label("couch").unwrap();
    assert_eq!(m.classes, vec!["sofa".to_string()]);
}

#[test]
fn tum_office_chairs_bottles_table() {
    let Some(mut d) = detector() else { return };
    let Some(p) = common::shared("rgbd/TUM_color.png") else {
        return;
    };
    let img = load_image(&p).unwrap();
    let labels: Vec<String> = ["chair", "bottle", "table"].map(String::from).into();
    let opts = DetectOptions {
        min_score: 0.25,
        ..Default::default()
    };
    let r = d.detect(&img, &labels, &opts).unwrap();
    for x in &r.detections {
        eprintln!("{x:?}");
    }
    for l in ["chair", "table"] {
        assert!(r.detections.iter().any(|x| x.label == l), "no {l}");
    }
}

#[test]
fn empty_labels_and_empty_image_are_errors() {
    let Some(mut d) = detector() else { return };
    let img = models::RgbImage::new(64, 48);
    let e = d.detect(&img, &[], &DetectOptions::default()).unwrap_err();
    assert!(matches!(e, ModelError::EmptyLabels), "{e}");
    let e = d
        .detect(&img, &["  ".into()], &DetectOptions::default())
        .unwrap_err();
    assert!(matches!(e, ModelError::EmptyLabels), "{e}");
    let empty = models::RgbImage::new(0, 0);
    let e = d
        .detect(&empty, &["car".into()], &DetectOptions::default())
        .unwrap_err();
    assert!(e.to_string().contains("0x0"), "{e}");
    let bad = DetectOptions {
        min_score: 1.5,
        ..Default::default()
    };
    assert!(d.detect(&img, &["car".into()], &bad).is_err());
}
