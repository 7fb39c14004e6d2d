//! Multiple-hypothesis tracking of localised detections (paper appendix "UGV Mapping",
//! after Reid 1979), hypothesis-oriented with N-scan pruning.
//!
//! Each frame, inside every live global hypothesis, observations are gated against the
//! tracks with a k-d tree (kiddo) and a Mahalanobis test; gated pairs split into independent
//! clusters; each cluster's k best assignments (Murty) are combined into the hypothesis's k
//! best children; the best `max_hypotheses` children survive (and those within
//! `prune_cost` nats of the best). Hard decisions are deferred: a decision older than
//! `n_scan` frames is fixed to the one of the best hypothesis, and hypotheses that disagree
//! are dropped. With `max_hypotheses = 1` (or `n_scan = 0`) the tracker is global nearest
//! neighbour.
//!
//! A track's state (Kalman mean and variance per axis) gates and scores associations; the
//! position it reports is the per-axis median of its associated observations, robust to the
//! early and partial views that drag a filtered mean.
//!
//! Track management: a new track is tentative; it is confirmed after `confirm_hits` (M) hits
//! within its first `confirm_window` (N) frames in view, else dropped. Confirmed tracks of
//! the same label closer than `merge_distance` are merged. A confirmed track missed
//! `max_misses` times in a row while in view is deleted. Each track keeps evidence per label
//! (hits, score sum) and reports a confidence per label. The vocabulary can change live
//! ([`Tracker::set_labels`]).

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::Arc;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use super::ObjectsError;
use crate::assignment::{FORBIDDEN, k_best_combinations, murty};

/// One localised detection, in the map frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// The requested label it answers (`person`, `chair`).
    pub label: String,
    /// The detector's own class.
    #[serde(default)]
    pub class: String,
    /// Detector score in [0, 1].
    pub score: f32,
    /// Position in the map frame, metres.
    pub point_in_map: [f64; 3],
    /// Per-axis standard deviation of the position, metres (default: the config's).
    #[serde(default)]
    pub sigma: Option<[f64; 3]>,
}

/// Tracker parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// Per-axis measurement standard deviation, metres (default 0.2, 0.2, 0.3).
    pub measurement_sigma: [f64; 3],
    /// Process noise, m²/s per axis (objects drift slowly; default 0.01).
    pub process_noise: f64,
    /// Gate: squared Mahalanobis distance (default 11.34, χ² 3 dof at 99 %).
    pub gate_chi2: f64,
    /// Probability of detecting an object in view (default 0.8).
    pub detection_probability: f64,
    /// Density of new objects and false alarms, per m³ (default 0.01).
    pub clutter_density: f64,
    /// Extra cost (nats) to associate an observation with a track of another label (default 4).
    pub label_mismatch_cost: f64,
    /// Global hypotheses kept (default 8; 1 = global nearest neighbour).
    pub max_hypotheses: usize,
    /// Children generated per hypothesis (default 4).
    pub k_best: usize,
    /// Frames after which a decision is fixed (default 3).
    pub n_scan: usize,
    /// Hypotheses costlier than the best by more than this are pruned (default 6.9 ≈ ln 1000).
    pub prune_cost: f64,
    /// M of M-of-N confirmation (default 3).
    pub confirm_hits: u32,
    /// N of M-of-N confirmation, frames in view (default 5).
    pub confirm_window: u32,
    /// Confirmation also needs this track score (log-likelihood ratio, nats: per hit
    /// ln(P_D·g/λ), per miss in view ln(1 − P_D); default 5). Clutter that happens to fall in
    /// a gate scores low because it is spread over the gate.
    pub confirm_score: f64,
    /// A confirmed track gets its public id once the hypotheses in which it is confirmed hold
    /// this much of the probability (default 0.95).
    pub publish_probability: f64,
    /// Confirmed tracks of the same label closer than this merge, metres (default 0.1: small
    /// objects, such as bottles on a table, stand 0.15 m apart).
    pub merge_distance: f64,
    /// ... or closer than this many measurement σ (their mean horizontal σ; default 1.5).
    pub merge_sigmas: f64,
    /// A confirmed track missed this many times in a row while in view is deleted
    /// (default 25; 0 = never).
    pub max_misses: u32,
    /// Observations below this score are ignored (default 0.35).
    pub min_score: f32,
    /// Per-label overrides of `min_score`.
    #[serde(default)]
    pub label_min_score: BTreeMap<String, f32>,
    /// When a label leaves the vocabulary, also delete its confirmed tracks (default false:
    /// they are frozen and stay in the map).
    #[serde(default)]
    pub drop_confirmed_on_vocabulary_change: bool,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            measurement_sigma: [0.2, 0.2, 0.3],
            process_noise: 0.01,
            gate_chi2: 11.34,
            detection_probability: 0.8,
            clutter_density: 0.01,
            label_mismatch_cost: 4.0,
            max_hypotheses: 8,
            k_best: 4,
            n_scan: 3,
            prune_cost: 6.9,
            confirm_hits: 3,
            confirm_window: 5,
            confirm_score: 5.0,
            publish_probability: 0.95,
            merge_distance: 0.1,
            merge_sigmas: 1.5,
            max_misses: 25,
            min_score: 0.35,
            label_min_score: BTreeMap::new(),
            drop_confirmed_on_vocabulary_change: false,
        }
    }
}

