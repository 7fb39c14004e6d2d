//! YOLOX (COCO) detector backend: letterbox preprocessing, grid/stride decoding, NMS.

use std::path::Path;

use image::RgbImage;
use ort::value::Tensor;

use crate::detector::{
    Candidate, DetectOptions, Detection, Detections, Detector, LabelMatch, check_options,
    clean_labels, clip_box, nms,
};
use crate::error::{ModelError, Result};
use crate::imaging::{ChannelOrder, Letterbox, Normalize, check_nonempty, letterbox, to_planar};
use crate::runtime::{Elem, OnnxModel, SessionOptions};

const YOLOX_HINT: &str = "the YOLOX-nano ONNX export (input `images` [1,3,416,416], output `output` \
    [1,3549,85]) and coco_classes.txt live in ../shared/data/models/yolox/ (see shared/data/README.md)";

/// Strides of the YOLOX heads.
pub const YOLOX_STRIDES: [u32; 3] = [8, 16, 32];
/// Letterbox padding value.
pub const YOLOX_PAD: f32 = 114.0;

/// A YOLOX ONNX model (input `images` float `[1,3,H,W]` BGR 0..255, output `output`
/// `[1,N,5+C]` raw) with its class names.
pub struct Yolox {
    model: OnnxModel,
    classes: Vec<String>,
    net_w: u32,
    net_h: u32,
    /// Per anchor: (grid x, grid y, stride).
    grid: Vec<(f32, f32, f32)>,
    /// Also run on overlapping square tiles of wide images (off by default): more small
    /// objects, at one extra inference per tile.
    pub tiling: Option<Tiling>,
}

/// Tiling of wide (or tall) images into overlapping squares whose side is the image's
/// shorter side; results of the full image and the tiles are merged by NMS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tiling {
    /// Tile only when the longer side is at least this many times the shorter (default 1.3).
    pub min_aspect: f32,
    /// Minimum overlap between neighbouring tiles, as a fraction of the tile side (default 0.2).
    pub overlap: f32,
}

impl Default for Tiling {
    fn default() -> Self {
        Self {
            min_aspect: 1.3,
            overlap: 0.2,
        }
    }
}

/// Tile rectangles `(x, y, side)` for an image, empty when no tiling applies.
pub fn tile_rects(w: u32, h: u32, t: &Tiling) -> Vec<(u32, u32, u32)> {
    let (long, short) = (w.max(h), w.min(h));
    if short == 0 || (long as f32) < t.min_aspect * short as f32 {
        return Vec::new();
    }
    let step = ((short as f32) * (1.0 - t.overlap.clamp(0.0, 0.9))).max(1.0);
    let n = (((long - short) as f32 / step).ceil() as u32).max(1) + 1;
    (0..n)
        .map(|i| {
            let off = ((long - short) as f32 * i as f32 / (n - 1) as f32).round() as u32;
            if w >= h {
                (off, 0, short)
            } else {
                (0, off, short)
            }
        })
        .collect()
}

/// Reads a class list, one name a line.
pub fn load_class_names(path: &Path, hint: &str) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelError::ModelMissing {
        what: "class list".into(),
        path: path.to_path_buf(),
        hint: format!("{e}; {hint}"),
    })?;
    let names: Vec<String> = text
        .lines()
        .map(|l| l.trim().to_string())
        .filter(|l| !l.is_empty())
        .collect();
    if names.is_empty() {
        return Err(ModelError::InvalidInput(format!(
            "class list {} is empty",
            path.display()
        )));
    }
    Ok(names)
}

impl Yolox {
    /// Loads the model and its class list (one class a line).
    pub fn load(model_path: &Path, classes_path: &Path, opts: &SessionOptions) -> Result<Self> {
        let classes = load_class_names(classes_path, YOLOX_HINT)?;
        Self::with_classes(model_path, classes, opts)
    }

    /// Loads `yolox_nano.onnx` and `coco_classes.txt` from one folder.
    pub fn from_dir(dir: &Path, opts: &SessionOptions) -> Result<Self> {
        Self::load(
            &dir.join("yolox_nano.onnx"),
            &dir.join("coco_classes.txt"),
            opts,
        )
    }

