//! Open vocabulary on top of a closed-set detector: each requested label is matched to the
//! detector's classes by text-embedding similarity ("automobile", "parked car" → car); a
//! label that matches no class is reported as not detectable.

use std::collections::HashMap;

use image::RgbImage;

use crate::detector::{DetectOptions, Detections, Detector, LabelMatch, clean_labels};
use crate::embed::{TextEmbedder, cosine};
use crate::error::Result;
use crate::imaging::check_nonempty;
use crate::yolox::{Yolox, assign_labels};

/// Extra phrases for COCO/VOC-style class names, so that common words reach their class.
/// Each class's similarity is the best over its name and its phrases.
pub const COCO_ALIASES: &[(&str, &[&str])] = &[
    (
        "person",
        &["pedestrian", "human", "people", "man", "woman", "child"],
    ),
    ("car", &["automobile"]),
    ("motorbike", &["motorcycle"]),
    ("aeroplane", &["airplane", "aircraft"]),
    ("diningtable", &["dining table", "table"]),
    ("sofa", &["couch"]),
    ("tvmonitor", &["tv", "television", "monitor", "screen"]),
    ("pottedplant", &["potted plant", "plant", "houseplant"]),
    ("cup", &["mug"]),
    ("cell phone", &["phone", "mobile phone", "smartphone"]),
];

/// How labels are matched to classes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchOptions {
    /// Minimum cosine similarity between a label and a class phrase (default 0.68).
    pub min_similarity: f32,
    /// Other classes within this much of the best match are matched too (default 0.12), so
    /// "vehicle" reaches both car and truck.
    pub margin: f32,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self {
            min_similarity: 0.68,
            margin: 0.12,
        }
    }
}

/// Matches free-text labels to a fixed class list by embedding similarity.
pub struct LabelMatcher {
    embedder: Box<dyn TextEmbedder + Send>,
    classes: Vec<String>,
    /// (class index, embedding) per class phrase.
    phrases: Vec<(usize, Vec<f32>)>,
    cache: HashMap<String, LabelMatch>,
    /// Matching thresholds.
    pub options: MatchOptions,
}

fn squash(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(|c| c.to_lowercase())
        .collect()
}

impl LabelMatcher {
    /// Embeds every class name (and its [`COCO_ALIASES`] phrases) once.
    pub fn new(mut embedder: Box<dyn TextEmbedder + Send>, classes: &[String]) -> Result<Self> {
        let mut texts: Vec<(usize, String)> = Vec::new();
        for (i, c) in classes.iter().enumerate() {
            texts.push((i, c.clone()));
            if let Some((_, al)) = COCO_ALIASES.iter().find(|(n, _)| n == c) {
                texts.extend(al.iter().map(|a| (i, a.to_string())));
            }
        }
        let refs: Vec<&str> = texts.iter().map(|(_, t)| t.as_str()).collect();
        let embs = embedder.embed(&refs)?;
        let phrases = texts.iter().map(|(i, _)| *i).zip(embs).collect();
        Ok(Self {
            embedder,
            classes: classes.to_vec(),
            phrases,
            cache: HashMap::new(),
            options: MatchOptions::default(),
        })
    }

    /// Matches one label: an exact class name (ignoring case, spaces and punctuation) wins
    /// outright; else every class within `margin` of the best similarity ≥ `min_similarity`.
    pub fn match_label(&mut self, label: &str) -> Result<LabelMatch> {
        let key = label.trim().to_lowercase();
        if let Some(m) = self.cache.get(&key) {
            return Ok(LabelMatch {
                label: label.to_string(),
                ..m.clone()
            });
        }
        let sq = squash(&key);
        let m = if let Some(c) = self.classes.iter().find(|c| squash(c) == sq) {
            LabelMatch {
                label: label.to_string(),
                classes: vec![c.clone()],
                similarity: 1.0,
            }
        } else {
            let e = self.embedder.embed(&[key.as_str()])?.remove(0);
            let mut best = vec![f32::MIN; self.classes.len()];
            for (i, pe) in &self.phrases {
                best[*i] = best[*i].max(cosine(&e, pe));
            }
            let top = best.iter().copied().fold(f32::MIN, f32::max);
            let mut idx: Vec<usize> = (0..best.len())
                .filter(|&i| {
                    best[i] >= self.options.min_similarity && best[i] >= top - self.options.margin
                })
                .collect();
            idx.sort_by(|&a, &b| best[b].total_cmp(&best[a]));
            LabelMatch {
                label: label.to_string(),
                classes: idx.iter().map(|&i| self.classes[i].clone()).collect(),
                similarity: top,
            }
        };
        self.cache.insert(key, m.clone());
        Ok(m)
    }

    /// Index of a class name.
    pub fn class_index(&self, name: &str) -> Option<usize> {
        self.classes.iter().position(|c| c == name)
    }
}

/// YOLOX with open-vocabulary labels through a [`LabelMatcher`].
pub struct OpenVocabYolox {
    /// The closed-set detector.
    pub yolox: Yolox,
    /// The label → class matcher.
    pub matcher: LabelMatcher,
}

impl OpenVocabYolox {
    /// Combines a YOLOX model with a text embedder (class phrases are embedded now).
    pub fn new(yolox: Yolox, embedder: Box<dyn TextEmbedder + Send>) -> Result<Self> {
        let matcher = LabelMatcher::new(embedder, yolox.classes())?;
        Ok(Self { yolox, matcher })
    }
}

impl Detector for OpenVocabYolox {
    fn name(&self) -> &str {
        "yolox+minilm"
    }

    fn detect(
        &mut self,
        image: &RgbImage,
        labels: &[String],
        opts: &DetectOptions,
    ) -> Result<Detections> {
        let labels = clean_labels(labels)?;
        let mut matches = Vec::new();
        let mut label_classes = Vec::new();
        let mut not_detectable = Vec::new();
        for l in &labels {
            let m = self.matcher.match_label(l)?;
            let idx: Vec<usize> = m
                .classes
                .iter()
                .filter_map(|c| self.matcher.class_index(c))
                .collect();
            if idx.is_empty() {
                not_detectable.push(l.clone());
            }
            label_classes.push(idx);
            matches.push(m);
        }
        let mut all: Vec<usize> = label_classes.iter().flatten().copied().collect();
        all.sort_unstable();
        all.dedup();
        let detections = if all.is_empty() {
            check_nonempty(image, "YOLOX input")?;
            Vec::new()
        } else {
            let cands = self.yolox.detect_classes(image, &all, opts)?;
            assign_labels(&cands, &labels, &label_classes, self.yolox.classes())
        };
        Ok(Detections {
            detections,
            matches,
            not_detectable,
        })
    }
}
