//! Grounding DINO open-vocabulary detector for its two common ONNX exports:
//!
//! - Hugging Face / optimum (`GroundingDinoForObjectDetection`): inputs `pixel_values`
//!   `[1,3,H,W]`, `input_ids`, `token_type_ids`, `attention_mask` int64 `[1,seq]`,
//!   `pixel_mask` int64 `[1,H,W]`; outputs `logits` `[1,queries,256]`, `pred_boxes`
//!   `[1,queries,4]`.
//! - The original IDEA-Research export: inputs `img`, `input_ids`, `attention_mask`,
//!   `position_ids`, `token_type_ids`, `text_token_mask` `[1,seq,seq]` (bool); outputs
//!   `logits`, `boxes`. Position ids and the phrase-block attention mask are computed here as
//!   the original `generate_masks_with_special_tokens_and_transfer_map` does.
//!
//! Pre-processing: RGB, ImageNet mean/std, resized so the shorter side is 800 and the longer
//! at most 1333 (or exactly to the model's fixed input size). The prompt is the labels,
//! lower-cased, joined as `"car . person ."` and tokenised with the BERT tokenizer. Each
//! query's score for a label is the highest sigmoid over that label's tokens; the best
//! label wins, thresholded by `min_score` (the usual box threshold, 0.35), then per-label NMS.
//! Boxes are normalised cx, cy, w, h of the (unpadded) image.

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
use crate::owlvit::{cxcywh_to_xyxy, sigmoid};
use crate::runtime::{Elem, OnnxModel, SessionOptions};

const GDINO_HINT: &str = "export one with optimum (IDEA-Research/grounding-dino-tiny) or the \
    GroundingDINO repository's ONNX export; it needs the matching bert-base-uncased tokenizer.json; \
    no weights are shipped here";

/// Which export signature a model has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GdinoSignature {
    /// `pixel_values`, `pixel_mask`, ... → `logits`, `pred_boxes`.
    HuggingFace,
    /// `img`, `position_ids`, `text_token_mask`, ... → `logits`, `boxes`.
    Original,
}

/// Grounding DINO ONNX detector.
pub struct GroundingDino {
    model: OnnxModel,
    tokenizer: Tokenizer,
    tokenizer_path: std::path::PathBuf,
    signature: GdinoSignature,
    fixed_hw: Option<(u32, u32)>,
    fixed_seq: Option<usize>,
    mask_is_bool: bool,
    specials: Vec<u32>,
    /// Shorter-side target of the resize (default 800).
    pub shortest_edge: u32,
    /// Longer-side cap of the resize (default 1333).
    pub longest_edge: u32,
    /// Text length the model's logits cover (default 256).
    pub max_text_len: usize,
}

/// Position ids and the `[seq, seq]` phrase-block attention mask of the original Grounding
/// DINO: tokens attend within their phrase (delimited by special tokens), positions restart
/// at each phrase.
pub fn phrase_masks(ids: &[i64], specials: &[u32]) -> (Vec<bool>, Vec<i64>) {
    let n = ids.len();
    let mut mask = vec![false; n * n];
    for i in 0..n {
        mask[i * n + i] = true;
    }
    let mut pos = vec![0i64; n];
    let mut prev: usize = 0;
    for (col, &id) in ids.iter().enumerate() {
        if !specials.contains(&(id as u32)) {
            continue;
        }
        if col == 0 || col == n - 1 {
            mask[col * n + col] = true;
            pos[col] = 0;
        } else {
            for r in prev + 1..=col {
                for c in prev + 1..=col {
                    mask[r * n + c] = true;
                }
                pos[r] = (r - prev - 1) as i64;
            }
        }
        prev = col;
    }
    (mask, pos)
}