    /// Loads the model with class names given in memory.
    pub fn with_classes(
        model_path: &Path,
        classes: Vec<String>,
        opts: &SessionOptions,
    ) -> Result<Self> {
        let model = OnnxModel::load(model_path, "YOLOX model", YOLOX_HINT, opts)?;
        let ishape = model.expect_input("images", Elem::F32, 4)?;
        model.expect_dim("images", &ishape, 0, 1)?;
        model.expect_dim("images", &ishape, 1, 3)?;
        let (net_h, net_w) = (ishape[2], ishape[3]);
        if net_h <= 0 || net_w <= 0 || net_h % 32 != 0 || net_w % 32 != 0 {
            return Err(model.shape_error("images", "fixed H and W, multiples of 32", &ishape));
        }
        let (net_w, net_h) = (net_w as u32, net_h as u32);
        let mut grid = Vec::new();
        for s in YOLOX_STRIDES {
            let (gw, gh) = (net_w / s, net_h / s);
            for y in 0..gh {
                for x in 0..gw {
                    grid.push((x as f32, y as f32, s as f32));
                }
            }
        }
        let oshape = model.expect_output("output", Elem::F32, 3)?;
        model.expect_dim("output", &oshape, 1, grid.len() as i64)?;
        model.expect_dim("output", &oshape, 2, 5 + classes.len() as i64)?;
        Ok(Self {
            model,
            classes,
            net_w,
            net_h,
            grid,
            tiling: None,
        })
    }

    /// The detector's class names.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// Network input size (width, height).
    pub fn input_size(&self) -> (u32, u32) {
        (self.net_w, self.net_h)
    }

    /// Letterboxes `img` into the planar BGR 0..255 input tensor data.
    pub fn preprocess(&self, img: &RgbImage) -> Result<(Vec<f32>, Letterbox)> {
        check_nonempty(img, "YOLOX input")?;
        let (resized, lb) = letterbox(img, self.net_w, self.net_h);
        let data = to_planar(
            &resized,
            self.net_w as usize,
            self.net_h as usize,
            ChannelOrder::Bgr,
            Normalize::RAW,
            [YOLOX_PAD; 3],
        );
        Ok((data, lb))
    }

    /// Runs the network on preprocessed data; returns the raw `[N, 5+C]` rows.
    pub fn infer(&mut self, data: Vec<f32>) -> Result<Vec<f32>> {
        let shape = [1usize, 3, self.net_h as usize, self.net_w as usize];
        let t = Tensor::from_array((shape, data)).map_err(|e| self.model.run_error(e))?;
        let mut outs = self
            .model
            .run_f32(vec![("images", t.into_dyn())], &["output"])?;
        let (shape, raw) = outs.remove(0);
        let want = [1, self.grid.len() as i64, 5 + self.classes.len() as i64];
        if shape != want {
            return Err(self
                .model
                .shape_error("output", format!("shape {want:?}"), &shape));
        }
        Ok(raw)
    }

    /// Decodes raw rows into per-class candidates in original pixels, keeping only classes
    /// whose `wanted` flag is set, then applies NMS. Fails if `raw` or `wanted` do not fit the model.
    pub fn postprocess(
        &self,
        raw: &[f32],
        lb: &Letterbox,
        orig: (u32, u32),
        wanted: &[bool],
        opts: &DetectOptions,
    ) -> Result<Vec<Candidate>> {
        let nc = self.classes.len();
        let row_len = 5 + nc;
        if raw.len() != self.grid.len() * row_len || wanted.len() != nc {
            return Err(ModelError::InvalidInput(format!(
                "YOLOX postprocess needs {} raw values and {nc} class flags, got {} and {}",
                self.grid.len() * row_len,
                raw.len(),
                wanted.len()
            )));
        }
        if lb.ratio <= 0.0 || !lb.ratio.is_finite() {
            return Err(ModelError::InvalidInput(format!(
                "letterbox ratio {} is not positive",
                lb.ratio
            )));
        }
        let mut cands = Vec::new();
        for (i, &(gx, gy, s)) in self.grid.iter().enumerate() {
            let r = &raw[i * row_len..(i + 1) * row_len];
            let obj = r[4];
            if obj < opts.min_score {
                continue;
            }
            let mut best: Option<(usize, f32)> = None;
            for (c, &p) in r[5..].iter().enumerate() {
                if wanted[c] {
                    let sc = obj * p;
                    if sc >= opts.min_score && best.is_none_or(|(_, b)| sc > b) {
                        best = Some((c, sc));
                    }
                }
            }
            let Some((class, score)) = best else { continue };
            let cx = (r[0] + gx) * s;
            let cy = (r[1] + gy) * s;
            let w = r[2].exp() * s;
            let h = r[3].exp() * s;
            let b = [
                (cx - w / 2.0) / lb.ratio,
                (cy - h / 2.0) / lb.ratio,
                (cx + w / 2.0) / lb.ratio,
                (cy + h / 2.0) / lb.ratio,
            ];
            cands.push(Candidate {
                box_xyxy: clip_box(b, orig.0, orig.1),
                score,
                class,
            });
        }
        Ok(nms(cands, opts.nms_iou))
    }