impl TrackerConfig {
    /// Checks every field's range; the error names the field.
    pub fn validate(&self) -> Result<(), ObjectsError> {
        let bad = |field: &'static str, reason: String| {
            Err(ObjectsError::InvalidConfig { field, reason })
        };
        if self
            .measurement_sigma
            .iter()
            .any(|s| !(s.is_finite() && *s > 0.0))
        {
            return bad(
                "measurement_sigma",
                format!("{:?}: each must be > 0", self.measurement_sigma),
            );
        }
        let positive = [
            ("gate_chi2", self.gate_chi2),
            ("clutter_density", self.clutter_density),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("{v} must be > 0"));
            }
        }
        let non_negative = [
            ("process_noise", self.process_noise),
            ("label_mismatch_cost", self.label_mismatch_cost),
            ("prune_cost", self.prune_cost),
            ("confirm_score", self.confirm_score),
            ("merge_distance", self.merge_distance),
            ("merge_sigmas", self.merge_sigmas),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, format!("{v} must be ≥ 0"));
            }
        }
        let pp = self.publish_probability;
        if !(pp > 0.0 && pp <= 1.0) {
            return bad("publish_probability", format!("{pp} must be in (0, 1]"));
        }
        let pd = self.detection_probability;
        if !(pd > 0.0 && pd < 1.0) {
            return bad("detection_probability", format!("{pd} must be in (0, 1)"));
        }
        if self.max_hypotheses == 0 {
            return bad("max_hypotheses", "0: need at least 1".into());
        }
        if self.k_best == 0 {
            return bad("k_best", "0: need at least 1".into());
        }
        if self.confirm_hits == 0 || self.confirm_window == 0 || self.confirm_window > 32 {
            return bad(
                "confirm_window",
                format!(
                    "M-of-N {}/{}: need 1 ≤ M ≤ N ≤ 32",
                    self.confirm_hits, self.confirm_window
                ),
            );
        }
        if self.confirm_hits > self.confirm_window {
            return bad(
                "confirm_hits",
                format!(
                    "M = {} exceeds N = {}",
                    self.confirm_hits, self.confirm_window
                ),
            );
        }
        let scores = std::iter::once(("min_score".to_string(), self.min_score)).chain(
            self.label_min_score
                .iter()
                .map(|(l, s)| (format!("label_min_score[{l}]"), *s)),
        );
        for (what, s) in scores {
            if !(0.0..=1.0).contains(&s) {
                return Err(ObjectsError::InvalidConfig {
                    field: "min_score",
                    reason: format!("{what} = {s} is outside [0, 1]"),
                });
            }
        }
        Ok(())
    }
}

/// Evidence for one label on one track.
#[derive(Debug, Clone, PartialEq)]
struct LabelEvidence {
    label: u16,
    class: u16,
    hits: u32,
    score_sum: f64,
}

/// Where a track is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackStatus {
    /// Not yet confirmed (M of N pending).
    Tentative,
    /// Confirmed: an object of the map.
    Confirmed,
}

#[derive(Debug, Clone, PartialEq)]
struct Track {
    /// Birth key: the frame and observation that started it (same in every hypothesis).
    key: u64,
    x: [f64; 3],
    p: [f64; 3],
    t_update: f64,
    status: TrackStatus,
    /// Hits in the first frames in view (bit per frame, newest lowest).
    window: u32,
    frames_in_view: u32,
    misses_in_a_row: u32,
    hits: u32,
    first_seen: f64,
    last_seen: f64,
    frozen: bool,
    /// Mean horizontal measurement σ of the associated observations, metres.
    sigma_meas: f64,
    /// Track score (log-likelihood ratio), nats.
    score: f64,
    labels: Vec<LabelEvidence>,
    /// The associated observations' positions, the published position's support.
    support: Support,
}

/// Most positions a track's [`Support`] holds.
pub const SUPPORT_CAP: usize = 256;

/// A bounded sample of the positions associated with a track, uniform over its life: every
/// `stride`-th position is kept; when [`SUPPORT_CAP`] are held, every second one is dropped
/// and the stride doubles. Its per-axis median is the published position, so early views and
/// partial views (the visible part of a table or a TV moves with the viewpoint) weigh no more
/// than their share of the observations, as they would in the Kalman mean.
#[derive(Debug, Clone, PartialEq)]
struct Support {
    points: Vec<[f64; 3]>,
    stride: u32,
    offered: u32,
}

impl Support {
    fn new(first: [f64; 3]) -> Self {
        Support {
            points: vec![first],
            stride: 1,
            offered: 1,
        }
    }

    fn push(&mut self, p: [f64; 3]) {
        if self.offered.is_multiple_of(self.stride) {
            self.points.push(p);
            if self.points.len() >= SUPPORT_CAP {
                self.thin();
            }
        }
        self.offered = self.offered.wrapping_add(1);
    }

    /// Keeps every second position and doubles the stride.
    fn thin(&mut self) {
        let mut i = 0;
        self.points.retain(|_| {
            i += 1;
            i % 2 == 1
        });
        self.stride = self.stride.saturating_mul(2);
    }

    /// Takes in another track's sample (a merge), thinning to stay within the cap.
    fn absorb(&mut self, other: &Support) {
        self.points.extend_from_slice(&other.points);
        self.stride = self.stride.max(other.stride);
        self.offered = self.offered.wrapping_add(other.offered);
        while self.points.len() >= SUPPORT_CAP {
            self.thin();
        }
    }

    /// Per-axis median of the sample (`None` when empty).
    fn median(&self) -> Option<[f64; 3]> {
        if self.points.is_empty() {
            return None;
        }
        let mut out = [0.0; 3];
        let mut v: Vec<f64> = Vec::with_capacity(self.points.len());
        for (k, o) in out.iter_mut().enumerate() {
            v.clear();
            v.extend(self.points.iter().map(|p| p[k]));
            *o = median_of(&mut v);
        }
        Some(out)
    }
}

/// The median of `v` (mean of the middle two for an even count); `v` is reordered.
fn median_of(v: &mut [f64]) -> f64 {
    let n = v.len();
    let (_, hi, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    let hi = *hi;
    if n % 2 == 1 {
        hi
    } else {
        let lo = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + hi)
    }
}

impl Track {
    fn dominant(&self) -> &LabelEvidence {
        self.labels
            .iter()
            .max_by(|a, b| {
                a.score_sum
                    .total_cmp(&b.score_sum)
                    .then(b.label.cmp(&a.label))
            })
            .expect("a track has at least one label")
    }

    fn predicted_var(&self, stamp: f64, q: f64) -> [f64; 3] {
        let dt = (stamp - self.t_update).max(0.0);
        self.p.map(|p| p + q * dt)
    }

