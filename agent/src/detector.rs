//! The detector a real robot's camera frames go to: YOLOX (COCO) with MiniLM label matching
//! for any label (the vocabulary changes live), from a models folder (`models::folder`).

use std::path::Path;

use models::{Detector, ModelError};

pub use models::folder::models_dir;

/// YOLOX from `dir/yolox` with MiniLM label matching from `dir/minilm`, or YOLOX alone
/// (labels that name its COCO classes) when `minilm/` is missing.
pub fn load_detector(dir: &Path) -> Result<Box<dyn Detector + Send>, ModelError> {
    models::folder::camera_detector(dir, None)
}
