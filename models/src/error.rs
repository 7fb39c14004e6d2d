//! The crate's error type: every bad input is reported with what and where.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T, E = ModelError> = std::result::Result<T, E>;

/// Everything that can go wrong when loading or running a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The ONNX Runtime shared library could not be located.
    #[error(
        "ONNX Runtime library not found ({detail}); install it with `pip install onnxruntime==1.31.1` \
         (scripts/setup.sh does this) or set ORT_DYLIB_PATH to the path of libonnxruntime.so"
    )]
    RuntimeMissing {
        /// What was tried.
        detail: String,
    },
    /// The ONNX Runtime library was found but could not be initialised.
    #[error("ONNX Runtime could not be initialised from {path}: {message}")]
    RuntimeInit {
        /// Library path.
        path: PathBuf,
        /// Underlying error.
        message: String,
    },
    /// A model (or tokenizer/class list) file does not exist.
    #[error("{what} not found at {path}; {hint}")]
    ModelMissing {
        /// Which file (e.g. "YOLOX model").
        what: String,
        /// Where it was looked for.
        path: PathBuf,
        /// How to get it.
        hint: String,
    },
    /// A model file exists but could not be loaded (corrupt, truncated, not ONNX).
    #[error(
        "{what} at {path} could not be loaded (corrupt or not an ONNX model?): {message}; {hint}"
    )]
    ModelLoad {
        /// Which file.
        what: String,
        /// Its path.
        path: PathBuf,
        /// Underlying error.
        message: String,
        /// How to get a good copy.
        hint: String,
    },
    /// A model's inputs/outputs do not have the expected names, types or shapes.
    #[error("model {path}: tensor `{tensor}`: expected {expected}, found {found}")]
    TensorMismatch {
        /// Model path.
        path: PathBuf,
        /// Tensor name.
        tensor: String,
        /// What the backend needs.
        expected: String,
        /// What the model (or run) has.
        found: String,
    },
    /// ONNX Runtime failed while running a model.
    #[error("inference failed in model {path}: {message}")]
    Inference {
        /// Model path.
        path: PathBuf,
        /// Underlying error.
        message: String,
    },
    /// A tokenizer could not be loaded or failed to encode.
    #[error("tokenizer {path}: {message}")]
    Tokenizer {
        /// Tokenizer path.
        path: PathBuf,
        /// Underlying error.
        message: String,
    },
    /// An image file could not be read or decoded.
    #[error("image {path} could not be read or decoded: {message}")]
    ImageDecode {
        /// Image path (or a description of the buffer).
        path: PathBuf,
        /// Underlying error.
        message: String,
    },
    /// An in-memory image or depth map is unusable (size, buffer length).
    #[error("bad image ({what}): {message}")]
    BadImage {
        /// Which image argument.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// A detector was asked to find nothing.
    #[error("empty label set: give at least one non-empty label to detect")]
    EmptyLabels,
    /// Any other invalid argument.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// No VLM endpoint is configured.
    #[error("no VLM configured: {hint}")]
    VlmNotConfigured {
        /// Which settings are missing.
        hint: String,
    },
    /// The VLM endpoint could not be reached or answered with an error status.
    #[error("VLM request to {url} failed: {message}")]
    VlmRequest {
        /// Endpoint URL.
        url: String,
        /// Underlying error.
        message: String,
    },
    /// The VLM endpoint answered something that is not a chat completion.
    #[error("VLM response from {url} could not be understood: {message}")]
    VlmResponse {
        /// Endpoint URL.
        url: String,
        /// What is wrong.
        message: String,
    },
}
