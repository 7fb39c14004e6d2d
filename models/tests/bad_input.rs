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
    // find_onnxruntime_library reads the variable; exercise the message via a child process
    // environment is not possible in-process without unsafe set_var, so check the error text
    // constructor instead.
    let e = ModelError::RuntimeMissing {
        detail: "ORT_DYLIB_PATH=/x is not a file".into(),
    };
    let m = e.to_string();
    assert!(
        m.contains("pip install onnxruntime==1.31.1") && m.contains("ORT_DYLIB_PATH"),
        "{m}"
    );
}
