mod common;

use models::{DetectOptions, Detector, SessionOptions, Yolox, imaging::load_image};

#[test]
fn kitti_cars_closed_set() {
    let (Some(dir), Some(img)) = (
        common::shared("models/yolox"),
        common::shared("images/kitti_000008.png"),
    ) else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let mut y = Yolox::from_dir(&dir, &SessionOptions::default()).unwrap();
    let img = load_image(&img).unwrap();
    let d = y
        .detect(
            &img,
            &["car".into(), "unicorn".into()],
            &DetectOptions::default(),
        )
        .unwrap();
    for x in &d.detections {
        eprintln!("{x:?}");
    }
    assert_eq!(d.not_detectable, vec!["unicorn".to_string()]);
    let cars = d
        .detections
        .iter()
        .filter(|x| x.class == "car" && x.score >= 0.4)
        .count();
    assert!(cars >= 6, "expected >= 6 cars, got {cars}");
}
