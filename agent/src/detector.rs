//! The detector a real robot's camera frames go to: YOLOX (COCO) with MiniLM label matching
//! for any label, from a models folder (`yolox/`, `minilm/`).

use std::path::{Path, PathBuf};

use models::{Detector, MiniLmEmbedder, ModelError, OpenVocabYolox, SessionOptions, Yolox};

/// The models folder: `arg`, else `$SPINE_MODELS_DIR`, else `../shared/data/models` from the
/// working directory or from the workspace (the first that exists; the former when none).
pub fn models_dir(arg: Option<PathBuf>) -> PathBuf {
    if let Some(d) = arg {
        return d;
    }
    if let Some(d) = std::env::var_os("SPINE_MODELS_DIR") {
        return PathBuf::from(d);
    }
    let candidates = [
        PathBuf::from("../shared/data/models"),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/models"),
    ];
    candidates
        .iter()
        .find(|p| p.is_dir())
        .cloned()
        .unwrap_or_else(|| candidates[0].clone())
}

/// YOLOX from `dir/yolox` with MiniLM label matching from `dir/minilm` (labels changed live,
/// any wording), or YOLOX alone (labels that name its COCO classes) when `minilm/` is
/// missing. The error names the file that could not be loaded.
pub fn load_detector(dir: &Path) -> Result<Box<dyn Detector + Send>, ModelError> {
    let session = SessionOptions::default();
    let yolox = Yolox::from_dir(&dir.join("yolox"), &session)?;
    let minilm = dir.join("minilm");
    if !minilm.is_dir() {
        return Ok(Box::new(yolox));
    }
    let embedder = MiniLmEmbedder::from_dir(&minilm, &session)?;
    Ok(Box::new(OpenVocabYolox::new(yolox, Box::new(embedder))?))
}
