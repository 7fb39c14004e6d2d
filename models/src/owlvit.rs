//! OWL-ViT / OWLv2 open-vocabulary detector for the usual Hugging Face / optimum ONNX export
//! (`zero-shot-object-detection`): inputs `input_ids` and `attention_mask` int64
//! `[num_queries, seq]` (CLIP tokens, padded to 16 with the tokenizer's pad id), `pixel_values` float `[1, 3, S, S]`;
//! outputs `logits` `[1, patches, num_queries]` and `pred_boxes` `[1, patches, 4]`
//! (normalised cx, cy, w, h); `text_embeds`/`image_embeds` may be present and are ignored.
//!
//! Pre-processing follows the HF image processors: OWL-ViT resizes to S×S (default 768);
//! OWLv2 first pads the image to a square (bottom/right, grey 0.5) and resizes to S×S
//! (default 960), so its boxes are relative to the padded square. Both use CLIP mean/std.
//! Post-processing: sigmoid, best query per patch, score threshold, per-label NMS.

use std::path::Path;

use image::RgbImage;
use ort::value::Tensor;
use tokenizers::Tokenizer;

use crate::detector::{
    Candidate, DetectOptions, Detection, Detections, Detector, LabelMatch, check_options,
    clean_labels, clip_box, nms,
};
use crate::embed::load_tokenizer;
use crate::error::{ModelError, Result};
use crate::imaging::{ChannelOrder, Normalize, check_nonempty, resize_bilinear, to_planar};
use crate::runtime::{Elem, OnnxModel, SessionOptions};

const OWL_HINT: &str = "export one with `optimum-cli export onnx --model google/owlvit-base-patch32 \
    --task zero-shot-object-detection DIR` (or google/owlv2-base-patch16-ensemble); no weights are shipped here";

/// Which OWL generation the export is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OwlVariant {
    /// OWL-ViT (v1): squash-resize to the input size.
    V1,
    /// OWLv2: pad to square, then resize.
    V2,
}

/// OWL-ViT / OWLv2 ONNX detector.
pub struct OwlVit {
    model: OnnxModel,
    tokenizer: Tokenizer,
    tokenizer_path: std::path::PathBuf,
    variant: OwlVariant,
    size: u32,
    seq_len: usize,
    fixed_queries: Option<usize>,
    pad_id: i64,
    /// Text template for each label (`{}` is replaced by the label).
    pub prompt_template: String,
}

pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

pub(crate) fn cxcywh_to_xyxy(b: &[f32], sx: f32, sy: f32) -> [f32; 4] {
    let (cx, cy, w, h) = (b[0], b[1], b[2], b[3]);
    [
        (cx - w / 2.0) * sx,
        (cy - h / 2.0) * sy,
        (cx + w / 2.0) * sx,
        (cy + h / 2.0) * sy,
    ]
}

impl OwlVit {
    /// Loads the model and its CLIP `tokenizer.json`.
    pub fn load(
        model_path: &Path,
        tokenizer_path: &Path,
        variant: OwlVariant,
        opts: &SessionOptions,
    ) -> Result<Self> {
        let mut tokenizer = load_tokenizer(tokenizer_path, OWL_HINT)?;
        // The tokenizer's own pad id (HF OWL-ViT pads with "!", id 0), else "!", else EOS.
        let pad_id = tokenizer
            .get_padding()
            .map(|p| p.pad_id)
            .or_else(|| tokenizer.token_to_id("!"))
            .or_else(|| tokenizer.token_to_id("<|endoftext|>"))
            .or_else(|| tokenizer.token_to_id("[PAD]"))
            .unwrap_or(0) as i64;
        tokenizer.with_padding(None);
        let _ = tokenizer.with_truncation(None);
        let what = match variant {
            OwlVariant::V1 => "OWL-ViT model",
            OwlVariant::V2 => "OWLv2 model",
        };
        let model = OnnxModel::load(model_path, what, OWL_HINT, opts)?;
        let ids = model.expect_input("input_ids", Elem::I64, 2)?;
        model.expect_input("attention_mask", Elem::I64, 2)?;
        let px = model.expect_input("pixel_values", Elem::F32, 4)?;
        model.expect_dim("pixel_values", &px, 1, 3)?;
        let default = match variant {
            OwlVariant::V1 => 768,
            OwlVariant::V2 => 960,
        };
        let size = match (px[2], px[3]) {
            (h, w) if h > 0 && w > 0 && h != w => {
                return Err(model.shape_error("pixel_values", "a square input", &px));
            }
            (h, _) if h > 0 => h as u32,
            _ => default,
        };
        let lg = model.expect_output("logits", Elem::F32, 3)?;
        model.expect_output("pred_boxes", Elem::F32, 3)?;
        let seq_len = if ids[1] > 0 { ids[1] as usize } else { 16 };
        let fixed_queries = (ids[0] > 0)
            .then_some(ids[0] as usize)
            .or((lg[2] > 0).then_some(lg[2] as usize));
        Ok(Self {
            model,
            tokenizer,
            tokenizer_path: tokenizer_path.to_path_buf(),
            variant,
            size,
            seq_len,
            fixed_queries,
            pad_id,
            prompt_template: "a photo of a {}".into(),
        })
    }

    /// Network input side.
    pub fn input_size(&self) -> u32 {
        self.size
    }

