//! Segmenters: per-pixel semantic classes ([`Segmenter`]) and promptable box → mask
//! ([`BoxSegmenter`]), with ONNX backends for a generic semantic-segmentation export
//! (per-pixel class logits) and for the Segment Anything encoder/decoder export.

use std::path::Path;

use image::RgbImage;
use ort::value::Tensor;

use crate::error::{ModelError, Result};
use crate::imaging::{ChannelOrder, Normalize, check_nonempty, resize_bilinear, to_planar};
use crate::runtime::{Elem, OnnxModel, SessionOptions};

/// A per-pixel class map at the input image's resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major class index per pixel.
    pub labels: Vec<u16>,
    /// Class names (index → name).
    pub classes: Vec<String>,
}

impl LabelMap {
    /// Class index at (x, y).
    pub fn at(&self, x: u32, y: u32) -> Option<u16> {
        (x < self.width && y < self.height).then(|| self.labels[(y * self.width + x) as usize])
    }

    /// Binary mask of one class.
    pub fn mask_of(&self, class: u16) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            data: self.labels.iter().map(|&l| l == class).collect(),
            score: 1.0,
        }
    }
}

/// A binary mask at the input image's resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major mask values.
    pub data: Vec<bool>,
    /// Backend confidence (e.g. SAM's predicted IoU).
    pub score: f32,
}

impl Mask {
    /// Number of set pixels.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// Tight bounding box `[x1, y1, x2, y2]` (exclusive max) of the set pixels.
    pub fn bbox(&self) -> Option<[u32; 4]> {
        let mut b: Option<[u32; 4]> = None;
        for (i, _) in self.data.iter().enumerate().filter(|(_, v)| **v) {
            let (x, y) = (
                (i % self.width as usize) as u32,
                (i / self.width as usize) as u32,
            );
            b = Some(match b {
                None => [x, y, x + 1, y + 1],
                Some([a, c, d, e]) => [a.min(x), c.min(y), d.max(x + 1), e.max(y + 1)],
            });
        }
        b
    }
}

/// Semantic segmentation: image → class per pixel.
pub trait Segmenter {
    /// The class names.
    fn classes(&self) -> &[String];
    /// Segments `image`; the map has the image's size.
    fn segment(&mut self, image: &RgbImage) -> Result<LabelMap>;
}

/// Promptable segmentation: image + boxes → one mask per box.
pub trait BoxSegmenter {
    /// Masks for each `[x1, y1, x2, y2]` box (image pixels), in order.
    fn segment_boxes(&mut self, image: &RgbImage, boxes: &[[f32; 4]]) -> Result<Vec<Mask>>;
}

/// Settings of [`OnnxSemanticSegmenter`].
#[derive(Debug, Clone)]
pub struct SemSegConfig {
    /// Input tensor name (default `pixel_values`).
    pub input: String,
    /// Output tensor name (default `logits`), float `[1, classes, h, w]`.
    pub output: String,
    /// Input size (w, h) when the model's is dynamic (default 512x512).
    pub size: (u32, u32),
    /// Pixel normalisation (default ImageNet).
    pub normalize: Normalize,
    /// Channel order (default RGB).
    pub order: ChannelOrder,
}

impl Default for SemSegConfig {
    fn default() -> Self {
        Self {
            input: "pixel_values".into(),
            output: "logits".into(),
            size: (512, 512),
            normalize: Normalize::IMAGENET,
            order: ChannelOrder::Rgb,
        }
    }
}

/// Generic semantic-segmentation ONNX backend (SegFormer-style HF exports and alike): the
/// image is resized to the input size, the `[1, C, h, w]` logits are arg-maxed and the class
/// map is resized (nearest) to the image.
pub struct OnnxSemanticSegmenter {
    model: OnnxModel,
    classes: Vec<String>,
    cfg: SemSegConfig,
    size: (u32, u32),
}

impl OnnxSemanticSegmenter {
    /// Loads the model; `classes` names the output channels.
    pub fn load(
        path: &Path,
        classes: Vec<String>,
        cfg: SemSegConfig,
        opts: &SessionOptions,
    ) -> Result<Self> {
        let model = OnnxModel::load(
            path,
            "semantic segmentation model",
            "export a per-pixel class-logit model (e.g. SegFormer via optimum, task semantic-segmentation)",
            opts,
        )?;
        let s = model.expect_input(&cfg.input, Elem::F32, 4)?;
        model.expect_dim(&cfg.input, &s, 0, 1)?;
        model.expect_dim(&cfg.input, &s, 1, 3)?;
        let o = model.expect_output(&cfg.output, Elem::F32, 4)?;
        model.expect_dim(&cfg.output, &o, 1, classes.len() as i64)?;
        if classes.is_empty() {
            return Err(ModelError::InvalidInput(
                "a segmenter needs at least one class name".into(),
            ));
        }
        let size = if s[2] > 0 && s[3] > 0 {
            (s[3] as u32, s[2] as u32)
        } else {
            cfg.size
        };
        Ok(Self {
            model,
            classes,
            cfg,
            size,
        })
    }
}

