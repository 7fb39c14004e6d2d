//! ONNX Runtime loading (dynamic, from the library `ORT_DYLIB_PATH` names) and a checked
//! session wrapper.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::{TensorElementType, ValueType};

use crate::error::{ModelError, Result};

/// Environment variable naming the ONNX Runtime shared library explicitly.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

static ENVIRONMENT: OnceLock<
    std::result::Result<(PathBuf, ort::environment::Environment), String>,
> = OnceLock::new();

/// The ONNX Runtime library named by `ORT_DYLIB_PATH` (the variable the `ort` crate's dynamic
/// loading reads). The library finds nothing by itself: whoever starts the process says where
/// the library is (scripts/ort_env.sh finds it in the Python `onnxruntime` package that
/// scripts/setup.sh installs; `scripts/test.sh` and `scripts/run.sh` source it).
pub fn find_onnxruntime_library() -> Result<PathBuf> {
    let Some(p) = std::env::var_os(ORT_DYLIB_ENV) else {
        return Err(ModelError::RuntimeMissing {
            detail: format!(
                "{ORT_DYLIB_ENV} is not set; `. scripts/ort_env.sh` sets it from the Python package"
            ),
        });
    };
    let p = PathBuf::from(p);
    if p.is_file() {
        Ok(p)
    } else {
        Err(ModelError::RuntimeMissing {
            detail: format!("{ORT_DYLIB_ENV}={} is not a file", p.display()),
        })
    }
}

/// The process-wide ONNX Runtime environment, created on first use.
pub fn environment() -> Result<&'static ort::environment::Environment> {
    let r = ENVIRONMENT.get_or_init(|| {
        let path = find_onnxruntime_library().map_err(|e| e.to_string())?;
        let builder = ort::init_from(&path)
            .map_err(|e| format!("failed to load ONNX Runtime from {}: {e}", path.display()))?;
        let env = builder.with_name("spine-models").build().map_err(|e| {
            format!(
                "failed to create the ONNX Runtime environment from {}: {e}",
                path.display()
            )
        })?;
        Ok((path, env))
    });
    match r {
        Ok((_, env)) => Ok(env),
        Err(msg) => Err(ModelError::RuntimeMissing {
            detail: msg.clone(),
        }),
    }
}

/// Path of the ONNX Runtime library in use, once [`environment`] succeeded.
pub fn library_path() -> Option<&'static Path> {
    ENVIRONMENT
        .get()
        .and_then(|r| r.as_ref().ok())
        .map(|(p, _)| p.as_path())
}

/// Options common to every ONNX session.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Intra-op threads (None: ONNX Runtime's default, one per physical core).
    pub intra_threads: Option<usize>,
}

/// Element type of a tensor as the backends need it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    /// 32-bit float.
    F32,
    /// 64-bit signed integer.
    I64,
    /// Boolean.
    Bool,
}

impl Elem {
    fn matches(self, t: TensorElementType) -> bool {
        matches!(
            (self, t),
            (Elem::F32, TensorElementType::Float32)
                | (Elem::I64, TensorElementType::Int64)
                | (Elem::Bool, TensorElementType::Bool)
        )
    }
}

/// An ONNX session that remembers its file, what it is and how to get it, so errors can
/// name all three.
#[derive(Debug)]
pub struct OnnxModel {
    /// The ONNX Runtime session.
    pub session: Session,
    /// Path of the model file.
    pub path: PathBuf,
}

impl OnnxModel {
    /// Loads `path`; `what` names the model in errors and `hint` says how to obtain it.
    pub fn load(path: &Path, what: &str, hint: &str, opts: &SessionOptions) -> Result<Self> {
        if !path.is_file() {
            return Err(ModelError::ModelMissing {
                what: what.to_string(),
                path: path.to_path_buf(),
                hint: hint.to_string(),
            });
        }
        let env = environment()?;
        let load_err = |message: String| ModelError::ModelLoad {
            what: what.to_string(),
            path: path.to_path_buf(),
            message,
            hint: hint.to_string(),
        };
        let mut builder = Session::builder(env).map_err(|e| load_err(e.to_string()))?;
        if let Some(n) = opts.intra_threads {
            builder = builder
                .with_intra_threads(n)
                .map_err(|e| load_err(e.to_string()))?;
        }
        let session = builder
            .commit_from_file(path)
            .map_err(|e| load_err(e.to_string()))?;
        Ok(Self {
            session,
            path: path.to_path_buf(),
        })
    }

