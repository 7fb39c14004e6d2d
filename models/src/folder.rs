//! The models folder the binaries load from (`yolox/`, `minilm/`), and the camera detector
//! built from it: one rule for the agent, `mapping map-bag` and `mapping detect`.

use std::path::{Path, PathBuf};

use crate::{Detector, MiniLmEmbedder, OpenVocabYolox, Result, SessionOptions, Yolox};

/// The models folder a binary was given: `arg`, else `$SPINE_MODELS_DIR`, else
/// `../shared/data/models` from the working directory or from the workspace (the first that
/// exists; the former when none does, so the error names it).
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

/// YOLOX from `dir/yolox`, with MiniLM label matching from `dir/minilm` (any wording) unless
/// the vocabulary is fixed (`labels` given) and every label is a YOLOX class, or the folder
/// has no `minilm/` and the vocabulary may change (then labels must name YOLOX classes). The
/// error names the file that could not be loaded.
pub fn camera_detector(dir: &Path, labels: Option<&[String]>) -> Result<Box<dyn Detector + Send>> {
    let session = SessionOptions::default();
    let yolox = Yolox::from_dir(&dir.join("yolox"), &session)?;
    let minilm = dir.join("minilm");
    let closed_set = match labels {
        Some(labels) => labels.iter().all(|l| yolox.class_index(l).is_some()),
        None => !minilm.is_dir(),
    };
    if closed_set {
        return Ok(Box::new(yolox));
    }
    let embedder = MiniLmEmbedder::from_dir(&minilm, &session)?;
    Ok(Box::new(OpenVocabYolox::new(yolox, Box::new(embedder))?))
}
