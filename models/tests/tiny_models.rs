#![allow(clippy::needless_range_loop)]
//! OWL-ViT/OWLv2, Grounding DINO and segmenter backends on tiny ONNX models with the real
//! exports' input/output names and shapes, built by tests/fixtures/make_tiny_models.py.

mod common;

use std::path::PathBuf;
use std::sync::OnceLock;

use models::grounding_dino::phrase_masks;
use models::segment::SemSegConfig;
use models::{
    BoxSegmenter, DetectOptions, Detector, GdinoSignature, GroundingDino, ModelError,
    OnnxSemanticSegmenter, OwlVariant, OwlVit, RgbImage, SamSegmenter, Segmenter, SessionOptions,
};

/// Builds the fixtures once; None (with a message) if Python onnx is unavailable.
fn fixtures() -> Option<PathBuf> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = common::scratch("tiny_models");
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/make_tiny_models.py"
        );
        let out = std::process::Command::new("python3")
            .arg(script)
            .arg(&dir)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(dir),
            Ok(o) => {
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(
                    err.contains("ModuleNotFoundError"),
                    "fixture script failed: {err}"
                );
                eprintln!("SKIP: tiny models need Python onnx + numpy (scripts/setup.sh): {err}");
                assert!(std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"), "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)");
                None
            }
            Err(e) => {
                eprintln!("SKIP: python3 not runnable: {e}");
                assert!(std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"), "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)");
                None
            }
        }
    })
    .clone()
    .filter(|_| common::runtime_ok())
}

fn labels(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn img(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 77])
    })
}

#[test]
fn owlvit_v1_boxes_scores_labels() {
    let Some(d) = fixtures() else { return };
    let mut m = OwlVit::load(
        &d.join("owlvit.onnx"),
        &d.join("word_tokenizer.json"),
        OwlVariant::V1,
        &SessionOptions::default(),
    )
    .unwrap();
    assert_eq!(m.input_size(), 64);
    m.prompt_template = "{}".into();
    let image = img(200, 100);
    let r = m
        .detect(
            &image,
            &labels(&["cat", "car", "zebra"]),
            &DetectOptions::default(),
        )
        .unwrap();
    eprintln!("{r:?}");
    // Patches: cat at (0.25,0.25,0.2,0.2), dog, car twice (NMS keeps one), nothing.
    assert_eq!(r.detections.len(), 2, "{:?}", r.detections);
    let cat = r.detections.iter().find(|d| d.label == "cat").unwrap();
    let want = [0.15 * 200.0, 0.15 * 100.0, 0.35 * 200.0, 0.35 * 100.0];
    for i in 0..4 {
        assert!(
            (cat.box_xyxy[i] - want[i]).abs() < 1e-3,
            "{:?}",
            cat.box_xyxy
        );
    }
    assert!((cat.score - 1.0 / (1.0 + (-10f32).exp())).abs() < 1e-5);
    let car = r.detections.iter().find(|d| d.label == "car").unwrap();
    assert!((car.box_xyxy[0] - 0.3 * 200.0).abs() < 1.0);
    assert!(r.not_detectable.is_empty());
    // With the default template ("a photo of a {}") the same tokens still match.
    m.prompt_template = "a photo of a {}".into();
    let r2 = m
        .detect(&image, &labels(&["dog"]), &DetectOptions::default())
        .unwrap();
    assert_eq!(r2.detections.len(), 1);
    assert_eq!(r2.detections[0].label, "dog");
}

#[test]
fn owlv2_boxes_are_relative_to_the_padded_square() {
    let Some(d) = fixtures() else { return };
    let mut m = OwlVit::load(
        &d.join("owlv2.onnx"),
        &d.join("word_tokenizer.json"),
        OwlVariant::V2,
        &SessionOptions::default(),
    )
    .unwrap();
    assert_eq!(m.input_size(), 96);
    let image = img(200, 100);
    let r = m
        .detect(&image, &labels(&["cat"]), &DetectOptions::default())
        .unwrap();
    let b = r.detections[0].box_xyxy;
    // Scaled by the longest side (200) on both axes.
    let want = [0.15 * 200.0, 0.15 * 200.0, 0.35 * 200.0, 0.35 * 200.0];
    for i in 0..4 {
        assert!((b[i] - want[i]).abs() < 1e-3, "{b:?}");
    }
}