impl Segmenter for OnnxSemanticSegmenter {
    fn classes(&self) -> &[String] {
        &self.classes
    }

    fn segment(&mut self, image: &RgbImage) -> Result<LabelMap> {
        check_nonempty(image, "segmenter input")?;
        let (w, h) = self.size;
        let r = resize_bilinear(image, w, h);
        let px = to_planar(
            &r,
            w as usize,
            h as usize,
            self.cfg.order,
            self.cfg.normalize,
            [0.0; 3],
        );
        let t = Tensor::from_array(([1usize, 3, h as usize, w as usize], px))
            .map_err(|e| self.model.run_error(e))?;
        let out_name = self.cfg.output.clone();
        let input = self.cfg.input.clone();
        let (shape, logits) = self
            .model
            .run_f32(vec![(input.as_str(), t.into_dyn())], &[out_name.as_str()])?
            .remove(0);
        let c = self.classes.len();
        if shape.len() != 4
            || shape[0] != 1
            || shape[1] as usize != c
            || shape[2] <= 0
            || shape[3] <= 0
        {
            return Err(self
                .model
                .shape_error(&out_name, format!("[1, {c}, h, w]"), &shape));
        }
        let (oh, ow) = (shape[2] as usize, shape[3] as usize);
        let plane = oh * ow;
        let (iw, ih) = (image.width() as usize, image.height() as usize);
        let mut labels = vec![0u16; iw * ih];
        // Arg-max at the output resolution, then nearest resize.
        let mut small = vec![0u16; plane];
        for (i, s) in small.iter_mut().enumerate() {
            let mut best = (0usize, f32::MIN);
            for k in 0..c {
                let v = logits[k * plane + i];
                if v > best.1 {
                    best = (k, v);
                }
            }
            *s = best.0 as u16;
        }
        for y in 0..ih {
            let sy = ((y as f64 + 0.5) * oh as f64 / ih as f64) as usize;
            for x in 0..iw {
                let sx = ((x as f64 + 0.5) * ow as f64 / iw as f64) as usize;
                labels[y * iw + x] = small[sy.min(oh - 1) * ow + sx.min(ow - 1)];
            }
        }
        Ok(LabelMap {
            width: image.width(),
            height: image.height(),
            labels,
            classes: self.classes.clone(),
        })
    }
}

const SAM_HINT: &str = "export the Segment Anything image encoder (input `image` [1,3,1024,1024], output \
    `image_embeddings`) and the prompt decoder with segment_anything/scripts/export_onnx_model.py; no weights \
    are shipped here";

/// Segment Anything (SAM) box-prompt backend on the official ONNX decoder export (inputs
/// `image_embeddings`, `point_coords`, `point_labels`, `mask_input`, `has_mask_input`,
/// `orig_im_size`; output `masks` at the original size) and an encoder export (input
/// `image` `[1,3,S,S]`, pixels 0..255 normalised with ImageNet mean/std ×255, longest side
/// resized to S and padded bottom/right; output `image_embeddings`).
pub struct SamSegmenter {
    encoder: OnnxModel,
    decoder: OnnxModel,
    size: u32,
    /// Logit threshold of a mask pixel (default 0.0).
    pub mask_threshold: f32,
}

impl SamSegmenter {
    /// Loads both models.
    pub fn load(encoder: &Path, decoder: &Path, opts: &SessionOptions) -> Result<Self> {
        let encoder = OnnxModel::load(encoder, "SAM image encoder", SAM_HINT, opts)?;
        let decoder = OnnxModel::load(decoder, "SAM prompt decoder", SAM_HINT, opts)?;
        let s = encoder.expect_input("image", Elem::F32, 4)?;
        if s[2] <= 0 || s[2] != s[3] {
            return Err(encoder.shape_error("image", "a fixed square [1, 3, S, S]", &s));
        }
        encoder.expect_output("image_embeddings", Elem::F32, 4)?;
        decoder.expect_input("image_embeddings", Elem::F32, 4)?;
        decoder.expect_input("point_coords", Elem::F32, 3)?;
        decoder.expect_input("point_labels", Elem::F32, 2)?;
        decoder.expect_input("mask_input", Elem::F32, 4)?;
        decoder.expect_input("has_mask_input", Elem::F32, 1)?;
        decoder.expect_input("orig_im_size", Elem::F32, 1)?;
        decoder.expect_output("masks", Elem::F32, 4)?;
        Ok(Self {
            encoder,
            decoder,
            size: s[2] as u32,
            mask_threshold: 0.0,
        })
    }
}