impl GroundingDino {
    /// Loads the model (signature detected from its input names) and its BERT tokenizer.
    pub fn load(model_path: &Path, tokenizer_path: &Path, opts: &SessionOptions) -> Result<Self> {
        let mut tokenizer = load_tokenizer(tokenizer_path, GDINO_HINT)?;
        tokenizer.with_padding(None);
        let _ = tokenizer.with_truncation(None);
        let model = OnnxModel::load(model_path, "Grounding DINO model", GDINO_HINT, opts)?;
        let signature = if model.has_input("img") && model.has_input("text_token_mask") {
            GdinoSignature::Original
        } else {
            GdinoSignature::HuggingFace
        };
        let (img_name, box_name) = match signature {
            GdinoSignature::HuggingFace => ("pixel_values", "pred_boxes"),
            GdinoSignature::Original => ("img", "boxes"),
        };
        let px = model.expect_input(img_name, Elem::F32, 4)?;
        model.expect_dim(img_name, &px, 1, 3)?;
        let ids = model.expect_input("input_ids", Elem::I64, 2)?;
        let mask_is_bool = model.expect_input("attention_mask", Elem::I64, 2).is_err();
        if mask_is_bool {
            model.expect_input("attention_mask", Elem::Bool, 2)?;
        }
        model.expect_input("token_type_ids", Elem::I64, 2)?;
        match signature {
            GdinoSignature::HuggingFace => {
                if model.has_input("pixel_mask") {
                    model.expect_input("pixel_mask", Elem::I64, 3)?;
                }
            }
            GdinoSignature::Original => {
                model.expect_input("position_ids", Elem::I64, 2)?;
                model.expect_input("text_token_mask", Elem::Bool, 3)?;
            }
        }
        let lg = model.expect_output("logits", Elem::F32, 3)?;
        model.expect_output(box_name, Elem::F32, 3)?;
        let fixed_hw = (px[2] > 0 && px[3] > 0).then(|| (px[3] as u32, px[2] as u32));
        let fixed_seq = (ids[1] > 0).then_some(ids[1] as usize);
        let specials = ["[CLS]", "[SEP]", ".", "?"]
            .iter()
            .filter_map(|t| tokenizer.token_to_id(t))
            .collect();
        Ok(Self {
            model,
            tokenizer,
            tokenizer_path: tokenizer_path.to_path_buf(),
            signature,
            fixed_hw,
            fixed_seq,
            mask_is_bool,
            specials,
            shortest_edge: 800,
            longest_edge: 1333,
            max_text_len: if lg[2] > 0 { lg[2] as usize } else { 256 },
        })
    }

    /// The detected export signature.
    pub fn signature(&self) -> GdinoSignature {
        self.signature
    }

    /// Network input size (w, h) for an image of size (w, h).
    pub fn input_size(&self, w: u32, h: u32) -> (u32, u32) {
        if let Some(hw) = self.fixed_hw {
            return hw;
        }
        let (short, long) = (w.min(h) as f32, w.max(h) as f32);
        let mut s = self.shortest_edge as f32 / short;
        if long * s > self.longest_edge as f32 {
            s = self.longest_edge as f32 / long;
        }
        (
            ((w as f32 * s).round() as u32).max(1),
            ((h as f32 * s).round() as u32).max(1),
        )
    }

    /// The caption for a label set and each label's character span in it.
    pub fn caption(labels: &[String]) -> (String, Vec<(usize, usize)>) {
        let mut cap = String::new();
        let mut spans = Vec::new();
        for l in labels {
            let l = l.to_lowercase();
            let s = cap.len();
            cap.push_str(&l);
            spans.push((s, cap.len()));
            cap.push_str(" . ");
        }
        (cap.trim_end().to_string(), spans)
    }
}

/// The caption as the model takes it: token ids, types, attention and the tokens of each label.
struct TextInputs {
    ids: Vec<i64>,
    types: Vec<i64>,
    attn: Vec<i64>,
    label_tokens: Vec<Vec<usize>>,
}

/// The model's raw outputs: per query, a logit per token and a box (cx, cy, w, h; relative).
struct QueryScores {
    logits: Vec<f32>,
    boxes: Vec<f32>,
    queries: usize,
    tokens: usize,
}