    /// The published position: the median of the associated observations (the filtered
    /// mean only while there are none).
    fn position(&self) -> [f64; 3] {
        self.support.median().unwrap_or(self.x)
    }
}

#[derive(Debug, Clone)]
struct Hypothesis {
    tracks: Vec<Arc<Track>>,
    cost: f64,
    history: VecDeque<u64>,
}

/// A track as reported: the best hypothesis's view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackView {
    /// Stable public id (assigned at confirmation; never reused).
    pub id: u32,
    /// Tentative or confirmed.
    pub status: TrackStatus,
    /// The label with the most evidence.
    pub label: String,
    /// The detector class last seen with that label.
    pub class: String,
    /// Estimated position in the map frame, metres: the per-axis median of the associated
    /// observations (a bounded sample uniform over the track's life, [`SUPPORT_CAP`]).
    pub point_in_map: [f64; 3],
    /// Per-axis standard deviation of the filtered estimate that gates associations, metres.
    pub sigma: [f64; 3],
    /// Confidence of the dominant label, in [0, 1].
    pub confidence: f64,
    /// Confidence per label: score sum over frames in view, capped at 1.
    pub label_confidence: BTreeMap<String, f64>,
    /// Detections associated.
    pub hits: u32,
    /// Frames the track was in view (or hit).
    pub frames_in_view: u32,
    /// First detection time, seconds.
    pub first_seen: f64,
    /// Last detection time, seconds.
    pub last_seen: f64,
    /// Its label left the vocabulary: no longer updated or deleted.
    pub frozen: bool,
}

/// What one update did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateReport {
    /// Observations used.
    pub used: usize,
    /// Observations ignored: label not in the vocabulary.
    pub ignored_label: usize,
    /// Observations ignored: score below the label's minimum.
    pub ignored_score: usize,
    /// Live global hypotheses after the update.
    pub hypotheses: usize,
    /// Public ids confirmed in this update.
    pub confirmed: Vec<u32>,
    /// Public ids deleted (missed too often, or label dropped).
    pub deleted: Vec<u32>,
    /// `(absorbed, survivor)` public ids merged in this update.
    pub merged: Vec<(u32, u32)>,
}

/// What a vocabulary change did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VocabularyChange {
    /// Labels that are new.
    pub added: Vec<String>,
    /// Labels no longer asked for.
    pub removed: Vec<String>,
    /// Tentative tracks dropped (best hypothesis).
    pub dropped_tentative: usize,
    /// Confirmed tracks frozen (kept, no longer updated).
    pub frozen: Vec<u32>,
    /// Confirmed tracks deleted (with `drop_confirmed_on_vocabulary_change`).
    pub deleted: Vec<u32>,
}

/// The multiple-hypothesis object tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    vocabulary: Vec<String>,
    names: Vec<String>,
    name_index: HashMap<String, u16>,
    hyps: Vec<Hypothesis>,
    frame: u64,
    last_stamp: Option<f64>,
    public: HashMap<u64, u32>,
    next_public: u32,
}

/// Largest number of observations in one frame.
pub const MAX_OBSERVATIONS_PER_FRAME: usize = 1 << 20;

const NEW: u64 = u64::MAX;

fn fnv(h: u64, v: u64) -> u64 {
    (h ^ v).wrapping_mul(0x100000001b3)
}

/// Per-cluster alternatives: (cost, obs index → track index in hypothesis or NEW).
type ClusterSolutions = Vec<(f64, Vec<(usize, Option<usize>)>)>;

impl Tracker {
    /// A tracker for `labels` (the vocabulary; the same rules as [`Tracker::set_labels`]).
    pub fn new(config: TrackerConfig, labels: &[String]) -> Result<Self, ObjectsError> {
        config.validate()?;
        let mut t = Tracker {
            config,
            vocabulary: Vec::new(),
            names: Vec::new(),
            name_index: HashMap::new(),
            hyps: vec![Hypothesis {
                tracks: Vec::new(),
                cost: 0.0,
                history: VecDeque::new(),
            }],
            frame: 0,
            last_stamp: None,
            public: HashMap::new(),
            next_public: 0,
        };
        t.set_labels(labels)?;
        Ok(t)
    }

    /// The parameters.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The current vocabulary.
    pub fn labels(&self) -> &[String] {
        &self.vocabulary
    }

    /// Live global hypotheses.
    pub fn hypothesis_count(&self) -> usize {
        self.hyps.len()
    }

    /// Frames processed.
    pub fn frames(&self) -> u64 {
        self.frame
    }

    fn intern(&mut self, s: &str) -> Result<u16, ObjectsError> {
        if let Some(&i) = self.name_index.get(s) {
            return Ok(i);
        }
        let i = u16::try_from(self.names.len()).map_err(|_| ObjectsError::InvalidLabel {
            label: s.to_string(),
            reason: "more than 65535 distinct labels and classes".into(),
        })?;
        self.names.push(s.to_string());
        self.name_index.insert(s.to_string(), i);
        Ok(i)
    }

    fn in_vocabulary(&self, label: u16) -> bool {
        let name = &self.names[label as usize];
        self.vocabulary.iter().any(|v| v == name)
    }

