//! Neural models behind traits for SPINE-HT: open-vocabulary object detectors, a text
//! embedder, segmenters and a VLM client.
//!
//! Models run on ONNX Runtime through `ort`, loaded dynamically: set `ORT_DYLIB_PATH`, or
//! install the Python package (`pip install onnxruntime==1.31.1`), whose library the crate
//! finds by itself ([`runtime::find_onnxruntime_library`]).
//!
//! - [`Detector`]: [`Yolox`] (COCO, closed set), [`OpenVocabYolox`] (labels matched to COCO
//!   classes by [`MiniLmEmbedder`] similarity).
//! - [`TextEmbedder`]: [`MiniLmEmbedder`].
//! - [`localize`]: 3D position of a box from depth (or LiDAR) + intrinsics + pose, with a
//!   robust foreground depth statistic.
//! - [`Vlm`]: [`OpenAiVlm`] for OpenAI-compatible endpoints, [`NoVlm`] when none is configured.

pub mod detector;
pub mod embed;
pub mod error;
pub mod imaging;
pub mod localize;
pub mod openvocab;
pub mod runtime;
pub mod vlm;
pub mod yolox;

pub use detector::{DetectOptions, Detection, Detections, Detector, LabelMatch};
pub use embed::{MiniLmEmbedder, TextEmbedder};
pub use error::{ModelError, Result};
pub use image::RgbImage;
pub use openvocab::{LabelMatcher, MatchOptions, OpenVocabYolox};
pub use runtime::SessionOptions;
pub use vlm::{NoVlm, OpenAiVlm, Vlm, VlmConfig, VlmSettings};
pub use yolox::Yolox;