impl QueryScores {
    /// Each query's best label (the max token sigmoid over the label's tokens) where it
    /// reaches `min_score`, with its box in pixels.
    fn candidates(
        &self,
        label_tokens: &[Vec<usize>],
        image: &RgbImage,
        min_score: f32,
    ) -> Vec<Candidate> {
        let (nq, nt) = (self.queries, self.tokens);
        let mut cands = Vec::new();
        for q in 0..nq {
            let row = &self.logits[q * nt..(q + 1) * nt];
            let mut best: Option<(usize, f32)> = None;
            for (li, toks) in label_tokens.iter().enumerate() {
                let s = toks
                    .iter()
                    .filter(|&&j| j < nt)
                    .map(|&j| sigmoid(row[j]))
                    .fold(0.0, f32::max);
                if best.is_none_or(|(_, b)| s > b) {
                    best = Some((li, s));
                }
            }
            if let Some((class, score)) = best
                && score >= min_score
            {
                let b = cxcywh_to_xyxy(
                    &self.boxes[q * 4..q * 4 + 4],
                    image.width() as f32,
                    image.height() as f32,
                );
                cands.push(Candidate {
                    box_xyxy: clip_box(b, image.width(), image.height()),
                    score,
                    class,
                });
            }
        }
        cands
    }
}

impl GroundingDino {
    /// Tokenises the caption of `labels` (truncated to the model's text length, padded to
    /// its fixed sequence length if it has one) and finds each label's tokens.
    fn text_inputs(&self, labels: &[String]) -> Result<TextInputs> {
        let (caption, spans) = Self::caption(labels);
        let enc =
            self.tokenizer
                .encode(caption.as_str(), true)
                .map_err(|e| ModelError::Tokenizer {
                    path: self.tokenizer_path.clone(),
                    message: format!("encoding `{caption}`: {e}"),
                })?;
        let limit = self.max_text_len.min(self.fixed_seq.unwrap_or(usize::MAX));
        let mut ids: Vec<i64> = enc.get_ids().iter().map(|&i| i as i64).collect();
        let mut offsets = enc.get_offsets().to_vec();
        let mut special: Vec<bool> = enc
            .get_special_tokens_mask()
            .iter()
            .map(|&m| m != 0)
            .collect();
        let mut types: Vec<i64> = enc.get_type_ids().iter().map(|&i| i as i64).collect();
        if ids.len() > limit {
            ids.truncate(limit);
            offsets.truncate(limit);
            special.truncate(limit);
            types.truncate(limit);
        }
        let mut attn = vec![1i64; ids.len()];
        if let Some(f) = self.fixed_seq {
            while ids.len() < f {
                ids.push(0);
                offsets.push((0, 0));
                special.push(true);
                types.push(0);
                attn.push(0);
            }
        }
        let seq = ids.len();
        // Tokens of each label.
        let label_tokens: Vec<Vec<usize>> = spans
            .iter()
            .map(|&(s, e)| {
                (0..seq)
                    .filter(|&j| {
                        !special[j]
                            && attn[j] == 1
                            && offsets[j].0 >= s
                            && offsets[j].1 <= e
                            && offsets[j].1 > offsets[j].0
                    })
                    .collect()
            })
            .collect();
        Ok(TextInputs {
            ids,
            types,
            attn,
            label_tokens,
        })
    }