    /// Sets the vocabulary live (the planner's `set_labels`). Labels are trimmed; empty and
    /// duplicate ones are dropped; an empty result is an error. Tentative tracks of removed
    /// labels are dropped; confirmed ones are frozen (or deleted with
    /// `drop_confirmed_on_vocabulary_change`); frozen tracks of labels that come back thaw.
    pub fn set_labels(&mut self, labels: &[String]) -> Result<VocabularyChange, ObjectsError> {
        let mut clean: Vec<String> = Vec::new();
        for (i, l) in labels.iter().enumerate() {
            let t = l.trim();
            if t.chars().any(char::is_control) {
                return Err(ObjectsError::InvalidLabel {
                    label: t.to_string(),
                    reason: format!("labels[{i}] contains a control character"),
                });
            }
            if !t.is_empty() && !clean.iter().any(|c| c == t) {
                clean.push(t.to_string());
            }
        }
        if clean.is_empty() {
            return Err(ObjectsError::EmptyVocabulary);
        }
        for l in &clean {
            self.intern(l)?;
        }
        let mut change = VocabularyChange {
            added: clean
                .iter()
                .filter(|l| !self.vocabulary.contains(l))
                .cloned()
                .collect(),
            removed: self
                .vocabulary
                .iter()
                .filter(|l| !clean.contains(l))
                .cloned()
                .collect(),
            ..Default::default()
        };
        self.vocabulary = clean;
        let drop_confirmed = self.config.drop_confirmed_on_vocabulary_change;
        let names = self.names.clone();
        let vocab = self.vocabulary.clone();
        let keep = |label: u16| vocab.contains(&names[label as usize]);
        for (hi, h) in self.hyps.iter_mut().enumerate() {
            let mut kept = Vec::with_capacity(h.tracks.len());
            for t in h.tracks.drain(..) {
                let ok = keep(t.dominant().label);
                let public = self.public.get(&t.key).copied();
                match (t.status, ok) {
                    (TrackStatus::Tentative, false) => {
                        if hi == 0 {
                            change.dropped_tentative += 1;
                        }
                    }
                    (TrackStatus::Confirmed, false) if drop_confirmed => {
                        if hi == 0
                            && let Some(id) = public
                        {
                            change.deleted.push(id);
                        }
                    }
                    (_, ok) => {
                        let mut t = t;
                        if t.frozen == ok {
                            let tm = Arc::make_mut(&mut t);
                            tm.frozen = !ok;
                            if hi == 0
                                && !ok
                                && let Some(id) = public
                            {
                                change.frozen.push(id);
                            }
                        }
                        kept.push(t);
                    }
                }
            }
            h.tracks = kept;
        }
        Ok(change)
    }