    /// Detects the classes with indices in `classes` (pre + inference + post).
    pub fn detect_classes(
        &mut self,
        img: &RgbImage,
        classes: &[usize],
        opts: &DetectOptions,
    ) -> Result<Vec<Candidate>> {
        check_options(opts)?;
        let mut wanted = vec![false; self.classes.len()];
        for &c in classes {
            if c >= wanted.len() {
                return Err(ModelError::InvalidInput(format!(
                    "class index {c} out of range (model has {} classes)",
                    wanted.len()
                )));
            }
            wanted[c] = true;
        }
        let (data, lb) = self.preprocess(img)?;
        let raw = self.infer(data)?;
        let full = self.postprocess(&raw, &lb, (img.width(), img.height()), &wanted, opts)?;
        let Some(t) = self.tiling else {
            return Ok(full);
        };
        let rects = tile_rects(img.width(), img.height(), &t);
        if rects.is_empty() {
            return Ok(full);
        }
        let mut all = full;
        for (x, y, side) in rects {
            let tile = image::imageops::crop_imm(img, x, y, side, side).to_image();
            let (data, lb) = self.preprocess(&tile)?;
            let raw = self.infer(data)?;
            for mut c in self.postprocess(&raw, &lb, (side, side), &wanted, opts)? {
                // Boxes cut by an inner tile border are left to the neighbour or the full pass.
                let b = c.box_xyxy;
                let cut = |v: f32, edge: u32, image_edge: bool| {
                    !image_edge && (v - edge as f32).abs() < 2.0
                };
                if cut(b[0], 0, x == 0)
                    || cut(b[1], 0, y == 0)
                    || cut(b[2], side, x + side >= img.width())
                    || cut(b[3], side, y + side >= img.height())
                {
                    continue;
                }
                c.box_xyxy = [
                    b[0] + x as f32,
                    b[1] + y as f32,
                    b[2] + x as f32,
                    b[3] + y as f32,
                ];
                all.push(c);
            }
        }
        Ok(nms(all, opts.nms_iou))
    }

    /// Index of a class by (case-insensitive) name.
    pub fn class_index(&self, name: &str) -> Option<usize> {
        self.classes
            .iter()
            .position(|c| c.eq_ignore_ascii_case(name.trim()))
    }
}

/// Turns candidates into detections for requested labels: `label_classes[i]` lists the
/// class indices label `i` was matched to.
pub(crate) fn assign_labels(
    cands: &[Candidate],
    labels: &[String],
    label_classes: &[Vec<usize>],
    class_names: &[String],
) -> Vec<Detection> {
    let mut out = Vec::new();
    for c in cands {
        for (l, cls) in labels.iter().zip(label_classes) {
            if cls.contains(&c.class) {
                out.push(Detection {
                    label: l.clone(),
                    class: class_names[c.class].clone(),
                    score: c.score,
                    box_xyxy: c.box_xyxy,
                });
            }
        }
    }
    out
}

/// Closed vocabulary: a label is detectable only if it names a COCO class exactly
/// (case-insensitive). Use [`crate::OpenVocabYolox`] for synonyms and phrases.
impl Detector for Yolox {
    fn name(&self) -> &str {
        "yolox"
    }

    fn detect(
        &mut self,
        image: &RgbImage,
        labels: &[String],
        opts: &DetectOptions,
    ) -> Result<Detections> {
        let labels = clean_labels(labels)?;
        let mut label_classes = Vec::new();
        let mut matches = Vec::new();
        let mut not_detectable = Vec::new();
        for l in &labels {
            let idx = self.class_index(l);
            matches.push(LabelMatch {
                label: l.clone(),
                classes: idx.iter().map(|&i| self.classes[i].clone()).collect(),
                similarity: if idx.is_some() { 1.0 } else { 0.0 },
            });
            if idx.is_none() {
                not_detectable.push(l.clone());
            }
            label_classes.push(idx.into_iter().collect::<Vec<_>>());
        }
        let all: Vec<usize> = label_classes.iter().flatten().copied().collect();
        let detections = if all.is_empty() {
            check_nonempty(image, "YOLOX input")?;
            Vec::new()
        } else {
            let cands = self.detect_classes(image, &all, opts)?;
            assign_labels(&cands, &labels, &label_classes, &self.classes)
        };
        Ok(Detections {
            detections,
            matches,
            not_detectable,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_wide_and_tall_images() {
        let t = Tiling::default();
        assert!(tile_rects(1000, 900, &t).is_empty());
        let r = tile_rects(1600, 900, &t);
        assert_eq!(r, vec![(0, 0, 900), (700, 0, 900)]);
        let r = tile_rects(375, 1242, &t);
        assert_eq!(r.first(), Some(&(0, 0, 375)));
        assert_eq!(r.last(), Some(&(0, 867, 375)));
        for w in r.windows(2) {
            assert!(w[1].1 - w[0].1 <= 300, "overlap >= 20 %: {r:?}");
        }
    }
}