    /// Runs the model on `image` and the caption; checks the output shapes.
    fn run(&mut self, image: &RgbImage, text: &TextInputs) -> Result<QueryScores> {
        let seq = text.ids.len();
        let (nw, nh) = self.input_size(image.width(), image.height());
        let resized = resize_bilinear(image, nw, nh);
        let px = to_planar(
            &resized,
            nw as usize,
            nh as usize,
            ChannelOrder::Rgb,
            Normalize::IMAGENET,
            [0.0; 3],
        );
        let path = self.model.path.clone();
        let err = |e: ort::Error| ModelError::Inference {
            path: path.clone(),
            message: e.to_string(),
        };
        let t = |v: Vec<i64>| Tensor::from_array(([1usize, seq], v)).map_err(err);
        let img_name = match self.signature {
            GdinoSignature::HuggingFace => "pixel_values",
            GdinoSignature::Original => "img",
        };
        let mut inputs = vec![
            (
                img_name,
                Tensor::from_array(([1usize, 3, nh as usize, nw as usize], px))
                    .map_err(err)?
                    .into_dyn(),
            ),
            ("input_ids", t(text.ids.clone())?.into_dyn()),
            ("token_type_ids", t(text.types.clone())?.into_dyn()),
        ];
        if self.mask_is_bool {
            let m: Vec<bool> = text.attn.iter().map(|&a| a == 1).collect();
            inputs.push((
                "attention_mask",
                Tensor::from_array(([1usize, seq], m))
                    .map_err(err)?
                    .into_dyn(),
            ));
        } else {
            inputs.push(("attention_mask", t(text.attn.clone())?.into_dyn()));
        }
        let box_name = match self.signature {
            GdinoSignature::HuggingFace => {
                if self.model.has_input("pixel_mask") {
                    let pm = vec![1i64; (nw * nh) as usize];
                    inputs.push((
                        "pixel_mask",
                        Tensor::from_array(([1usize, nh as usize, nw as usize], pm))
                            .map_err(err)?
                            .into_dyn(),
                    ));
                }
                "pred_boxes"
            }
            GdinoSignature::Original => {
                let (mask, pos) = phrase_masks(&text.ids, &self.specials);
                inputs.push(("position_ids", t(pos)?.into_dyn()));
                inputs.push((
                    "text_token_mask",
                    Tensor::from_array(([1usize, seq, seq], mask))
                        .map_err(err)?
                        .into_dyn(),
                ));
                "boxes"
            }
        };
        let mut outs = self.model.run_f32(inputs, &["logits", box_name])?;
        let (bshape, boxes) = outs.pop().expect("two outputs");
        let (lshape, logits) = outs.pop().expect("two outputs");
        if lshape.len() != 3 || lshape[0] != 1 || (lshape[2] as usize) < seq.min(self.max_text_len)
        {
            return Err(self.model.shape_error(
                "logits",
                format!("[1, queries, >= {seq}]"),
                &lshape,
            ));
        }
        let (nq, nt) = (lshape[1] as usize, lshape[2] as usize);
        if bshape != [1, nq as i64, 4] {
            return Err(self
                .model
                .shape_error(box_name, format!("[1, {nq}, 4]"), &bshape));
        }
        Ok(QueryScores {
            logits,
            boxes,
            queries: nq,
            tokens: nt,
        })
    }
}

impl Detector for GroundingDino {
    fn name(&self) -> &str {
        "grounding-dino"
    }

    fn detect(
        &mut self,
        image: &RgbImage,
        labels: &[String],
        opts: &DetectOptions,
    ) -> Result<Detections> {
        let labels = clean_labels(labels)?;
        check_options(opts)?;
        check_nonempty(image, "Grounding DINO input")?;
        let text = self.text_inputs(&labels)?;
        let scores = self.run(image, &text)?;
        let cands = scores.candidates(&text.label_tokens, image, opts.min_score);
        let label_tokens = text.label_tokens;
        let kept = nms(cands, opts.nms_iou);
        let not_detectable: Vec<String> = labels
            .iter()
            .zip(&label_tokens)
            .filter(|(_, t)| t.is_empty())
            .map(|(l, _)| l.clone())
            .collect();
        Ok(Detections {
            detections: kept
                .iter()
                .map(|c| Detection {
                    label: labels[c.class].clone(),
                    class: labels[c.class].to_lowercase(),
                    score: c.score,
                    box_xyxy: c.box_xyxy,
                })
                .collect(),
            matches: labels
                .iter()
                .zip(&label_tokens)
                .map(|(l, t)| LabelMatch {
                    label: l.clone(),
                    classes: if t.is_empty() {
                        vec![]
                    } else {
                        vec![l.to_lowercase()]
                    },
                    similarity: if t.is_empty() { 0.0 } else { 1.0 },
                })
                .collect(),
            not_detectable,
        })
    }
}