    fn check_observations(&self, obs: &[Observation]) -> Result<(), ObjectsError> {
        if obs.len() > MAX_OBSERVATIONS_PER_FRAME {
            return Err(ObjectsError::InvalidObservation {
                index: MAX_OBSERVATIONS_PER_FRAME,
                field: "observations",
                reason: format!(
                    "{} in one frame (limit {MAX_OBSERVATIONS_PER_FRAME})",
                    obs.len()
                ),
            });
        }
        for (index, o) in obs.iter().enumerate() {
            let bad = |field: &'static str, reason: String| {
                Err(ObjectsError::InvalidObservation {
                    index,
                    field,
                    reason,
                })
            };
            if o.label.trim().is_empty() {
                return bad("label", "is empty".into());
            }
            if !(0.0..=1.0).contains(&o.score) {
                return bad("score", format!("{} is outside [0, 1]", o.score));
            }
            if o.point_in_map.iter().any(|v| !v.is_finite()) {
                return bad(
                    "point_in_map",
                    format!("{:?} is not finite", o.point_in_map),
                );
            }
            if let Some(s) = o.sigma
                && s.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return bad("sigma", format!("{s:?}: each must be > 0"));
            }
        }
        Ok(())
    }

    /// Processes one frame with every track considered in view.
    pub fn update(
        &mut self,
        stamp: f64,
        observations: &[Observation],
    ) -> Result<UpdateReport, ObjectsError> {
        self.update_in_view(stamp, observations, &|_: [f64; 3]| true)
    }

    /// Processes one frame. `in_view(point_in_map)` says whether the sensor could have seen a
    /// track at that position (e.g. [`super::CameraView::contains`]); only tracks in view
    /// count misses. Stamps must not go backwards; on error nothing changes.
    pub fn update_in_view(
        &mut self,
        stamp: f64,
        observations: &[Observation],
        in_view: &dyn Fn([f64; 3]) -> bool,
    ) -> Result<UpdateReport, ObjectsError> {
        if !stamp.is_finite() {
            return Err(ObjectsError::BadStamp {
                stamp,
                reason: "not a finite number".into(),
            });
        }
        if let Some(last) = self.last_stamp
            && stamp < last
        {
            return Err(ObjectsError::BadStamp {
                stamp,
                reason: format!("earlier than the previous frame's {last}"),
            });
        }
        self.check_observations(observations)?;
        let mut report = UpdateReport::default();
        // Keep the observations the tracker should use, with interned labels.
        let mut obs: Vec<(u16, u16, &Observation)> = Vec::new();
        for o in observations {
            let label = o.label.trim();
            let min = self
                .config
                .label_min_score
                .get(label)
                .copied()
                .unwrap_or(self.config.min_score);
            if !self.vocabulary.iter().any(|v| v == label) {
                report.ignored_label += 1;
            } else if o.score < min {
                report.ignored_score += 1;
            } else {
                let l = self.intern(label)?;
                let c = self.intern(if o.class.is_empty() { label } else { &o.class })?;
                obs.push((l, c, o));
            }
        }
        report.used = obs.len();
        let before: Vec<u64> = self.hyps[0].tracks.iter().map(|t| t.key).collect();
        self.frame += 1;
        self.last_stamp = Some(stamp);

        // Children of every hypothesis: (parent, cost, per-observation decision).
        let mut children: Vec<(usize, f64, Vec<Option<usize>>)> = Vec::new();
        for (hi, h) in self.hyps.iter().enumerate() {
            for (c, decision) in self.expand(h, stamp, &obs, in_view) {
                children.push((hi, h.cost + c, decision));
            }
        }
        children.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let best = children.first().map_or(0.0, |c| c.1);
        children.retain(|c| c.1 <= best + self.config.prune_cost);
        children.truncate(self.config.max_hypotheses);

        // Materialise the survivors; the last child of a parent takes its tracks.
        let mut remaining = vec![0usize; self.hyps.len()];
        for c in &children {
            remaining[c.0] += 1;
        }
        let mut parents: Vec<Option<Hypothesis>> = self.hyps.drain(..).map(Some).collect();
        let mut next = Vec::with_capacity(children.len());
        for (pi, cost, decision) in children {
            remaining[pi] -= 1;
            let parent = if remaining[pi] == 0 {
                parents[pi].take().expect("parent still present")
            } else {
                parents[pi].clone().expect("parent still present")
            };
            next.push(self.child(parent, cost - best, &decision, &obs, stamp, in_view));
        }
        // N-scan pruning: decisions older than n_scan frames follow the best hypothesis.
        let n_scan = self.config.n_scan;
        if next[0].history.len() > n_scan {
            let fixed = next[0].history[next[0].history.len() - 1 - n_scan];
            next.retain(|h| h.history[h.history.len() - 1 - n_scan] == fixed);
            for h in &mut next {
                while h.history.len() > n_scan {
                    h.history.pop_front();
                }
            }
        }
        self.hyps = next;

        // Merge duplicates, then publish ids from the best hypothesis.
        let mut merges = Vec::new();
        for (hi, h) in self.hyps.iter_mut().enumerate() {
            let m = merge_duplicates(h, &self.config, &self.public);
            if hi == 0 {
                merges = m;
            }
        }
        for (absorbed, survivor) in merges {
            if let (Some(&a), Some(&s)) = (self.public.get(&absorbed), self.public.get(&survivor)) {
                report.merged.push((a, s));
            }
        }
        let after: std::collections::HashSet<u64> =
            self.hyps[0].tracks.iter().map(|t| t.key).collect();
        for key in before {
            if !after.contains(&key)
                && let Some(&id) = self.public.get(&key)
                && !report.merged.iter().any(|m| m.0 == id)
            {
                report.deleted.push(id);
            }
        }
        // A track gets its public id once the hypotheses in which it is confirmed hold at
        // least `publish_probability` of the probability mass (costs are negative log
        // likelihoods), so a change of the best hypothesis does not swap identities.
        let weights: Vec<f64> = self.hyps.iter().map(|h| (-h.cost).exp()).collect();
        let total: f64 = weights.iter().sum();
        let mut mass: HashMap<u64, f64> = HashMap::new();
        for (h, w) in self.hyps.iter().zip(&weights) {
            for t in &h.tracks {
                if t.status == TrackStatus::Confirmed {
                    *mass.entry(t.key).or_default() += w;
                }
            }
        }
        let need = self.config.publish_probability * total;
        for t in &self.hyps[0].tracks {
            if t.status == TrackStatus::Confirmed
                && !self.public.contains_key(&t.key)
                && mass.get(&t.key).copied().unwrap_or(0.0) >= need - 1e-12
            {
                self.public.insert(t.key, self.next_public);
                report.confirmed.push(self.next_public);
                self.next_public += 1;
            }
        }
        report.hypotheses = self.hyps.len();
        Ok(report)
    }

    /// Up to `k_best` children of `h`: (assignment cost, per observation: track index or new).
    /// Observations are gated against the active tracks, split into independent clusters,
    /// each cluster's k best local assignments found (Murty), and the k best combinations
    /// of those across clusters taken.
    fn expand(
        &self,
        h: &Hypothesis,
        stamp: f64,
        obs: &[(u16, u16, &Observation)],
        in_view: &dyn Fn([f64; 3]) -> bool,
    ) -> Vec<(f64, Vec<Option<usize>>)> {
        let cfg = &self.config;
        // Every track in view pays for a miss; an association refunds it (see `ln_ratio`).
        let miss = -(1.0 - cfg.detection_probability).ln();
        let missed_all = miss
            * h.tracks
                .iter()
                .filter(|t| !t.frozen && in_view(t.x))
                .count() as f64;
        let n_obs = obs.len();
        if n_obs == 0 {
            return vec![(missed_all, Vec::new())];
        }
        let edges = self.gate(h, stamp, obs);
        let clusters = clusters(n_obs, h.tracks.len(), &edges);
        let costs: HashMap<(usize, usize), f64> =
            edges.iter().map(|&(j, ti, c)| ((j, ti), c)).collect();
        // A cluster with one solution is fixed; the others are combined.
        let mut fixed: Vec<Option<usize>> = vec![None; n_obs];
        let mut base = 0.0;
        let mut multi: Vec<ClusterSolutions> = Vec::new();
        for (rows, cols) in &clusters {
            if cols.is_empty() {
                continue;
            }
            let sols = cluster_solutions(rows, cols, &costs, cfg.k_best);
            if sols.is_empty() {
                // Cannot happen (every row has its own "new" column); all new, to be safe.
                continue;
            }
            if sols.len() == 1 {
                base += sols[0].0;
                for &(j, t) in &sols[0].1 {
                    fixed[j] = t;
                }
            } else {
                multi.push(sols);
            }
        }
        let lists: Vec<Vec<f64>> = multi
            .iter()
            .map(|s| s.iter().map(|x| x.0).collect())
            .collect();
        k_best_combinations(&lists, cfg.k_best)
            .into_iter()
            .map(|(c, idx)| {
                let mut d = fixed.clone();
                for (ci, &si) in idx.iter().enumerate() {
                    for &(j, t) in &multi[ci][si].1 {
                        d[j] = t;
                    }
                }
                (missed_all + base + c, d)
            })
            .collect()
    }

    /// The (observation, track, cost) pairs that pass the χ² gate: a k-d tree over the
    /// active (not frozen) tracks gives the candidates within the widest gate, each is then
    /// checked with its own covariance; the cost is the negative log-likelihood ratio of the
    /// association, plus `label_mismatch_cost` when the labels differ.
    fn gate(
        &self,
        h: &Hypothesis,
        stamp: f64,
        obs: &[(u16, u16, &Observation)],
    ) -> Vec<(usize, usize, f64)> {
        let cfg = &self.config;
        let active: Vec<usize> = (0..h.tracks.len())
            .filter(|&i| !h.tracks[i].frozen)
            .collect();
        let mut edges = Vec::new();
        if active.is_empty() {
            return edges;
        }
        let points: Vec<[f64; 3]> = active.iter().map(|&i| h.tracks[i].x).collect();
        let vars: Vec<[f64; 3]> = active
            .iter()
            .map(|&i| h.tracks[i].predicted_var(stamp, cfg.process_noise))
            .collect();
        let pmax = vars.iter().flatten().copied().fold(0.0, f64::max);
        let tree = ImmutableKdTree::<f64, 3>::new_from_slice(&points).ok();
        let ln_ratio = -cfg.detection_probability.ln()
            + (1.0 - cfg.detection_probability).ln()
            + cfg.clutter_density.ln();
        for (j, &(label, _, o)) in obs.iter().enumerate() {
            let r = o.sigma.unwrap_or(cfg.measurement_sigma).map(|s| s * s);
            let rmax = r.iter().copied().fold(0.0, f64::max);
            let radius2 = cfg.gate_chi2 * (pmax + rmax);
            let hits: Vec<usize> = match &tree {
                Some(tree) => tree
                    .query(&o.point_in_map)
                    .within::<SquaredEuclidean<f64>>(radius2)
                    .execute()
                    .into_iter()
                    .map(|n| n.item as usize)
                    .collect(),
                None => (0..points.len()).collect(),
            };
            for a in hits {
                let ti = active[a];
                let t = &h.tracks[ti];
                let mut d2 = 0.0;
                let mut ln_det = 0.0;
                for k in 0..3 {
                    let s = vars[a][k] + r[k];
                    let d = o.point_in_map[k] - t.x[k];
                    d2 += d * d / s;
                    ln_det += (2.0 * std::f64::consts::PI * s).ln();
                }
                if d2 > cfg.gate_chi2 {
                    continue;
                }
                let mut cost = 0.5 * d2 + 0.5 * ln_det + ln_ratio;
                if t.dominant().label != label {
                    cost += cfg.label_mismatch_cost;
                }
                edges.push((j, ti, cost));
            }
        }
        edges
    }
    fn child(
        &self,
        mut h: Hypothesis,
        cost: f64,
        decision: &[Option<usize>],
        obs: &[(u16, u16, &Observation)],
        stamp: f64,
        in_view: &dyn Fn([f64; 3]) -> bool,
    ) -> Hypothesis {
        let cfg = &self.config;
        let mut hit_by: Vec<Option<usize>> = vec![None; h.tracks.len()];
        let mut hash = 0xcbf29ce484222325u64;
        for (j, d) in decision.iter().enumerate() {
            hash = fnv(hash, j as u64);
            match d {
                Some(ti) => {
                    hit_by[*ti] = Some(j);
                    hash = fnv(hash, h.tracks[*ti].key);
                }
                None => hash = fnv(hash, NEW),
            }
        }
        let window_bits = cfg.confirm_window;
        let mut kept = Vec::with_capacity(h.tracks.len() + decision.len());
        for (ti, mut t) in h.tracks.drain(..).enumerate() {
            if t.frozen {
                kept.push(t);
                continue;
            }
            let hit = hit_by[ti];
            let seen = hit.is_some() || in_view(t.x);
            if !seen {
                kept.push(t);
                continue;
            }
            let tm = Arc::make_mut(&mut t);
            tm.frames_in_view += 1;
            if let Some(j) = hit {
                let (label, class, o) = obs[j];
                let r = o.sigma.unwrap_or(cfg.measurement_sigma).map(|s| s * s);
                let p = tm.predicted_var(stamp, cfg.process_noise);
                let mut ln_g = 0.0;
                for k in 0..3 {
                    let s = p[k] + r[k];
                    let d = o.point_in_map[k] - tm.x[k];
                    ln_g -= 0.5 * (d * d / s + (2.0 * std::f64::consts::PI * s).ln());
                }
                tm.score += cfg.detection_probability.ln() + ln_g - cfg.clutter_density.ln();
                for k in 0..3 {
                    let gain = p[k] / (p[k] + r[k]);
                    tm.x[k] += gain * (o.point_in_map[k] - tm.x[k]);
                    tm.p[k] = (1.0 - gain) * p[k];
                }
                tm.support.push(o.point_in_map);
                tm.t_update = stamp;
                tm.hits += 1;
                tm.misses_in_a_row = 0;
                tm.last_seen = stamp;
                let sm = 0.5 * (r[0].sqrt() + r[1].sqrt());
                tm.sigma_meas += (sm - tm.sigma_meas) / tm.hits as f64;
                match tm.labels.iter_mut().find(|e| e.label == label) {
                    Some(e) => {
                        e.hits += 1;
                        e.score_sum += o.score as f64;
                        e.class = class;
                    }
                    None => tm.labels.push(LabelEvidence {
                        label,
                        class,
                        hits: 1,
                        score_sum: o.score as f64,
                    }),
                }
            } else {
                tm.misses_in_a_row += 1;
                tm.score += (1.0 - cfg.detection_probability).ln();
            }
            if tm.status == TrackStatus::Tentative {
                tm.window = (tm.window << 1) | u32::from(hit.is_some());
                if tm.window.count_ones() >= cfg.confirm_hits && tm.score >= cfg.confirm_score {
                    tm.status = TrackStatus::Confirmed;
                } else if tm.frames_in_view >= window_bits {
                    continue; // unconfirmed after N frames in view: dropped
                }
            } else if cfg.max_misses > 0 && tm.misses_in_a_row >= cfg.max_misses {
                continue; // confirmed but missed too often: deleted
            }
            kept.push(t);
        }
        for (j, d) in decision.iter().enumerate() {
            if d.is_none() {
                let (label, class, o) = obs[j];
                let r = o.sigma.unwrap_or(cfg.measurement_sigma).map(|s| s * s);
                let mut t = Track {
                    key: (self.frame << 20) | j as u64,
                    x: o.point_in_map,
                    p: r,
                    t_update: stamp,
                    status: TrackStatus::Tentative,
                    window: 1,
                    frames_in_view: 1,
                    misses_in_a_row: 0,
                    hits: 1,
                    first_seen: stamp,
                    last_seen: stamp,
                    frozen: false,
                    sigma_meas: 0.5 * (r[0].sqrt() + r[1].sqrt()),
                    score: 0.0,
                    labels: vec![LabelEvidence {
                        label,
                        class,
                        hits: 1,
                        score_sum: o.score as f64,
                    }],
                    support: Support::new(o.point_in_map),
                };
                if cfg.confirm_hits <= 1 && cfg.confirm_score <= 0.0 {
                    t.status = TrackStatus::Confirmed;
                }
                kept.push(Arc::new(t));
            }
        }
        h.tracks = kept;
        h.cost = cost;
        h.history.push_back(hash);
        h
    }

    /// Moves every track, in every hypothesis, by `shift(anchor, point)`: the map frame moved
    /// under what was placed in it (an optimisation of the SLAM graph). A track's anchor is
    /// the time of its last detection, s; its estimate and every position of its support move
    /// alike. Its uncertainty keeps its axes (the turns an optimisation makes are small).
    pub fn relocate(&mut self, shift: impl Fn(f64, [f64; 3]) -> [f64; 3]) {
        // Hypotheses share tracks: each is moved once and stays shared. The originals are
        // held until the end, so no address is reused while it is a key.
        let mut moved: HashMap<*const Track, (Arc<Track>, Arc<Track>)> = HashMap::new();
        for h in &mut self.hyps {
            for t in &mut h.tracks {
                let (_, after) = moved.entry(Arc::as_ptr(t)).or_insert_with(|| {
                    let mut m = Track::clone(t);
                    let anchor = m.last_seen;
                    m.x = shift(anchor, m.x);
                    for p in &mut m.support.points {
                        *p = shift(anchor, *p);
                    }
                    (t.clone(), Arc::new(m))
                });
                *t = after.clone();
            }
        }
    }

    /// Tracks of the best hypothesis: confirmed ones with their public ids, ordered by id.
    pub fn tracks(&self) -> Vec<TrackView> {
        let mut out: Vec<TrackView> = self.hyps[0]
            .tracks
            .iter()
            .filter(|t| t.status == TrackStatus::Confirmed)
            .filter_map(|t| Some(self.view(t, *self.public.get(&t.key)?)))
            .collect();
        out.sort_by_key(|t| t.id);
        out
    }

    /// Tentative tracks of the best hypothesis (their `id` is `u32::MAX`).
    pub fn tentative(&self) -> Vec<TrackView> {
        self.hyps[0]
            .tracks
            .iter()
            .filter(|t| t.status == TrackStatus::Tentative)
            .map(|t| self.view(t, u32::MAX))
            .collect()
    }

    fn view(&self, t: &Track, id: u32) -> TrackView {
        let d = t.dominant();
        let frames = t.frames_in_view.max(1) as f64;
        let label_confidence: BTreeMap<String, f64> = t
            .labels
            .iter()
            .map(|e| {
                (
                    self.names[e.label as usize].clone(),
                    (e.score_sum / frames).min(1.0),
                )
            })
            .collect();
        TrackView {
            id,
            status: t.status,
            label: self.names[d.label as usize].clone(),
            class: self.names[d.class as usize].clone(),
            point_in_map: t.position(),
            sigma: t.p.map(f64::sqrt),
            confidence: (d.score_sum / frames).min(1.0),
            label_confidence,
            hits: t.hits,
            frames_in_view: t.frames_in_view,
            first_seen: t.first_seen,
            last_seen: t.last_seen,
            frozen: t.frozen || !self.in_vocabulary(d.label),
        }
    }
}