impl BoxSegmenter for SamSegmenter {
    fn segment_boxes(&mut self, image: &RgbImage, boxes: &[[f32; 4]]) -> Result<Vec<Mask>> {
        check_nonempty(image, "SAM input")?;
        if boxes.is_empty() {
            return Ok(Vec::new());
        }
        let s = self.size;
        let (w, h) = (image.width(), image.height());
        let scale = s as f32 / w.max(h) as f32;
        let (nw, nh) = (
            ((w as f32 * scale).round() as u32).clamp(1, s),
            ((h as f32 * scale).round() as u32).clamp(1, s),
        );
        let r = resize_bilinear(image, nw, nh);
        let norm = Normalize {
            scale: 1.0,
            mean: [123.675, 116.28, 103.53],
            std: [58.395, 57.12, 57.375],
        };
        // Padding is 0 after normalisation: fill with the mean.
        let px = to_planar(
            &r,
            s as usize,
            s as usize,
            ChannelOrder::Rgb,
            norm,
            [123.675, 116.28, 103.53],
        );
        let t = Tensor::from_array(([1usize, 3, s as usize, s as usize], px))
            .map_err(|e| self.encoder.run_error(e))?;
        let (eshape, emb) = self
            .encoder
            .run_f32(vec![("image", t.into_dyn())], &["image_embeddings"])?
            .remove(0);
        let eshape: Vec<usize> = eshape.iter().map(|&d| d.max(0) as usize).collect();
        let mut out = Vec::with_capacity(boxes.len());
        for b in boxes {
            if b.iter().any(|v| !v.is_finite()) || b[2] <= b[0] || b[3] <= b[1] {
                return Err(ModelError::InvalidInput(format!(
                    "box {b:?} is not a valid [x1, y1, x2, y2]"
                )));
            }
            let err = |e: ort::Error| ModelError::Inference {
                path: self.decoder.path.clone(),
                message: e.to_string(),
            };
            let coords = vec![b[0] * scale, b[1] * scale, b[2] * scale, b[3] * scale];
            let inputs = vec![
                (
                    "image_embeddings",
                    Tensor::from_array((eshape.clone(), emb.clone()))
                        .map_err(err)?
                        .into_dyn(),
                ),
                (
                    "point_coords",
                    Tensor::from_array(([1usize, 2, 2], coords))
                        .map_err(err)?
                        .into_dyn(),
                ),
                (
                    "point_labels",
                    Tensor::from_array(([1usize, 2], vec![2f32, 3.0]))
                        .map_err(err)?
                        .into_dyn(),
                ),
                (
                    "mask_input",
                    Tensor::from_array(([1usize, 1, 256, 256], vec![0f32; 256 * 256]))
                        .map_err(err)?
                        .into_dyn(),
                ),
                (
                    "has_mask_input",
                    Tensor::from_array(([1usize], vec![0f32]))
                        .map_err(err)?
                        .into_dyn(),
                ),
                (
                    "orig_im_size",
                    Tensor::from_array(([2usize], vec![h as f32, w as f32]))
                        .map_err(err)?
                        .into_dyn(),
                ),
            ];
            let want_iou = self.decoder.has_output("iou_predictions");
            let names: &[&str] = if want_iou {
                &["masks", "iou_predictions"]
            } else {
                &["masks"]
            };
            let mut res = self.decoder.run_f32(inputs, names)?;
            let (mshape, m) = res.remove(0);
            if mshape.len() != 4 || mshape[2] != h as i64 || mshape[3] != w as i64 || mshape[1] < 1
            {
                return Err(self.decoder.shape_error(
                    "masks",
                    format!("[1, k, {h}, {w}]"),
                    &mshape,
                ));
            }
            let ious = if want_iou { res.remove(0).1 } else { vec![1.0] };
            // Best of the k masks by predicted IoU.
            let k = mshape[1] as usize;
            let bi = (0..k)
                .max_by(|&a, &c| {
                    ious.get(a)
                        .unwrap_or(&0.0)
                        .total_cmp(ious.get(c).unwrap_or(&0.0))
                })
                .unwrap_or(0);
            let plane = (w * h) as usize;
            out.push(Mask {
                width: w,
                height: h,
                data: m[bi * plane..(bi + 1) * plane]
                    .iter()
                    .map(|&v| v > self.mask_threshold)
                    .collect(),
                score: *ious.get(bi).unwrap_or(&1.0),
            });
        }
        Ok(out)
    }
}