    /// Pixel tensor data and the (sx, sy) factors from normalised boxes to original pixels.
    pub fn preprocess(&self, img: &RgbImage) -> Result<(Vec<f32>, f32, f32)> {
        check_nonempty(img, "OWL-ViT input")?;
        let s = self.size;
        match self.variant {
            OwlVariant::V1 => {
                let r = resize_bilinear(img, s, s);
                let d = to_planar(
                    &r,
                    s as usize,
                    s as usize,
                    ChannelOrder::Rgb,
                    Normalize::CLIP,
                    [0.0; 3],
                );
                Ok((d, img.width() as f32, img.height() as f32))
            }
            OwlVariant::V2 => {
                let side = img.width().max(img.height());
                let ratio = s as f32 / side as f32;
                let w = ((img.width() as f32 * ratio).round() as u32).clamp(1, s);
                let h = ((img.height() as f32 * ratio).round() as u32).clamp(1, s);
                let r = resize_bilinear(img, w, h);
                let d = to_planar(
                    &r,
                    s as usize,
                    s as usize,
                    ChannelOrder::Rgb,
                    Normalize::CLIP,
                    [127.5; 3],
                );
                Ok((d, side as f32, side as f32))
            }
        }
    }

    /// Token ids and mask for the queries, `[q, seq_len]`.
    fn encode(&self, queries: &[String]) -> Result<(Vec<i64>, Vec<i64>)> {
        let n = queries.len();
        let mut ids = vec![self.pad_id; n * self.seq_len];
        let mut mask = vec![0i64; n * self.seq_len];
        for (i, q) in queries.iter().enumerate() {
            let e = self
                .tokenizer
                .encode(q.as_str(), true)
                .map_err(|e| ModelError::Tokenizer {
                    path: self.tokenizer_path.clone(),
                    message: format!("encoding `{q}`: {e}"),
                })?;
            let toks = e.get_ids();
            let keep = toks.len().min(self.seq_len);
            for j in 0..keep {
                ids[i * self.seq_len + j] = toks[j] as i64;
                mask[i * self.seq_len + j] = 1;
            }
            // Keep the end token if truncated.
            if toks.len() > self.seq_len && self.seq_len > 0 {
                ids[i * self.seq_len + self.seq_len - 1] = *toks.last().unwrap_or(&0) as i64;
            }
        }
        Ok((ids, mask))
    }
}

impl Detector for OwlVit {
    fn name(&self) -> &str {
        match self.variant {
            OwlVariant::V1 => "owlvit",
            OwlVariant::V2 => "owlv2",
        }
    }

    fn detect(
        &mut self,
        image: &RgbImage,
        labels: &[String],
        opts: &DetectOptions,
    ) -> Result<Detections> {
        let labels = clean_labels(labels)?;
        check_options(opts)?;
        let mut queries: Vec<String> = labels
            .iter()
            .map(|l| self.prompt_template.replace("{}", l))
            .collect();
        if let Some(f) = self.fixed_queries {
            if queries.len() > f {
                return Err(ModelError::InvalidInput(format!(
                    "model {} takes exactly {f} text queries, {} labels given",
                    self.model.path.display(),
                    queries.len()
                )));
            }
            queries.resize(f, String::new());
        }
        let (px, sx, sy) = self.preprocess(image)?;
        let (ids, mask) = self.encode(&queries)?;
        let q = queries.len();
        let s = self.size as usize;
        let err = |e: ort::Error| ModelError::Inference {
            path: self.model.path.clone(),
            message: e.to_string(),
        };
        let inputs = vec![
            (
                "input_ids",
                Tensor::from_array(([q, self.seq_len], ids))
                    .map_err(err)?
                    .into_dyn(),
            ),
            (
                "attention_mask",
                Tensor::from_array(([q, self.seq_len], mask))
                    .map_err(err)?
                    .into_dyn(),
            ),
            (
                "pixel_values",
                Tensor::from_array(([1usize, 3, s, s], px))
                    .map_err(err)?
                    .into_dyn(),
            ),
        ];
        let mut outs = self.model.run_f32(inputs, &["logits", "pred_boxes"])?;
        let (bshape, boxes) = outs.pop().expect("two outputs");
        let (lshape, logits) = outs.pop().expect("two outputs");
        if lshape.len() != 3 || lshape[0] != 1 || lshape[2] as usize != q {
            return Err(self
                .model
                .shape_error("logits", format!("[1, patches, {q}]"), &lshape));
        }
        let p = lshape[1] as usize;
        if bshape != [1, p as i64, 4] {
            return Err(self
                .model
                .shape_error("pred_boxes", format!("[1, {p}, 4]"), &bshape));
        }
        let nl = labels.len();
        let mut cands = Vec::new();
        for i in 0..p {
            let row = &logits[i * q..i * q + nl];
            let (c, &best) = row
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .expect("labels non-empty");
            let score = sigmoid(best);
            if score >= opts.min_score {
                let b = cxcywh_to_xyxy(&boxes[i * 4..i * 4 + 4], sx, sy);
                cands.push(Candidate {
                    box_xyxy: clip_box(b, image.width(), image.height()),
                    score,
                    class: c,
                });
            }
        }
        let kept = nms(cands, opts.nms_iou);
        Ok(Detections {
            detections: kept
                .iter()
                .map(|c| Detection {
                    label: labels[c.class].clone(),
                    class: labels[c.class].clone(),
                    score: c.score,
                    box_xyxy: c.box_xyxy,
                })
                .collect(),
            matches: labels
                .iter()
                .map(|l| LabelMatch {
                    label: l.clone(),
                    classes: vec![l.clone()],
                    similarity: 1.0,
                })
                .collect(),
            not_detectable: Vec::new(),
        })
    }
}
