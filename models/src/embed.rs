//! Text embedders: the trait and the MiniLM (sentence-transformers) ONNX backend.

use std::path::Path;

use ort::value::Tensor;
use tokenizers::Tokenizer;

use crate::error::{ModelError, Result};
use crate::runtime::{Elem, OnnxModel, SessionOptions};

/// Maps texts to L2-normalised embedding vectors (cosine similarity = dot product).
pub trait TextEmbedder {
    /// Embedding dimension.
    fn dim(&self) -> usize;
    /// Embeds every text; output `i` belongs to `texts[i]`.
    fn embed(&mut self, texts: &[&str]) -> Result<Vec<Vec<f32>>>;
}

/// Dot product of two equally long vectors (cosine similarity of normalised embeddings).
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Loads a Hugging Face `tokenizer.json`, with a clear error naming the path.
pub fn load_tokenizer(path: &Path, hint: &str) -> Result<Tokenizer> {
    if !path.is_file() {
        return Err(ModelError::ModelMissing {
            what: "tokenizer".into(),
            path: path.to_path_buf(),
            hint: hint.into(),
        });
    }
    Tokenizer::from_file(path).map_err(|e| ModelError::Tokenizer {
        path: path.to_path_buf(),
        message: format!("cannot parse tokenizer.json: {e}"),
    })
}

const MINILM_HINT: &str = "the all-MiniLM-L6-v2 ONNX export and its tokenizer.json live in \
    ../shared/data/models/minilm/ (see shared/data/README.md)";

/// Sentence embedder for BERT-style ONNX exports (all-MiniLM-L6-v2): inputs `input_ids`,
/// `attention_mask` (and `token_type_ids` if the model has it), int64 `[batch, seq]`;
/// output `last_hidden_state` `[batch, seq, dim]`; mean-pooled over the mask, L2-normalised.
pub struct MiniLmEmbedder {
    model: OnnxModel,
    tokenizer: Tokenizer,
    tokenizer_path: std::path::PathBuf,
    has_token_types: bool,
    dim: usize,
    max_len: usize,
}

impl MiniLmEmbedder {
    /// Loads the model and tokenizer files.
    pub fn load(model_path: &Path, tokenizer_path: &Path, opts: &SessionOptions) -> Result<Self> {
        let mut tokenizer = load_tokenizer(tokenizer_path, MINILM_HINT)?;
        tokenizer.with_padding(None);
        let model = OnnxModel::load(model_path, "MiniLM text-embedding model", MINILM_HINT, opts)?;
        model.expect_input("input_ids", Elem::I64, 2)?;
        model.expect_input("attention_mask", Elem::I64, 2)?;
        let has_token_types = model.has_input("token_type_ids");
        if has_token_types {
            model.expect_input("token_type_ids", Elem::I64, 2)?;
        }
        let out = model.expect_output("last_hidden_state", Elem::F32, 3)?;
        let dim = if out[2] > 0 { out[2] as usize } else { 0 };
        Ok(Self {
            model,
            tokenizer,
            tokenizer_path: tokenizer_path.to_path_buf(),
            has_token_types,
            dim,
            max_len: 128,
        })
    }

    /// Loads `model_int8.onnx` and `tokenizer.json` from one folder.
    pub fn from_dir(dir: &Path, opts: &SessionOptions) -> Result<Self> {
        Self::load(
            &dir.join("model_int8.onnx"),
            &dir.join("tokenizer.json"),
            opts,
        )
    }
}

impl TextEmbedder for MiniLmEmbedder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn embed(&mut self, texts: &[&str]) -> Result<Vec<Vec<f32>>> {
        if texts.is_empty() {
            return Ok(Vec::new());
        }
        let encs = self
            .tokenizer
            .encode_batch(texts.to_vec(), true)
            .map_err(|e| ModelError::Tokenizer {
                path: self.tokenizer_path.clone(),
                message: format!("encoding failed: {e}"),
            })?;
        let b = texts.len();
        let seq = encs
            .iter()
            .map(|e| e.get_ids().len().min(self.max_len))
            .max()
            .unwrap_or(1)
            .max(1);
        let mut ids = vec![0i64; b * seq];
        let mut mask = vec![0i64; b * seq];
        let mut types = vec![0i64; b * seq];
        for (i, e) in encs.iter().enumerate() {
            let n = e.get_ids().len().min(seq);
            for j in 0..n {
                ids[i * seq + j] = e.get_ids()[j] as i64;
                mask[i * seq + j] = e.get_attention_mask()[j] as i64;
                types[i * seq + j] = e.get_type_ids()[j] as i64;
            }
        }
        let shape = [b, seq];
        let t = |v: Vec<i64>| Tensor::from_array((shape, v)).map_err(|e| self.model.run_error(e));
        let mut inputs = vec![
            ("input_ids", t(ids)?.into_dyn()),
            ("attention_mask", t(mask.clone())?.into_dyn()),
        ];
        if self.has_token_types {
            inputs.push(("token_type_ids", t(types)?.into_dyn()));
        }
        let path = self.model.path.clone();
        let outputs = self
            .model
            .session
            .run(inputs)
            .map_err(|e| ModelError::Inference {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let v = outputs
            .get("last_hidden_state")
            .ok_or_else(|| ModelError::TensorMismatch {
                path: path.clone(),
                tensor: "last_hidden_state".into(),
                expected: "in the run's outputs".into(),
                found: "missing".into(),
            })?;
        let (oshape, data) =
            v.try_extract_tensor::<f32>()
                .map_err(|e| ModelError::TensorMismatch {
                    path: path.clone(),
                    tensor: "last_hidden_state".into(),
                    expected: "float32 tensor".into(),
                    found: e.to_string(),
                })?;
        if oshape.len() != 3 || oshape[0] as usize != b || oshape[1] as usize != seq {
            return Err(ModelError::TensorMismatch {
                path,
                tensor: "last_hidden_state".into(),
                expected: format!("shape [{b}, {seq}, dim]"),
                found: format!("{:?}", &oshape[..]),
            });
        }
        let dim = oshape[2] as usize;
        let mut res = Vec::with_capacity(b);
        for i in 0..b {
            let mut acc = vec![0f32; dim];
            let mut count = 0f32;
            for j in 0..seq {
                if mask[i * seq + j] != 0 {
                    let row = &data[(i * seq + j) * dim..(i * seq + j + 1) * dim];
                    for (a, x) in acc.iter_mut().zip(row) {
                        *a += x;
                    }
                    count += 1.0;
                }
            }
            let count = count.max(1.0);
            acc.iter_mut().for_each(|a| *a /= count);
            let norm = acc.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
            acc.iter_mut().for_each(|a| *a /= norm);
            res.push(acc);
        }
        self.dim = dim;
        Ok(res)
    }
}
