//! Neural models behind traits for SPINE-HT: open-vocabulary object detectors, a text
//! embedder, segmenters and a VLM client.
//!
//! Models run on ONNX Runtime through `ort`, loaded dynamically from the library
//! `ORT_DYLIB_PATH` names ([`runtime::find_onnxruntime_library`]); `scripts/ort_env.sh` sets
//! it from the Python package (`pip install onnxruntime==1.31.1`, scripts/setup.sh).
//!
//! - Detection ([`Detector`]): [`Yolox`] (COCO, closed set), [`OpenVocabYolox`] (labels matched to COCO
//!   classes by [`MiniLmEmbedder`] similarity), [`OwlVit`] (OWL-ViT/OWLv2 exports),
//!   [`GroundingDino`] (HF and original exports).
//! - Text embedding ([`TextEmbedder`]): [`MiniLmEmbedder`].
//! - [`Segmenter`] (per-pixel classes): [`OnnxSemanticSegmenter`]; [`BoxSegmenter`] (box →
//!   mask): [`SamSegmenter`].
//! - 3D localisation ([`localize`]): position of a box from depth (or LiDAR) + intrinsics + pose, with a
//!   robust foreground depth statistic.
//! - Vision-language ([`Vlm`]): [`OpenAiVlm`] for OpenAI-compatible endpoints, [`NoVlm`] when none is configured.
//! - [`openai::ChatClient`]: the one OpenAI-compatible chat client (the VLM's and the
//!   basestation planner's), with one loopback/proxy and retry rule.

#![warn(missing_docs)]

pub mod detector;
pub mod embed;
pub mod error;
pub mod folder;
pub mod grounding_dino;
pub mod imaging;
pub mod localize;
pub mod openai;
pub mod openvocab;
pub mod owlvit;
pub mod runtime;
pub mod segment;
pub mod vlm;
pub mod yolox;

pub use detector::{DetectOptions, Detection, Detections, Detector, LabelMatch};
pub use embed::{MiniLmEmbedder, TextEmbedder};
pub use error::{ModelError, Result};
pub use grounding_dino::{GdinoSignature, GroundingDino};
pub use image::RgbImage;
pub use openvocab::{LabelMatcher, MatchOptions, OpenVocabYolox};
pub use owlvit::{OwlVariant, OwlVit};
pub use runtime::SessionOptions;
pub use segment::{BoxSegmenter, LabelMap, Mask, OnnxSemanticSegmenter, SamSegmenter, Segmenter};
pub use vlm::{NoVlm, OpenAiVlm, Vlm, VlmConfig, VlmSettings};
pub use yolox::{Tiling, Yolox};