#[test]
fn grounding_dino_hf_export() {
    let Some(d) = fixtures() else { return };
    let mut m = GroundingDino::load(
        &d.join("gdino_hf.onnx"),
        &d.join("word_tokenizer.json"),
        &SessionOptions::default(),
    )
    .unwrap();
    assert_eq!(m.signature(), GdinoSignature::HuggingFace);
    m.shortest_edge = 40;
    m.longest_edge = 80;
    assert_eq!(m.input_size(200, 100), (80, 40));
    let image = img(200, 100);
    let r = m
        .detect(
            &image,
            &labels(&["Car", "cat", "zebra"]),
            &DetectOptions::default(),
        )
        .unwrap();
    eprintln!("{r:?}");
    // Queries: cat → box 0, car → box 1, dog (not asked), unknown token.
    assert_eq!(r.detections.len(), 2);
    let car = r.detections.iter().find(|d| d.label == "Car").unwrap();
    assert_eq!(car.class, "car");
    let want = [(0.6 - 0.15) * 200.0, 0.5 * 100.0, 0.75 * 200.0, 0.7 * 100.0];
    for i in 0..4 {
        assert!(
            (car.box_xyxy[i] - want[i]).abs() < 1e-3,
            "{:?}",
            car.box_xyxy
        );
    }
    assert!(r.detections.iter().any(|d| d.label == "cat"));
    // "zebra" is [UNK] here: it has a token, so it is detectable but finds nothing.
    assert!(!r.detections.iter().any(|d| d.label == "zebra"));
    let (cap, spans) = GroundingDino::caption(&labels(&["Car", "parked car"]));
    assert_eq!(cap, "car . parked car .");
    assert_eq!(spans, vec![(0, 3), (6, 16)]);
}

#[test]
fn grounding_dino_original_export_and_phrase_masks() {
    let Some(d) = fixtures() else { return };
    let mut m = GroundingDino::load(
        &d.join("gdino_orig.onnx"),
        &d.join("word_tokenizer.json"),
        &SessionOptions::default(),
    )
    .unwrap();
    assert_eq!(m.signature(), GdinoSignature::Original);
    m.shortest_edge = 32;
    m.longest_edge = 64;
    let r = m
        .detect(&img(64, 48), &labels(&["dog"]), &DetectOptions::default())
        .unwrap();
    assert_eq!(r.detections.len(), 1);
    assert_eq!(r.detections[0].label, "dog");
}

#[test]
fn phrase_mask_matches_the_reference_algorithm() {
    // [CLS] red box . cat . [SEP] with specials CLS=2, SEP=3, '.'=4.
    let ids = [2i64, 13, 14, 4, 9, 4, 3];
    let (mask, pos) = phrase_masks(&ids, &[2, 3, 4]);
    assert_eq!(pos, vec![0, 0, 1, 2, 0, 1, 0]);
    let n = ids.len();
    let row = |r: usize| (0..n).map(|c| mask[r * n + c] as u8).collect::<Vec<_>>();
    assert_eq!(row(0), vec![1, 0, 0, 0, 0, 0, 0]);
    assert_eq!(row(1), vec![0, 1, 1, 1, 0, 0, 0]);
    assert_eq!(row(4), vec![0, 0, 0, 0, 1, 1, 0]);
    assert_eq!(row(6), vec![0, 0, 0, 0, 0, 0, 1]);
}

#[test]
fn semantic_segmenter_argmax_and_resize() {
    let Some(d) = fixtures() else { return };
    let cfg = SemSegConfig {
        normalize: models::imaging::Normalize {
            scale: 1.0 / 255.0,
            mean: [0.0; 3],
            std: [1.0; 3],
        },
        ..Default::default()
    };
    let mut s = OnnxSemanticSegmenter::load(
        &d.join("semseg.onnx"),
        labels(&["dark", "red", "green"]),
        cfg,
        &SessionOptions::default(),
    )
    .unwrap();
    // Left half red, right half green, bottom rows black.
    let image = RgbImage::from_fn(80, 40, |x, y| {
        if y >= 30 {
            image::Rgb([0, 0, 0])
        } else if x < 40 {
            image::Rgb([250, 10, 10])
        } else {
            image::Rgb([10, 250, 10])
        }
    });
    let m = s.segment(&image).unwrap();
    assert_eq!((m.width, m.height), (80, 40));
    assert_eq!(m.at(5, 5), Some(1));
    assert_eq!(m.at(75, 5), Some(2));
    assert_eq!(m.at(40, 39), Some(0));
    assert!(m.mask_of(1).area() > 800);
    // Wrong class count for the model.
    let e = OnnxSemanticSegmenter::load(
        &d.join("semseg.onnx"),
        labels(&["a", "b"]),
        SemSegConfig::default(),
        &SessionOptions::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(e, ModelError::TensorMismatch { .. }), "{e}");
}

