//! Bad input on the real models: missing/corrupt model files name the path and how to get
//! the model; undecodable images name the file.

mod common;

use models::{
    MiniLmEmbedder, ModelError, SessionOptions, Yolox,
    imaging::{decode_image, load_image, rgb_from_raw},
};

#[test]
fn missing_model_names_path_and_source() {
    let o = SessionOptions::default();
    let dir = common::scratch("bad_input_missing");
    let e = Yolox::load(
        &dir.join("yolox_nano.onnx"),
        &dir.join("coco_classes.txt"),
        &o,
    )
    .err()
    .unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("coco_classes.txt") && msg.contains("shared/data/models/yolox"),
        "{msg}"
    );
    std::fs::write(dir.join("coco_classes.txt"), "person\ncar\n").unwrap();
    let e = Yolox::load(
        &dir.join("yolox_nano.onnx"),
        &dir.join("coco_classes.txt"),
        &o,
    )
    .err()
    .unwrap();
    assert!(matches!(e, ModelError::ModelMissing { .. }), "{e}");
    assert!(
        e.to_string().contains("yolox_nano.onnx")
            && e.to_string().contains("shared/data/models/yolox"),
        "{e}"
    );
    let e = MiniLmEmbedder::from_dir(&dir, &o).err().unwrap();
    assert!(
        e.to_string().contains("tokenizer.json") && e.to_string().contains("minilm"),
        "{e}"
    );
}

#[test]
fn corrupt_model_is_a_load_error() {
    if !common::runtime_ok() {
        return;
    }
    let dir = common::scratch("bad_input_corrupt");
    let p = dir.join("yolox_nano.onnx");
    std::fs::write(&p, vec![0x08u8, 0xff, 0x13, 0x37, 0, 1, 2, 3]).unwrap();
    std::fs::write(dir.join("coco_classes.txt"), "person\n").unwrap();
    let e = Yolox::from_dir(&dir, &SessionOptions::default())
        .err()
        .unwrap();
    assert!(matches!(e, ModelError::ModelLoad { .. }), "{e}");
    assert!(e.to_string().contains(p.to_str().unwrap()), "{e}");
}

#[test]
fn class_list_must_match_the_model() {
    let Some(d) = common::shared("models/yolox") else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let e = Yolox::with_classes(
        &d.join("yolox_nano.onnx"),
        vec!["a".into(), "b".into()],
        &SessionOptions::default(),
    )
    .err()
    .unwrap();
    assert!(
        matches!(e, ModelError::TensorMismatch { .. }) && e.to_string().contains("`output`"),
        "{e}"
    );
}

#[test]
fn undecodable_images_are_errors() {
    let dir = common::scratch("bad_input_images");
    let p = dir.join("broken.png");
    std::fs::write(&p, b"\x89PNG\r\n\x1a\nthis is not really a png").unwrap();
    let e = load_image(&p).unwrap_err();
    assert!(
        matches!(e, ModelError::ImageDecode { .. }) && e.to_string().contains("broken.png"),
        "{e}"
    );
    let e = load_image(&dir.join("absent.jpg")).unwrap_err();
    assert!(e.to_string().contains("absent.jpg"), "{e}");
    let e = decode_image(
        &[0xff, 0xd8, 0xff, 0x00, 0x01],
        std::path::Path::new("buffer"),
    )
    .unwrap_err();
    assert!(matches!(e, ModelError::ImageDecode { .. }), "{e}");
    assert!(rgb_from_raw(4, 4, vec![0; 10]).is_err());
    assert!(rgb_from_raw(2, 2, vec![0; 12]).is_ok());
}

#[test]
fn ort_dylib_path_pointing_nowhere_is_reported() {
    // The runtime is loaded once per process, so the check runs in a child test process
    // with ORT_DYLIB_PATH set to a missing file.
    if std::env::var_os("MODELS_CHILD_CHECK").is_some() {
        let e = models::runtime::environment().expect_err("must fail");
        let m = e.to_string();
        assert!(
            m.contains("/nonexistent/libonnxruntime.so") && m.contains("ORT_DYLIB_PATH"),
            "{m}"
        );
        assert!(m.contains("pip install onnxruntime==1.31.1"), "{m}");
        // A model load reports the same, not a panic.
        let dir = common::scratch("bad_input_child");
        std::fs::write(dir.join("m.onnx"), b"x").unwrap();
        std::fs::write(dir.join("c.txt"), b"a").unwrap();
        let e = Yolox::load(
            &dir.join("m.onnx"),
            &dir.join("c.txt"),
            &SessionOptions::default(),
        )
        .err()
        .unwrap();
        assert!(matches!(e, ModelError::RuntimeMissing { .. }), "{e}");
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "ort_dylib_path_pointing_nowhere_is_reported",
            "--exact",
            "--nocapture",
        ])
        .env("MODELS_CHILD_CHECK", "1")
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && text.contains("1 passed"),
        "child failed: {text}"
    );
}

#[test]
fn backends_are_send() {
    fn send<T: Send>() {}
    send::<Yolox>();
    send::<MiniLmEmbedder>();
    send::<models::OpenVocabYolox>();
    send::<models::OwlVit>();
    send::<models::GroundingDino>();
    send::<models::SamSegmenter>();
    send::<models::OnnxSemanticSegmenter>();
    send::<models::OpenAiVlm>();
}

#[test]
fn ort_dylib_path_unset_says_how_to_set_it() {
    // As above, in a child process: without ORT_DYLIB_PATH the library looks nowhere else.
    if std::env::var_os("MODELS_CHILD_CHECK_UNSET").is_some() {
        let m = models::runtime::environment()
            .expect_err("must fail")
            .to_string();
        assert!(
            m.contains("ORT_DYLIB_PATH is not set") && m.contains("scripts/ort_env.sh"),
            "{m}"
        );
        return;
    }
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "ort_dylib_path_unset_says_how_to_set_it",
            "--exact",
            "--nocapture",
        ])
        .env("MODELS_CHILD_CHECK_UNSET", "1")
        .env_remove("ORT_DYLIB_PATH")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && text.contains("1 passed"),
        "child failed: {text}"
    );
}