    fn mismatch(
        &self,
        tensor: &str,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> ModelError {
        ModelError::TensorMismatch {
            path: self.path.clone(),
            tensor: tensor.to_string(),
            expected: expected.into(),
            found: found.into(),
        }
    }

    /// Names of the model's inputs.
    pub fn input_names(&self) -> Vec<String> {
        self.session
            .inputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect()
    }

    /// Names of the model's outputs.
    pub fn output_names(&self) -> Vec<String> {
        self.session
            .outputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect()
    }

    /// Whether the model has an input called `name`.
    pub fn has_input(&self, name: &str) -> bool {
        self.session.inputs().iter().any(|o| o.name() == name)
    }

    /// Whether the model has an output called `name`.
    pub fn has_output(&self, name: &str) -> bool {
        self.session.outputs().iter().any(|o| o.name() == name)
    }

    /// Checks that input `name` exists with element type `elem` and rank `rank`; returns its
    /// declared shape (-1 for dynamic dimensions).
    pub fn expect_input(&self, name: &str, elem: Elem, rank: usize) -> Result<Vec<i64>> {
        let names = self.input_names();
        let o = self
            .session
            .inputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| {
                self.mismatch(
                    name,
                    format!("an input named `{name}`"),
                    format!("inputs {names:?}"),
                )
            })?;
        self.check(o.name(), o.dtype(), elem, rank)
    }

    /// Like [`Self::expect_input`] for an output.
    pub fn expect_output(&self, name: &str, elem: Elem, rank: usize) -> Result<Vec<i64>> {
        let names = self.output_names();
        let o = self
            .session
            .outputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| {
                self.mismatch(
                    name,
                    format!("an output named `{name}`"),
                    format!("outputs {names:?}"),
                )
            })?;
        self.check(o.name(), o.dtype(), elem, rank)
    }

    fn check(&self, name: &str, t: &ValueType, elem: Elem, rank: usize) -> Result<Vec<i64>> {
        match t {
            ValueType::Tensor { ty, shape, .. } => {
                if !elem.matches(*ty) {
                    return Err(self.mismatch(
                        name,
                        format!("element type {elem:?}"),
                        format!("{ty:?}"),
                    ));
                }
                if shape.len() != rank {
                    return Err(self.mismatch(
                        name,
                        format!("rank {rank}"),
                        format!("shape {:?}", &shape[..]),
                    ));
                }
                Ok(shape.to_vec())
            }
            other => Err(self.mismatch(name, "a tensor", format!("{other:?}"))),
        }
    }

    /// Checks a declared dimension: fixed dimensions must equal `want`, dynamic ones pass.
    pub fn expect_dim(&self, tensor: &str, shape: &[i64], axis: usize, want: i64) -> Result<()> {
        let d = shape[axis];
        if d >= 0 && d != want {
            return Err(self.mismatch(
                tensor,
                format!("dimension {axis} = {want}"),
                format!("shape {shape:?}"),
            ));
        }
        Ok(())
    }

    /// Wraps an ONNX Runtime error from a run of this model.
    pub fn run_error(&self, e: impl std::fmt::Display) -> ModelError {
        ModelError::Inference {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Runs the model on named inputs and copies out the named f32 outputs (shape, data).
    pub fn run_f32(
        &mut self,
        inputs: Vec<(&str, ort::value::DynValue)>,
        outputs: &[&str],
    ) -> Result<Vec<(Vec<i64>, Vec<f32>)>> {
        let path = self.path.clone();
        let mismatch = |tensor: &str, expected: &str, found: String| ModelError::TensorMismatch {
            path: path.clone(),
            tensor: tensor.to_string(),
            expected: expected.to_string(),
            found,
        };
        let res = self
            .session
            .run(inputs)
            .map_err(|e| ModelError::Inference {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let mut out = Vec::with_capacity(outputs.len());
        for name in outputs {
            let v = res.get(name).ok_or_else(|| {
                mismatch(name, "this output in the run's results", "missing".into())
            })?;
            let (shape, data) = v
                .try_extract_tensor::<f32>()
                .map_err(|e| mismatch(name, "a float32 tensor", e.to_string()))?;
            out.push((shape.to_vec(), data.to_vec()));
        }
        Ok(out)
    }

    /// Builds a "wrong shape at run time" error.
    pub fn shape_error(
        &self,
        tensor: &str,
        expected: impl Into<String>,
        found: &[i64],
    ) -> ModelError {
        self.mismatch(tensor, expected, format!("shape {found:?}"))
    }
}
