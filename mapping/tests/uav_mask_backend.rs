//! The mask backend: masks from PNG/TIFF files and from a bag topic (mono8 Image and PNG
//! CompressedImage), behind `models::Segmenter`; bad files and topics.

use std::path::{Path, PathBuf};

use bags::{Bag, CompressedImage, Header, Image, McapWriter, Time};
use mapping::uav::{MaskEncoding, MaskSegmenter};
use models::{RgbImage, Segmenter};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uav_mask_backend_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn classes() -> Vec<String> {
    vec!["background".into(), "road".into(), "car".into()]
}

fn grey_png(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> Vec<u8> {
    let img = image::GrayImage::from_fn(w, h, |x, y| image::Luma([f(x, y)]));
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

/// A segmenter holding the mask files at `paths`, in order (errors name the file).
fn from_files(paths: &[&Path], encoding: MaskEncoding) -> Result<MaskSegmenter, String> {
    let mut seg = MaskSegmenter::new(classes()).map_err(|e| e.to_string())?;
    for path in paths {
        let what = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| format!("{what}: cannot read: {e}"))?;
        seg.push_encoded(what, &bytes, encoding)
            .map_err(|e| e.to_string())?;
    }
    Ok(seg)
}

/// A segmenter holding every mask on `topic` of `bag` (raw grey images or PNGs), in log order.
fn from_bag(bag: &Bag, topic: &str, encoding: MaskEncoding) -> Result<MaskSegmenter, String> {
    let info = bag
        .topic(topic)
        .ok_or_else(|| format!("{topic}: no such topic"))?;
    let mut seg = MaskSegmenter::new(classes()).map_err(|e| e.to_string())?;
    let what = |k: usize, t: u64| format!("{topic} message {k} (log time {t} ns)");
    if info.type_name == "sensor_msgs/msg/Image" {
        let msgs = bag.read_all::<Image>(topic).map_err(|e| e.to_string())?;
        for (k, (t, msg)) in msgs.iter().enumerate() {
            seg.push_image(what(k, *t), msg, encoding)
                .map_err(|e| e.to_string())?;
        }
    } else {
        let msgs = bag
            .read_all::<CompressedImage>(topic)
            .map_err(|e| e.to_string())?;
        for (k, (t, msg)) in msgs.iter().enumerate() {
            seg.push_encoded(what(k, *t), &msg.data, encoding)
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(seg)
}

#[test]
fn masks_from_png_files_binary_and_class_index() {
    let a = tmp("a.png");
    let b = tmp("b.png");
    std::fs::write(&a, grey_png(8, 6, |x, _| if x < 4 { 255 } else { 0 })).unwrap();
    std::fs::write(&b, grey_png(8, 6, |x, _| (x % 3) as u8)).unwrap();
    let mut seg = from_files(&[a.as_path()], MaskEncoding::Binary { class: 1 }).unwrap();
    let m = seg.segment(&RgbImage::new(8, 6)).unwrap();
    assert_eq!(m.labels.iter().filter(|&&l| l == 1).count(), 24);
    let mut seg = from_files(&[b.as_path()], MaskEncoding::ClassIndex).unwrap();
    let m = seg.segment(&RgbImage::new(8, 6)).unwrap();
    assert_eq!(m.at(2, 0), Some(2));
    // Values beyond the class list are refused, naming the file.
    std::fs::write(&b, grey_png(8, 6, |_, _| 9)).unwrap();
    let e = from_files(&[b.as_path()], MaskEncoding::ClassIndex)
        .unwrap_err()
        .to_string();
    assert!(e.contains("b.png") && e.contains("class index 9"), "{e}");
}

#[test]
fn bad_mask_files_name_the_file() {
    let junk = tmp("junk.png");
    std::fs::write(&junk, b"not an image").unwrap();
    let e = from_files(&[junk.as_path()], MaskEncoding::Binary { class: 1 })
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("junk.png") && e.contains("not a readable"),
        "{e}"
    );
    let missing = Path::new("/nonexistent/mask.png");
    let e = from_files(&[missing], MaskEncoding::Binary { class: 1 })
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/mask.png") && e.contains("cannot read"),
        "{e}"
    );
    let tiff = tmp("trunc.tif");
    std::fs::write(&tiff, b"II*\0\x08\0\0\0").unwrap();
    let e = from_files(&[tiff.as_path()], MaskEncoding::Binary { class: 1 })
        .unwrap_err()
        .to_string();
    assert!(e.contains("trunc.tif") && e.contains("TIFF"), "{e}");
}

#[test]
fn masks_from_a_bag_topic() {
    let path = tmp("masks.mcap");
    let mut w = McapWriter::create(&path).unwrap();
    for k in 0..3u32 {
        let data: Vec<u8> = (0..12)
            .map(|i| if i % 4 == k as usize { 1 } else { 0 })
            .collect();
        let msg = Image {
            header: Header {
                stamp: Time::from_nanos(k as u64 * 1_000_000_000),
                frame_id: "cam".into(),
            },
            height: 3,
            width: 4,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 4,
            data: data.into(),
        };
        w.write("/uav/road_mask", k as u64 * 1_000_000_000 + 1, &msg)
            .unwrap();
    }
    let png = CompressedImage {
        header: Header::default(),
        format: "png".into(),
        data: grey_png(4, 3, |x, _| if x == 0 { 255 } else { 0 }).into(),
    };
    w.write("/uav/mask_png", 5, &png).unwrap();
    let rgb = Image {
        height: 1,
        width: 1,
        encoding: "rgb8".into(),
        step: 3,
        data: vec![1, 2, 3].into(),
        ..Default::default()
    };
    w.write("/uav/rgb", 6, &rgb).unwrap();
    w.finish().unwrap();
    let bag = Bag::open(&path).unwrap();
    let mut seg = from_bag(&bag, "/uav/road_mask", MaskEncoding::ClassIndex).unwrap();
    assert_eq!(seg.remaining(), 3);
    for k in 0..3u32 {
        let m = seg.segment(&RgbImage::new(4, 3)).unwrap();
        assert_eq!(m.at(k, 0), Some(1), "message {k} in order");
    }
    let mut seg = from_bag(&bag, "/uav/mask_png", MaskEncoding::Binary { class: 1 }).unwrap();
    assert_eq!(
        seg.segment(&RgbImage::new(4, 3))
            .unwrap()
            .labels
            .iter()
            .filter(|&&l| l == 1)
            .count(),
        3
    );
    let e = from_bag(&bag, "/uav/rgb", MaskEncoding::ClassIndex)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/uav/rgb") && e.contains("not a grey mask"),
        "{e}"
    );
    let e = from_bag(&bag, "/nope", MaskEncoding::ClassIndex)
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nope") && e.contains("no such topic"), "{e}");
}