/// Merges confirmed tracks of the same dominant label closer than `merge_distance`;
/// returns `(absorbed key, survivor key)` pairs. The survivor is the one with the smaller
/// public id, else the older.
fn merge_duplicates(
    h: &mut Hypothesis,
    cfg: &TrackerConfig,
    public: &HashMap<u64, u32>,
) -> Vec<(u64, u64)> {
    let idx: Vec<usize> = (0..h.tracks.len())
        .filter(|&i| h.tracks[i].status == TrackStatus::Confirmed && !h.tracks[i].frozen)
        .collect();
    if idx.len() < 2 || (cfg.merge_distance <= 0.0 && cfg.merge_sigmas <= 0.0) {
        return Vec::new();
    }
    let smax = idx
        .iter()
        .map(|&i| h.tracks[i].sigma_meas)
        .fold(0.0, f64::max);
    let radius = cfg.merge_distance.max(cfg.merge_sigmas * smax);
    let points: Vec<[f64; 3]> = idx.iter().map(|&i| h.tracks[i].position()).collect();
    let Ok(tree) = ImmutableKdTree::<f64, 3>::new_from_slice(&points) else {
        return Vec::new();
    };
    let rank = |t: &Track| (public.get(&t.key).copied().unwrap_or(u32::MAX), t.key);
    let mut gone = vec![false; h.tracks.len()];
    let mut merges = Vec::new();
    for (a, &ia) in idx.iter().enumerate() {
        if gone[ia] {
            continue;
        }
        let near = tree
            .query(&points[a])
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .execute();
        for n in near {
            let ib = idx[n.item as usize];
            if ib == ia || gone[ib] || gone[ia] {
                continue;
            }
            if h.tracks[ia].dominant().label != h.tracks[ib].dominant().label {
                continue;
            }
            let limit = cfg
                .merge_distance
                .max(cfg.merge_sigmas * 0.5 * (h.tracks[ia].sigma_meas + h.tracks[ib].sigma_meas));
            if n.distance.sqrt() >= limit {
                continue;
            }
            let (keep, drop) = if rank(&h.tracks[ia]) <= rank(&h.tracks[ib]) {
                (ia, ib)
            } else {
                (ib, ia)
            };
            let other = (*h.tracks[drop]).clone();
            let t = Arc::make_mut(&mut h.tracks[keep]);
            for k in 0..3 {
                let (pa, pb) = (t.p[k], other.p[k]);
                t.x[k] = (t.x[k] * pb + other.x[k] * pa) / (pa + pb);
                t.p[k] = pa * pb / (pa + pb);
            }
            t.frames_in_view = t.frames_in_view.max(other.frames_in_view);
            t.first_seen = t.first_seen.min(other.first_seen);
            t.last_seen = t.last_seen.max(other.last_seen);
            t.misses_in_a_row = t.misses_in_a_row.min(other.misses_in_a_row);
            t.sigma_meas = (t.sigma_meas * t.hits as f64 + other.sigma_meas * other.hits as f64)
                / (t.hits + other.hits).max(1) as f64;
            t.hits += other.hits;
            t.score = t.score.max(other.score);
            t.support.absorb(&other.support);
            for e in other.labels {
                match t.labels.iter_mut().find(|x| x.label == e.label) {
                    Some(x) => {
                        x.hits += e.hits;
                        x.score_sum += e.score_sum;
                    }
                    None => t.labels.push(e),
                }
            }
            gone[drop] = true;
            merges.push((h.tracks[drop].key, h.tracks[keep].key));
        }
    }
    if !merges.is_empty() {
        let mut i = 0;
        h.tracks.retain(|_| {
            i += 1;
            !gone[i - 1]
        });
    }
    merges
}

