//! The six real nuScenes camera JPEGs inside the bag decode and yield detections. The
//! JPEGs are located by their CDR byte-sequence length prefix (the bag's chunks are not
//! compressed), so this test does not depend on an MCAP reader.

mod common;

use std::path::Path;

use models::{
    DetectOptions, Detector, MiniLmEmbedder, OpenVocabYolox, SessionOptions, Yolox,
    imaging::decode_image,
};

/// (frame id, JPEG bytes) of each `sensor_msgs/CompressedImage` payload in the file.
fn jpegs(bytes: &[u8]) -> Vec<(String, &[u8])> {
    let mut out = Vec::new();
    let mut i = 4;
    while let Some(off) = bytes[i..].windows(3).position(|w| w == [0xff, 0xd8, 0xff]) {
        let s = i + off;
        let n = u32::from_le_bytes(bytes[s - 4..s].try_into().unwrap()) as usize;
        if s + n <= bytes.len() && n > 4 && bytes[s + n - 2..s + n] == [0xff, 0xd9] {
            // The frame id (CDR string) precedes the "jpeg" format string.
            let head = &bytes[s.saturating_sub(48)..s];
            let name = String::from_utf8_lossy(head)
                .split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
                .rfind(|t| t.starts_with("CAM"))
                .unwrap_or("?")
                .to_string();
            out.push((name, &bytes[s..s + n]));
            i = s + n;
        } else {
            i = s + 3;
        }
    }
    out
}

#[test]
fn six_camera_jpegs_decode_and_yield_detections() {
    let (Some(bag), Some(yd), Some(md)) = (
        common::shared("bags/nuscenes_one_sweep_six_cameras.mcap"),
        common::shared("models/yolox"),
        common::shared("models/minilm"),
    ) else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let bytes = std::fs::read(&bag).unwrap();
    let imgs = jpegs(&bytes);
    assert_eq!(
        imgs.len(),
        6,
        "expected six camera JPEGs in {}",
        bag.display()
    );
    let o = SessionOptions::default();
    let mut det = OpenVocabYolox::new(
        Yolox::from_dir(&yd, &o).unwrap(),
        Box::new(MiniLmEmbedder::from_dir(&md, &o).unwrap()),
    )
    .unwrap();
    let labels: Vec<String> = [
        "car",
        "person",
        "truck",
        "bench",
        "potted plant",
        "traffic light",
        "fire hydrant",
        "bicycle",
    ]
    .map(String::from)
    .into();
    let mut total = 0;
    let mut with_dets = 0;
    for (name, jpeg) in &imgs {
        let img = decode_image(jpeg, Path::new(name)).unwrap();
        assert!(
            img.width() >= 640 && img.height() >= 360,
            "{name}: {}x{}",
            img.width(),
            img.height()
        );
        let r = det
            .detect(&img, &labels, &DetectOptions::default())
            .unwrap();
        let summary: Vec<String> = r
            .detections
            .iter()
            .map(|d| format!("{}({}) {:.2}", d.label, d.class, d.score))
            .collect();
        eprintln!(
            "{name} {}x{}: {} detections {summary:?}",
            img.width(),
            img.height(),
            r.detections.len()
        );
        total += r.detections.len();
        with_dets += usize::from(!r.detections.is_empty());
    }
    // YOLOX-nano at 416 px misses most of the small, distant objects in these 1600x900 frames.
    assert!(
        with_dets >= 3 && total >= 5,
        "{with_dets} images with detections, {total} in all"
    );
}

#[test]
fn tiling_finds_more_in_wide_frames() {
    let (Some(bag), Some(yd)) = (
        common::shared("bags/nuscenes_one_sweep_six_cameras.mcap"),
        common::shared("models/yolox"),
    ) else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let bytes = std::fs::read(&bag).unwrap();
    let mut y = Yolox::from_dir(&yd, &SessionOptions::default()).unwrap();
    let classes: Vec<usize> = [
        "car",
        "person",
        "truck",
        "bench",
        "pottedplant",
        "traffic light",
        "fire hydrant",
        "bicycle",
    ]
    .iter()
    .map(|c| y.class_index(c).unwrap())
    .collect();
    let opts = DetectOptions::default();
    let (mut plain, mut tiled, mut tiled_imgs) = (0, 0, 0);
    for (name, jpeg) in jpegs(&bytes) {
        let img = decode_image(jpeg, Path::new(&name)).unwrap();
        y.tiling = None;
        let a = y.detect_classes(&img, &classes, &opts).unwrap();
        y.tiling = Some(models::Tiling::default());
        let b = y.detect_classes(&img, &classes, &opts).unwrap();
        eprintln!("{name}: {} plain, {} tiled", a.len(), b.len());
        for d in &b {
            assert!(d.box_xyxy[2] <= img.width() as f32 && d.box_xyxy[3] <= img.height() as f32);
        }
        plain += a.len();
        tiled += b.len();
        tiled_imgs += usize::from(!b.is_empty());
    }
    eprintln!("plain {plain}, tiled {tiled}, images with detections when tiled {tiled_imgs}");
    assert!(tiled > plain && tiled_imgs >= 5);
}
