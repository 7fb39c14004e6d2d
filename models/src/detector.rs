//! The detector trait, its result types and shared post-processing (IoU, NMS).

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// One detected object, in original image pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The requested label this detection answers.
    pub label: String,
    /// The detector's own class (for closed-set backends) or the matched prompt phrase.
    pub class: String,
    /// Confidence in 0..1.
    pub score: f32,
    /// Box corners `[x1, y1, x2, y2]` in original image pixels.
    pub box_xyxy: [f32; 4],
}

/// How a requested label maps onto what a backend can detect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelMatch {
    /// The requested label.
    pub label: String,
    /// Detector classes it was matched to (empty: not detectable by this backend).
    pub classes: Vec<String>,
    /// Similarity of the best match (1.0 for an exact or prompt-native match).
    pub similarity: f32,
}

/// Everything a detector returns for one image and label set.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    /// Detections above the score threshold, after NMS, best first.
    pub detections: Vec<Detection>,
    /// How each requested label was interpreted.
    pub matches: Vec<LabelMatch>,
    /// Requested labels this backend cannot detect (explicit, never silently dropped).
    pub not_detectable: Vec<String>,
}

/// Thresholds applied by every detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectOptions {
    /// Minimum score of a reported detection (default 0.35).
    pub min_score: f32,
    /// IoU above which NMS suppresses the lower-scoring box of the same class (default 0.45).
    pub nms_iou: f32,
}

impl Default for DetectOptions {
    fn default() -> Self {
        Self {
            min_score: 0.35,
            nms_iou: 0.45,
        }
    }
}

/// An (open- or closed-vocabulary) object detector: image + label set → boxes, scores, labels.
pub trait Detector {
    /// Short backend name (e.g. "yolox").
    fn name(&self) -> &str;
    /// Detects the requested `labels` in `image`.
    fn detect(
        &mut self,
        image: &RgbImage,
        labels: &[String],
        opts: &DetectOptions,
    ) -> Result<Detections>;
}

/// Trims labels, drops empty and duplicate ones, and fails on an empty set.
pub fn clean_labels(labels: &[String]) -> Result<Vec<String>> {
    let mut out: Vec<String> = Vec::new();
    for l in labels {
        let t = l.trim();
        if !t.is_empty() && !out.iter().any(|o| o == t) {
            out.push(t.to_string());
        }
    }
    if out.is_empty() {
        return Err(ModelError::EmptyLabels);
    }
    Ok(out)
}

/// Checks thresholds are within 0..=1.
pub fn check_options(opts: &DetectOptions) -> Result<()> {
    for (n, v) in [("min_score", opts.min_score), ("nms_iou", opts.nms_iou)] {
        if !(0.0..=1.0).contains(&v) {
            return Err(ModelError::InvalidInput(format!(
                "{n} must be in 0..=1, got {v}"
            )));
        }
    }
    Ok(())
}

/// Intersection over union of two `xyxy` boxes.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let area = |r: &[f32; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 { 0.0 } else { inter / union }
}

/// A candidate box before NMS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Box corners.
    pub box_xyxy: [f32; 4],
    /// Score.
    pub score: f32,
    /// Class index (NMS is per class).
    pub class: usize,
}

/// Greedy per-class non-maximum suppression; returns the kept candidates, best first.
pub fn nms(mut cands: Vec<Candidate>, iou_thr: f32) -> Vec<Candidate> {
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut keep: Vec<Candidate> = Vec::new();
    for c in cands {
        if keep
            .iter()
            .all(|k| k.class != c.class || iou(&k.box_xyxy, &c.box_xyxy) <= iou_thr)
        {
            keep.push(c);
        }
    }
    keep
}

/// Clips a box to the image.
pub fn clip_box(b: [f32; 4], w: u32, h: u32) -> [f32; 4] {
    let (w, h) = (w as f32, h as f32);
    [
        b[0].clamp(0.0, w),
        b[1].clamp(0.0, h),
        b[2].clamp(0.0, w),
        b[3].clamp(0.0, h),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_and_nms() {
        let a = [0.0, 0.0, 10.0, 10.0];
        assert_eq!(iou(&a, &a), 1.0);
        assert_eq!(iou(&a, &[20.0, 20.0, 30.0, 30.0]), 0.0);
        assert!((iou(&a, &[5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
        let c = |b: [f32; 4], score, class| Candidate {
            box_xyxy: b,
            score,
            class,
        };
        let kept = nms(
            vec![
                c(a, 0.5, 0),
                c([1.0, 0.0, 11.0, 10.0], 0.9, 0),
                c(a, 0.4, 1),
                c([50.0, 50.0, 60.0, 60.0], 0.3, 0),
            ],
            0.45,
        );
        let scores: Vec<f32> = kept.iter().map(|k| k.score).collect();
        assert_eq!(scores, vec![0.9, 0.4, 0.3]);
    }

    #[test]
    fn labels_are_cleaned() {
        let l = clean_labels(&[" car ".into(), "car".into(), "".into(), "person".into()]).unwrap();
        assert_eq!(l, vec!["car".to_string(), "person".to_string()]);
        assert!(matches!(clean_labels(&[]), Err(ModelError::EmptyLabels)));
    }
}
