//! `mapping uav-fly`: outputs on a synthetic PNG orthoimage, and bad input (empty mask,
//! mask of the wrong size, missing files) exiting 1 with the reason.

use std::path::PathBuf;
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("uav_cli_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn png(path: &PathBuf, w: u32, h: u32, f: impl Fn(u32, u32) -> u8) {
    image::GrayImage::from_fn(w, h, |x, y| image::Luma([f(x, y)]))
        .save(path)
        .unwrap();
}

fn road(x: u32, y: u32) -> bool {
    (95..105).contains(&x) || (70..80).contains(&y)
}

fn fly(image: &PathBuf, mask: &PathBuf, out: &PathBuf, variant: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mapping"))
        .args(["uav-fly", "--image"])
        .arg(image)
        .arg("--mask")
        .arg(mask)
        .args([
            "--gsd",
            "0.5",
            "--altitude",
            "60",
            "--camera",
            "160x120",
            "--variant",
            variant,
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn writes_map_overlay_and_deltas() {
    let (img, mask) = (tmp("ortho.png"), tmp("mask.png"));
    png(&img, 300, 200, |x, y| if road(x, y) { 200 } else { 60 });
    png(&mask, 300, 200, |x, y| if road(x, y) { 255 } else { 0 });
    for variant in ["skeleton", "paper"] {
        let out = tmp(&format!("out_{variant}"));
        let o = fly(&img, &mask, &out, variant);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(report["variant"], variant);
        let map = semantic_map::read_prior_map_file(&out.join("map.json")).unwrap();
        assert!(map.regions().count() >= 1);
        assert_eq!(
            map.regions().count() as u64,
            report["regions"].as_u64().unwrap()
        );
        let overlay = image::open(out.join("overlay.png")).unwrap();
        assert_eq!((overlay.width(), overlay.height()), (300, 200));
        let batches: Vec<semantic_map::DeltaBatch> =
            serde_json::from_str(&std::fs::read_to_string(out.join("deltas.json")).unwrap())
                .unwrap();
        assert_eq!(batches.len() as u64, report["footprints"].as_u64().unwrap());
    }
}

#[test]
fn bad_input_exits_1_with_the_reason() {
    let (img, empty, small) = (tmp("ortho2.png"), tmp("empty.png"), tmp("small.png"));
    png(&img, 300, 200, |_, _| 100);
    png(&empty, 300, 200, |_, _| 0);
    png(&small, 150, 100, |_, _| 255);
    let out = tmp("bad_out");
    let o = fly(&img, &empty, &out, "skeleton");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("empty.png") && err.contains("is empty"),
        "{err}"
    );
    let o = fly(&img, &small, &out, "paper");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(err.contains("150×100") && err.contains("300×200"), "{err}");
    let o = fly(&img, &tmp("missing.png"), &out, "paper");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(err.contains("missing.png"), "{err}");
}
