//! MiniLM embeddings from this crate against Python onnxruntime + tokenizers
//! (tests/fixtures/minilm_reference.py) on the same model and tokenizer.

mod common;

use models::{MiniLmEmbedder, SessionOptions, TextEmbedder};

#[test]
fn embeddings_match_python_reference() {
    let Some(md) = common::shared("models/minilm") else {
        return;
    };
    if !common::runtime_ok() {
        return;
    }
    let texts = [
        "car",
        "parked car",
        "a fire extinguisher on the wall",
        "Dining-Table!",
        "person",
    ];
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/minilm_reference.py"
    );
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(md.join("model_int8.onnx"))
        .arg(md.join("tokenizer.json"))
        .args(texts)
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                err.contains("ModuleNotFoundError"),
                "reference failed: {err}"
            );
            eprintln!(
                "SKIP: Python reference needs onnxruntime, numpy, tokenizers (scripts/setup.sh): {err}"
            );
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            return;
        }
        Err(e) => {
            eprintln!("SKIP: python3 not runnable: {e}");
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            return;
        }
    };
    let py: Vec<Vec<f32>> = serde_json::from_slice(&out.stdout).unwrap();
    let mut e = MiniLmEmbedder::from_dir(&md, &SessionOptions::default()).unwrap();
    // Batched in Rust (padding + mask) against one-by-one in Python.
    let rs = e.embed(&texts).unwrap();
    for (i, (a, b)) in rs.iter().zip(&py).enumerate() {
        let diff = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        eprintln!("{:?}: max abs diff {diff:.2e}", texts[i]);
        assert!(diff < 2e-3, "{:?}: embeddings differ by {diff}", texts[i]);
        assert!(models::embed::cosine(a, b) > 0.9999);
    }
}