#[test]
fn sam_box_prompt_gives_the_box_mask() {
    let Some(d) = fixtures() else { return };
    let mut s = SamSegmenter::load(
        &d.join("sam_encoder.onnx"),
        &d.join("sam_decoder.onnx"),
        &SessionOptions::default(),
    )
    .unwrap();
    let image = img(640, 480);
    let masks = s
        .segment_boxes(&image, &[[62.5, 125.0, 250.0, 375.0]])
        .unwrap();
    assert_eq!(masks.len(), 1);
    let b = masks[0].bbox().unwrap();
    eprintln!("mask bbox {b:?}, area {}", masks[0].area());
    for (got, want) in b.iter().zip([62u32, 125, 250, 375]) {
        assert!(got.abs_diff(want) <= 3, "{b:?}");
    }
    assert!((masks[0].score - 0.9).abs() < 1e-6);
    assert!(s.segment_boxes(&image, &[[10.0, 10.0, 5.0, 5.0]]).is_err());
    assert!(s.segment_boxes(&image, &[]).unwrap().is_empty());
}

#[test]
fn wrong_tensor_names_and_files_are_clear_errors() {
    let Some(d) = fixtures() else { return };
    let tok = d.join("word_tokenizer.json");
    let o = SessionOptions::default();
    // Misnamed output.
    let e = OwlVit::load(&d.join("bad_output_names.onnx"), &tok, OwlVariant::V1, &o)
        .err()
        .unwrap();
    let msg = e.to_string();
    assert!(
        matches!(e, ModelError::TensorMismatch { .. })
            && msg.contains("logits")
            && msg.contains("bad_output_names.onnx"),
        "{msg}"
    );
    // An OWL model given to the Grounding DINO backend: it lacks `token_type_ids`.
    let e = GroundingDino::load(&d.join("owlvit.onnx"), &tok, &o)
        .err()
        .unwrap();
    assert!(
        matches!(e, ModelError::TensorMismatch { .. }) && e.to_string().contains("token_type_ids"),
        "{e}"
    );
    // YOLOX backend on an OWL model.
    let e = models::Yolox::with_classes(&d.join("owlvit.onnx"), labels(&["x"]), &o)
        .err()
        .unwrap();
    assert!(e.to_string().contains("`images`"), "{e}");
    // Missing and corrupt files.
    let e = OwlVit::load(&d.join("nope.onnx"), &tok, OwlVariant::V1, &o)
        .err()
        .unwrap();
    assert!(
        matches!(e, ModelError::ModelMissing { .. })
            && e.to_string().contains("nope.onnx")
            && e.to_string().contains("optimum"),
        "{e}"
    );
    let corrupt = d.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not a protobuf").unwrap();
    let e = GroundingDino::load(&corrupt, &tok, &o).err().unwrap();
    assert!(
        matches!(e, ModelError::ModelLoad { .. }) && e.to_string().contains("corrupt.onnx"),
        "{e}"
    );
    let bad_tok = d.join("bad_tokenizer.json");
    std::fs::write(&bad_tok, b"{ not json").unwrap();
    let e = OwlVit::load(&d.join("owlvit.onnx"), &bad_tok, OwlVariant::V1, &o)
        .err()
        .unwrap();
    assert!(
        matches!(e, ModelError::Tokenizer { .. }) && e.to_string().contains("bad_tokenizer.json"),
        "{e}"
    );
    // Empty label set.
    let mut m = OwlVit::load(&d.join("owlvit.onnx"), &tok, OwlVariant::V1, &o).unwrap();
    assert!(matches!(
        m.detect(&img(10, 10), &[], &DetectOptions::default()),
        Err(ModelError::EmptyLabels)
    ));
}

#[test]
fn yolox_wrong_shapes_are_clear_errors() {
    let Some(d) = fixtures() else { return };
    let o = SessionOptions::default();
    let coco: Vec<String> = (0..80).map(|i| format!("c{i}")).collect();
    // Declared output has 80 anchors where a 64x64 input needs 84.
    let e = models::Yolox::with_classes(&d.join("yolox_bad_anchors.onnx"), coco.clone(), &o)
        .err()
        .unwrap();
    let m = e.to_string();
    assert!(
        matches!(e, ModelError::TensorMismatch { .. })
            && m.contains("`output`")
            && m.contains("84"),
        "{m}"
    );
    // Symbolic declared shape: rejected at load if ONNX Runtime infers it, else at run time.
    let e = match models::Yolox::with_classes(&d.join("yolox_bad_runtime.onnx"), coco.clone(), &o) {
        Err(e) => e,
        Ok(mut y) => y
            .detect_classes(&img(64, 64), &[0], &DetectOptions::default())
            .unwrap_err(),
    };
    assert!(
        matches!(e, ModelError::TensorMismatch { .. }) && e.to_string().contains("80, 85]"),
        "{e}"
    );
    // The right shape runs (all-zero rows: objectness 0, nothing found).
    let mut y = models::Yolox::with_classes(&d.join("yolox_tiny_ok.onnx"), coco, &o).unwrap();
    assert_eq!(y.input_size(), (64, 64));
    assert!(
        y.detect_classes(&img(100, 30), &[0], &DetectOptions::default())
            .unwrap()
            .is_empty()
    );
    assert!(
        y.detect_classes(&img(100, 30), &[80], &DetectOptions::default())
            .is_err()
    );
}