/// Observations (`0..n_obs`) and tracks joined by gated pairs, as independent clusters:
/// (observations, tracks) each, every observation in exactly one, in order of the first
/// observation (union-find).
fn clusters(
    n_obs: usize,
    n_tracks: usize,
    edges: &[(usize, usize, f64)],
) -> Vec<(Vec<usize>, Vec<usize>)> {
    // Nodes: observations 0..n_obs, tracks n_obs + ti.
    let mut parent: Vec<usize> = (0..n_obs + n_tracks).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for &(j, ti, _) in edges {
        let (a, b) = (find(&mut parent, j), find(&mut parent, n_obs + ti));
        if a != b {
            parent[a] = b;
        }
    }
    let mut cluster_of: HashMap<usize, usize> = HashMap::new();
    let mut clusters: Vec<(Vec<usize>, Vec<usize>)> = Vec::new();
    for j in 0..n_obs {
        let root = find(&mut parent, j);
        let c = *cluster_of.entry(root).or_insert_with(|| {
            clusters.push((Vec::new(), Vec::new()));
            clusters.len() - 1
        });
        clusters[c].0.push(j);
    }
    for &(j, ti, _) in edges {
        let root = find(&mut parent, j);
        let ci = cluster_of[&root];
        if !clusters[ci].1.contains(&ti) {
            clusters[ci].1.push(ti);
        }
    }
    clusters
}

/// The `k` best assignments of one cluster's observations (`rows`) to its tracks (`cols`)
/// or to a new track each (its own column of cost 0), by Murty's method; per solution the
/// cost and each observation's track (`None`: new).
fn cluster_solutions(
    rows: &[usize],
    cols: &[usize],
    costs: &HashMap<(usize, usize), f64>,
    k: usize,
) -> ClusterSolutions {
    let m = cols.len() + rows.len();
    let matrix: Vec<Vec<f64>> = rows
        .iter()
        .enumerate()
        .map(|(ri, &j)| {
            (0..m)
                .map(|c| {
                    if c < cols.len() {
                        costs.get(&(j, cols[c])).copied().unwrap_or(FORBIDDEN)
                    } else if c - cols.len() == ri {
                        0.0
                    } else {
                        FORBIDDEN
                    }
                })
                .collect()
        })
        .collect();
    murty(&matrix, k)
        .into_iter()
        .map(|(c, assign)| {
            let a = rows
                .iter()
                .zip(assign)
                .map(|(&j, col)| (j, (col < cols.len()).then(|| cols[col])))
                .collect();
            (c, a)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(p: [f64; 3]) -> Observation {
        Observation {
            label: "table".into(),
            class: String::new(),
            score: 0.9,
            point_in_map: p,
            sigma: Some([0.3; 3]),
        }
    }

    #[test]
    fn support_stays_bounded_and_uniform_over_time() {
        let mut s = Support::new([0.0; 3]);
        for i in 1..10_000 {
            s.push([i as f64, 0.0, 0.0]);
        }
        assert!(s.points.len() < SUPPORT_CAP, "{}", s.points.len());
        assert!(s.points.len() >= SUPPORT_CAP / 2, "{}", s.points.len());
        // Kept positions are every stride-th one, from the first on.
        for (k, p) in s.points.iter().enumerate() {
            assert_eq!(p[0], (k as u32 * s.stride) as f64);
        }
        let m = s.median().unwrap()[0];
        assert!((m - 5_000.0).abs() < 100.0, "median {m}");
    }

    #[test]
    fn support_absorbs_within_the_cap() {
        let mut a = Support::new([0.0; 3]);
        let mut b = Support::new([10.0; 3]);
        for _ in 0..300 {
            a.push([0.0; 3]);
            b.push([10.0; 3]);
        }
        a.absorb(&b);
        assert!(a.points.len() < SUPPORT_CAP);
        assert!(a.points.iter().any(|p| p[0] == 10.0));
        assert!(a.points.iter().any(|p| p[0] == 0.0));
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median_of(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_of(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_of(&mut [7.0]), 7.0);
    }

    /// The first views of a large object see one end of it; the published position is the
    /// median of all views, not the filtered mean those first views pull towards them.
    #[test]
    fn published_position_is_the_median_of_the_observations() {
        let config = TrackerConfig {
            process_noise: 0.05,
            ..TrackerConfig::default()
        };
        let mut t = Tracker::new(config, &["table".to_string()]).unwrap();
        let mut xs = Vec::new();
        for i in 0..40 {
            // Eight views of the near end at x = 0.6, then the middle at x = 1.0 ± 0.1.
            let x = if i < 8 {
                0.6
            } else {
                1.0 + 0.1 * ((i % 5) as f64 - 2.0) / 2.0
            };
            xs.push(x);
            t.update(i as f64 * 0.2, &[obs([x, 0.0, 0.7])]).unwrap();
        }
        let tracks = t.tracks();
        assert_eq!(tracks.len(), 1, "{tracks:?}");
        let want = median_of(&mut xs);
        let got = tracks[0].point_in_map[0];
        assert!((got - want).abs() < 1e-9, "x {got}, median {want}");
        assert_eq!(tracks[0].point_in_map[1], 0.0);
    }
}
