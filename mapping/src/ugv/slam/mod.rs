//! 2D LiDAR SLAM: scan-to-submap matching for odometry, loop closure against earlier
//! submaps, and a pose graph optimised as closures arrive.
//!
//! - **Front end.** Each scan is predicted from the wheel odometry (or held still without
//!   it) and matched against the older of the two active submaps: a small correlative search
//!   then Gauss–Newton on the submap's likelihood field, with a prior towards the prediction
//!   ([`field::Field`]). A scan that moved `keyframe_distance` or turned `keyframe_angle`
//!   since the last keyframe becomes a keyframe: a pose of the graph, joined to the previous
//!   keyframe by the matched relative motion, and inserted into the active submaps. A submap
//!   is anchored to (expressed in the frame of) its first keyframe and is finished after
//!   `2 × submap_keyframes` keyframes; a new one starts every `submap_keyframes`.
//! - **Loop closure.** Every `loop_every` keyframes the newest keyframe is searched for in
//!   the finished submaps older than `loop_min_age` whose keyframes lie near its current
//!   estimate. The search window grows with the pose uncertainty between the two:
//!   `drift_per_metre` times their graph distance (the shortest path through the pose
//!   graph, an odometry edge costing the distance driven, a closure the distance whose drift
//!   equals its σ), plus `loop_window_min`, at most `loop_window_max`; the most uncertain
//!   candidates are searched first. The search is an exhaustive branch and bound over the
//!   window ([`field::Pyramid`]); its best pose is refined and kept only when the scan
//!   agrees with the submap (mean field `loop_min_score` and `loop_min_agreement` of the
//!   points within about 1.5 σ of a hit) and pins the translation (`loop_min_constraint`).
//!   The search runs on a thread of its own (module `search`) while the front end goes on;
//!   its closures are taken `loop_every` keyframes later, at the next search (or
//!   [`Slam2d::flush`]), so the result does not depend on the thread's speed.
//! - **Aliases.** A wide window can hold several places a scan fits (a corridor's repeating
//!   doors; the right one need not score best). A match from a window wider than
//!   `loop_unique_radius` must be unique: the best pose of the window outside that radius
//!   around it must score below `loop_unique_ratio` of it. A closure from a window wider
//!   than `loop_trust_window` then waits: the waiting closures of the last
//!   `loop_confirm_distance` metres that agree pairwise through the front end's motion
//!   ([`consistency::largest_consistent_set`], a maximum clique) are added together once
//!   their keyframes lie `loop_confirm_span` metres of driving apart; the waiting closures
//!   that disagree with them are dropped. An alias fits a few neighbouring scans; the right
//!   place fits the whole revisit.
//! - **Back end.** An accepted closure is a constraint (with a Huber kernel) between the
//!   submap's anchor and the keyframe; the graph is optimised ([`graph::PoseGraph`]) and a
//!   closure whose error stays above `loop_max_error` after the optimisation disagrees with
//!   the rest of the map: it is removed and the poses restored.
//!
//! Poses are those of the sensor; the map frame is the odometry frame (the front end starts
//! at the first odometry pose given; without odometry, at the origin).

pub mod consistency;
pub mod field;
pub mod graph;
pub mod pose;
pub mod relations;
mod search;

pub use search::SearchTiming;

use std::collections::HashSet;
use std::sync::Arc;

use field::{Field, Pyramid};
use graph::{Constraint, PoseGraph};
pub use pose::Pose2;

/// Errors of the SLAM module.
#[derive(Debug, thiserror::Error)]
pub enum SlamError {
    /// A parameter out of range.
    #[error("SLAM parameter {name}: {problem}")]
    Param {
        /// Which.
        name: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// A file that does not parse.
    #[error("{origin} line {line}: {problem}")]
    Parse {
        /// Its path.
        origin: String,
        /// 1-based line (0: the file as a whole).
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// The sparse solver failed (the graph is left as it was).
    #[error("pose-graph solver: {0}")]
    Solver(String),
}

/// Settings of [`Slam2d`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlamParams {
    /// Cell size of the submaps' likelihood fields, m.
    pub resolution: f64,
    /// Standard deviation of a hit's spread in the field, m.
    pub sigma: f64,
    /// Hits farther than this are not matched, m.
    pub max_range: f64,
    /// A scan is a keyframe after this much motion, m ...
    pub keyframe_distance: f64,
    /// ... or this much turn, rad.
    pub keyframe_angle: f64,
    /// Keyframes between submap starts (each submap holds twice as many).
    pub submap_keyframes: usize,
    /// Front-end prior weights (translation per m², rotation per rad², per point).
    pub prior_weights: (f64, f64),
    /// Standard deviation of a keyframe-to-keyframe motion: fixed part (m, rad) ...
    pub odom_sigma: (f64, f64),
    /// ... plus this fraction of the motion.
    pub odom_sigma_fraction: f64,
    /// Loop-closure search on every n-th keyframe.
    pub loop_every: usize,
    /// Submaps finished less than this long ago (s) are not closure candidates.
    pub loop_min_age: f64,
    /// Closure candidates tried per search (most uncertain first).
    pub loop_candidates: usize,
    /// Submaps closer than this through the graph (m) are not searched: the graph ties
    /// them to the keyframe already, and a closure would add little but cost.
    pub loop_min_graph_distance: f64,
    /// Search window: at least this, m ...
    pub loop_window_min: f64,
    /// ... growing by this much per metre driven ...
    pub drift_per_metre: f64,
    /// ... at most this, m.
    pub loop_window_max: f64,
    /// A closure found with a search window wider than this (m) is added only once a closure
    /// of a later keyframe agrees with it (a wide window is where aliasing lies) ...
    pub loop_trust_window: f64,
    /// ... found within this many metres driven ...
    pub loop_confirm_distance: f64,
    /// ... agreeing to this (m, rad) plus the front end's drift between the two; the largest
    /// set of such closures that all agree pairwise is added once its keyframes lie this many
    /// metres of driving apart (an alias of a place fits a few neighbouring scans, not the
    /// whole revisit).
    pub loop_confirm_tolerance: (f64, f64),
    /// See `loop_confirm_tolerance`, m.
    pub loop_confirm_span: f64,
    /// Heading window: at least this, rad, growing by `heading_drift_per_metre`, at most
    /// `loop_heading_max`.
    pub loop_heading_min: f64,
    /// Heading window growth, rad per m.
    pub heading_drift_per_metre: f64,
    /// Heading window cap, rad.
    pub loop_heading_max: f64,
    /// A closure needs this mean field value under its points ...
    pub loop_min_score: f64,
    /// ... its points must pin the translation in both directions (smaller over larger
    /// eigenvalue of the match's translation Hessian; a corridor's is near 0) ...
    pub loop_min_constraint: f64,
    /// ... and this fraction of its points on a submap hit.
    pub loop_min_agreement: f64,
    /// A closure from a search window wider than this radius (m) must be unique: the best
    /// pose of the window farther than this from it ...
    pub loop_unique_radius: f64,
    /// ... scores less than this fraction of its score (a corridor or a row of doors that
    /// repeats within the window matches in several places, and the best of them may be the
    /// wrong one).
    pub loop_unique_ratio: f64,
    /// Standard deviation of a closure (m, rad).
    pub loop_sigma: (f64, f64),
    /// Huber threshold of closures (whitened).
    pub loop_huber: f64,
    /// A closure whose whitened error exceeds this after optimising is rejected.
    pub loop_max_error: f64,
    /// Optimiser iterations per closure.
    pub iterations: usize,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            resolution: 0.05,
            sigma: 0.08,
            max_range: 15.0,
            keyframe_distance: 0.2,
            keyframe_angle: 4f64.to_radians(),
            submap_keyframes: 30,
            prior_weights: (1.0, 1.0),
            odom_sigma: (0.02, 0.5f64.to_radians()),
            odom_sigma_fraction: 0.02,
            loop_every: 3,
            loop_min_age: 30.0,
            loop_candidates: 3,
            loop_min_graph_distance: 0.0,
            loop_window_min: 0.5,
            drift_per_metre: 0.08,
            loop_window_max: 15.0,
            loop_trust_window: 1.0,
            loop_confirm_distance: 10.0,
            loop_confirm_tolerance: (0.15, 2f64.to_radians()),
            loop_confirm_span: 1.0,
            loop_heading_min: 5f64.to_radians(),
            heading_drift_per_metre: 0.5f64.to_radians(),
            loop_heading_max: 25f64.to_radians(),
            loop_min_score: 0.55,
            loop_min_constraint: 0.1,
            loop_min_agreement: 0.6,
            loop_unique_radius: 1.0,
            loop_unique_ratio: 0.9,
            loop_sigma: (0.05, 1f64.to_radians()),
            loop_huber: 3.0,
            loop_max_error: 5.0,
            iterations: 10,
        }
    }
}

impl SlamParams {
    /// Checks every value; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), SlamError> {
        let positive = [
            ("resolution", self.resolution),
            ("sigma", self.sigma),
            ("max_range", self.max_range),
            ("keyframe_distance", self.keyframe_distance),
            ("keyframe_angle", self.keyframe_angle),
            ("loop_window_min", self.loop_window_min),
            ("loop_window_max", self.loop_window_max),
            ("loop_heading_min", self.loop_heading_min),
            ("loop_trust_window", self.loop_trust_window),
            ("loop_unique_radius", self.loop_unique_radius),
            ("loop_confirm_distance", self.loop_confirm_distance),
            ("loop_confirm_tolerance.0", self.loop_confirm_tolerance.0),
            ("loop_confirm_tolerance.1", self.loop_confirm_tolerance.1),
            ("loop_heading_max", self.loop_heading_max),
            ("loop_huber", self.loop_huber),
            ("loop_max_error", self.loop_max_error),
            ("odom_sigma.0", self.odom_sigma.0),
            ("odom_sigma.1", self.odom_sigma.1),
            ("loop_sigma.0", self.loop_sigma.0),
            ("loop_sigma.1", self.loop_sigma.1),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SlamError::Param {
                    name,
                    problem: format!("{v} is not a positive number"),
                });
            }
        }
        let non_negative = [
            ("prior_weights.0", self.prior_weights.0),
            ("prior_weights.1", self.prior_weights.1),
            ("odom_sigma_fraction", self.odom_sigma_fraction),
            ("loop_min_age", self.loop_min_age),
            ("loop_min_graph_distance", self.loop_min_graph_distance),
            ("loop_confirm_span", self.loop_confirm_span),
            ("drift_per_metre", self.drift_per_metre),
            ("heading_drift_per_metre", self.heading_drift_per_metre),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SlamError::Param {
                    name,
                    problem: format!("{v} is not a number ≥ 0"),
                });
            }
        }
        for (name, v) in [
            ("loop_min_score", self.loop_min_score),
            ("loop_min_agreement", self.loop_min_agreement),
            ("loop_min_constraint", self.loop_min_constraint),
            ("loop_unique_ratio", self.loop_unique_ratio),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(SlamError::Param {
                    name,
                    problem: format!("{v} is not in (0, 1]"),
                });
            }
        }
        if self.resolution > 0.5 || self.sigma < self.resolution * 0.5 {
            return Err(SlamError::Param {
                name: "resolution",
                problem: format!(
                    "{} m with sigma {} m: need resolution ≤ 0.5 m and sigma ≥ resolution / 2",
                    self.resolution, self.sigma
                ),
            });
        }
        for (name, v) in [
            ("submap_keyframes", self.submap_keyframes),
            ("loop_every", self.loop_every),
            ("loop_candidates", self.loop_candidates),
            ("iterations", self.iterations),
        ] {
            if v == 0 {
                return Err(SlamError::Param {
                    name,
                    problem: "must be at least 1".into(),
                });
            }
        }
        Ok(())
    }
}

/// One loop closure that passed the scan checks.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LoopClosure {
    /// Stamp of the keyframe, s.
    pub stamp: f64,
    /// The keyframe.
    pub keyframe: usize,
    /// The submap it was found in.
    pub submap: usize,
    /// The submap's anchor keyframe.
    pub anchor: usize,
    /// Mean field value under the scan's points.
    pub score: f64,
    /// Fraction of points on a submap hit.
    pub agreement: f64,
    /// How well the points pin the translation (see `SlamParams::loop_min_constraint`).
    pub constraint: f64,
    /// How far the match put the keyframe from its estimate, m.
    pub correction_m: f64,
    /// Half-width of the position search that found it, m.
    pub window_m: f64,
    /// The score of another place of the search window (farther than `loop_unique_radius`
    /// from the match) that reaches `loop_unique_ratio` of the match's score, over that
    /// score; 0 when none does or the window is too small to hold another place.
    pub alternative: f64,
    /// Graph distance between the keyframe and the submap before the closure, m.
    pub graph_distance_m: f64,
    /// The keyframe's pose in the anchor's frame that the match measured (x, y in m, yaw in
    /// rad).
    pub relative: [f64; 3],
    /// Kept in the graph (`false`: see `outcome`).
    pub accepted: bool,
    /// What became of it.
    pub outcome: ClosureOutcome,
    /// Its whitened error after the optimisation (0 when it never reached the graph).
    pub error: f64,
}

/// What became of a loop closure that passed the scan checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClosureOutcome {
    /// In the graph.
    Accepted,
    /// Added, then removed: the optimised graph disagreed with it.
    Inconsistent,
    /// From a wide search, and no later closure agreed with it: never added.
    Unconfirmed,
    /// Another place in the search window matched nearly as well: never added.
    Ambiguous,
}

impl ClosureOutcome {
    /// Its name in `summary.json` (as serialised).
    pub fn name(self) -> &'static str {
        match self {
            ClosureOutcome::Accepted => "accepted",
            ClosureOutcome::Inconsistent => "inconsistent",
            ClosureOutcome::Unconfirmed => "unconfirmed",
            ClosureOutcome::Ambiguous => "ambiguous",
        }
    }
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SlamStats {
    /// Scans given.
    pub scans: usize,
    /// Scans matched against a submap.
    pub matched: usize,
    /// Keyframes.
    pub keyframes: usize,
    /// Submaps started.
    pub submaps: usize,
    /// Closure searches (one submap each).
    pub searches: usize,
    /// Searches that found a pose above `loop_min_score`.
    pub found: usize,
    /// Found closures rejected by the agreement check.
    pub rejected_agreement: usize,
    /// Found closures rejected because the scan leaves the translation free (a corridor).
    pub rejected_degenerate: usize,
    /// Found closures rejected because another place in the window matches nearly as well.
    pub rejected_ambiguous: usize,
    /// Closures rejected after the optimisation (inconsistent with the graph).
    pub rejected_inconsistent: usize,
    /// Wide-window closures set aside to wait for confirmation.
    pub pending: usize,
    /// ... confirmed by a later closure (both added).
    pub confirmed: usize,
    /// ... dropped unconfirmed.
    pub unconfirmed: usize,
    /// Closures kept.
    pub accepted: usize,
    /// Optimisations run.
    pub optimizations: usize,
    /// Optimisations the solver failed (their closures were dropped, the poses kept).
    pub solver_failures: usize,
}

impl Keyframe {
    /// Its pose in the front end's frame.
    pub fn local(&self) -> Pose2 {
        self.local
    }
    /// Its hits (sensor frame, within `max_range`).
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }
}

/// A keyframe: a pose of the graph.
#[derive(Debug, Clone)]
pub struct Keyframe {
    /// Stamp, s.
    pub stamp: f64,
    /// Pose in the front end's (never corrected) frame.
    local: Pose2,
    /// Hits within `max_range`, sensor frame.
    points: Vec<(f64, f64)>,
    /// Path length driven up to here, m.
    travelled: f64,
}

#[derive(Debug, Clone)]
struct Submap {
    anchor: usize,
    keyframes: usize,
    /// Live while active; dropped when finished (rebuilt from `hits` for a search).
    field: Option<Field>,
    /// Distinct hits to a quarter cell, in the submap's frame, while it is active ...
    hits: HashSet<(i32, i32)>,
    /// ... and once it is finished, as the fine cells' centres its fields for a search are
    /// built from (taken once from `hits`, which is emptied then).
    finished_hits: Option<Arc<Vec<(f64, f64)>>>,
    /// Keyframe positions in the submap's frame: sum (for the centre) and list (radius).
    positions: Vec<(f64, f64)>,
    finished_stamp: Option<f64>,
    last_keyframe: usize,
}

/// What one scan did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamUpdate {
    /// The scan's pose in the map frame.
    pub pose: Pose2,
    /// Its pose in the front end's frame (see [`Slam2d::optimized_pose`]).
    pub local: Pose2,
    /// The keyframe it became, if it did.
    pub keyframe: Option<usize>,
    /// `true` when an optimisation moved the keyframes.
    pub optimized: bool,
}

/// The 2D SLAM of one robot.
#[derive(Debug, Clone)]
pub struct Slam2d {
    params: SlamParams,
    graph: PoseGraph,
    keyframes: Vec<Keyframe>,
    submaps: Vec<Submap>,
    /// Indices of the active submaps (oldest first).
    active: Vec<usize>,
    local: Pose2,
    last_odom: Option<Pose2>,
    travelled: f64,
    /// Closures from wide searches waiting for a later one that agrees.
    pending: Vec<Found>,
    closures: Vec<LoopClosure>,
    stats: SlamStats,
    /// Pyramids of recently searched submaps.
    cache: Vec<(usize, Arc<Pyramid>)>,
    /// The loop-closure search of the last keyframe searched, running beside the front end
    /// ([`search`]); taken at the next search or [`Slam2d::flush`].
    search: Option<search::Search>,
    search_timing: SearchTiming,
    /// The last solver failure.
    last_error: Option<String>,
}

impl Slam2d {
    /// A SLAM with `params` (validated).
    pub fn new(params: SlamParams) -> Result<Self, SlamError> {
        params.validate()?;
        Ok(Slam2d {
            params,
            graph: PoseGraph::default(),
            keyframes: Vec::new(),
            submaps: Vec::new(),
            active: Vec::new(),
            local: Pose2::default(),
            last_odom: None,
            travelled: 0.0,
            pending: Vec::new(),
            closures: Vec::new(),
            stats: SlamStats::default(),
            cache: Vec::new(),
            search: None,
            search_timing: SearchTiming::default(),
            last_error: None,
        })
    }

    /// The last solver failure, if any (its closures were dropped).
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// The settings.
    pub fn params(&self) -> &SlamParams {
        &self.params
    }
    /// Counters.
    pub fn stats(&self) -> &SlamStats {
        &self.stats
    }
    /// How long the loop-closure searches took beside the front end (wall time: it differs
    /// from run to run, unlike the poses).
    pub fn search_timing(&self) -> SearchTiming {
        self.search_timing
    }
    /// Every closure that passed the scan checks (accepted or rejected by the graph).
    pub fn closures(&self) -> &[LoopClosure] {
        &self.closures
    }
    /// The keyframes' poses in the map frame (optimised).
    pub fn keyframe_poses(&self) -> &[Pose2] {
        &self.graph.poses
    }
    /// The keyframes.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }
    /// The map-frame pose now of a scan taken at `stamp` with front-end pose `local`: it keeps
    /// its offset from the last keyframe at or before it, which the optimisation moved.
    pub fn optimized_pose(&self, stamp: f64, local: &Pose2) -> Pose2 {
        let k = self.keyframes.partition_point(|k| k.stamp <= stamp);
        if k == 0 {
            return self.correction_at(0).compose(local);
        }
        self.correction_at(k - 1).compose(local)
    }

    /// The map frame from the front end's frame at keyframe `k` (identity without keyframes).
    fn correction_at(&self, k: usize) -> Pose2 {
        match (self.keyframes.get(k), self.graph.poses.get(k)) {
            (Some(kf), Some(g)) => g.compose(&kf.local.inverse()),
            _ => Pose2::default(),
        }
    }

    /// Bytes held by fields, pyramids and keyframes (approximate).
    pub fn memory_bytes(&self) -> usize {
        let fields: usize = self
            .submaps
            .iter()
            .map(|s| {
                s.field.as_ref().map_or(0, Field::memory_bytes)
                    + s.hits.capacity() * 12
                    + s.finished_hits.as_ref().map_or(0, |h| h.capacity() * 16)
            })
            .sum();
        let pyramids: usize = self.cache.iter().map(|(_, p)| p.memory_bytes()).sum();
        let kf: usize = self
            .keyframes
            .iter()
            .map(|k| k.points.capacity() * 16)
            .sum();
        fields + pyramids + kf
    }

    /// The map frame from the front end's frame, from the newest keyframe.
    fn correction(&self) -> Pose2 {
        match (self.keyframes.last(), self.graph.poses.last()) {
            (Some(k), Some(g)) => g.compose(&k.local.inverse()),
            _ => Pose2::default(),
        }
    }

    /// Integrates a scan at `stamp` (s) taken at odometry pose `odom` (the sensor's, `None`
    /// without odometry) with hits `points` (sensor frame, finite). Returns its pose.
    pub fn add_scan(
        &mut self,
        stamp: f64,
        odom: Option<Pose2>,
        points: &[(f64, f64)],
    ) -> Result<SlamUpdate, SlamError> {
        self.stats.scans += 1;
        let max2 = self.params.max_range * self.params.max_range;
        let pts: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.0 * p.0 + p.1 * p.1 <= max2)
            .collect();
        let step = match (self.last_odom, odom) {
            (Some(a), Some(b)) => a.between(&b),
            // The map frame is the odometry frame: the first odometry pose seen before any
            // keyframe starts the front end.
            (None, Some(b)) if self.keyframes.is_empty() => self.local.between(&b),
            _ => Pose2::default(),
        };
        if odom.is_some() {
            self.last_odom = odom;
        }
        let predicted = self.local.compose(&step);
        let matched = self.match_local(&predicted, &pts);
        let before = self.local;
        self.local = matched.unwrap_or(predicted);
        self.travelled += before.dist(&self.local);
        let is_keyframe = self.keyframes.last().is_none_or(|k| {
            let d = k.local.between(&self.local);
            d.x.hypot(d.y) >= self.params.keyframe_distance
                || d.th.abs() >= self.params.keyframe_angle
        });
        let mut update = SlamUpdate {
            pose: self.correction().compose(&self.local),
            local: self.local,
            keyframe: None,
            optimized: false,
        };
        if !is_keyframe || pts.len() < 10 {
            return Ok(update);
        }
        let id = self.add_keyframe(stamp, pts);
        update.keyframe = Some(id);
        if id.is_multiple_of(self.params.loop_every) {
            update.optimized = self.close_loops(id)?;
        }
        update.pose = self.graph.poses[id];
        Ok(update)
    }

    /// The scan matched against the older active submap, in the front end's frame.
    fn match_local(&mut self, predicted: &Pose2, pts: &[(f64, f64)]) -> Option<Pose2> {
        let &s = self.active.first()?;
        let sub = &self.submaps[s];
        let field = sub.field.as_ref()?;
        if sub.keyframes < 3 || pts.len() < 10 {
            return None;
        }
        let anchor = self.keyframes[sub.anchor].local;
        let p0 = anchor.between(predicted);
        // From the prediction first; a poor fit tries a small window around it.
        let (mut fine, mut score) = field.refine(&p0, &p0, pts, self.params.prior_weights);
        if score < 0.5 {
            let (coarse, _) = field.grid_search(
                &p0,
                pts,
                (self.params.resolution, 2),
                (0.5f64.to_radians(), 4),
            );
            let (f2, s2) = field.refine(&coarse, &p0, pts, self.params.prior_weights);
            if s2 > score {
                (fine, score) = (f2, s2);
            }
        }
        if !(fine.is_finite() && score > 0.2) || fine.dist(&p0) > 0.5 {
            return None;
        }
        self.stats.matched += 1;
        Some(anchor.compose(&fine))
    }

    fn add_keyframe(&mut self, stamp: f64, pts: Vec<(f64, f64)>) -> usize {
        let id = self.keyframes.len();
        let global = self.correction().compose(&self.local);
        if let Some(prev) = self.keyframes.last() {
            let z = prev.local.between(&self.local);
            let (st, sr) = self.params.odom_sigma;
            let f = self.params.odom_sigma_fraction;
            let d = z.x.hypot(z.y);
            let sig_t = st + f * d;
            let sig_r = sr + f * z.th.abs() + 0.1 * f * d;
            self.graph.constraints.push(Constraint {
                a: id - 1,
                b: id,
                z,
                info: [
                    1.0 / (sig_t * sig_t),
                    1.0 / (sig_t * sig_t),
                    1.0 / (sig_r * sig_r),
                ],
                huber: None,
            });
        }
        self.graph.poses.push(global);
        self.keyframes.push(Keyframe {
            stamp,
            local: self.local,
            points: pts,
            travelled: self.travelled,
        });
        self.stats.keyframes += 1;
        // Submaps: start one every `submap_keyframes`, finish at twice that.
        let n = self.params.submap_keyframes;
        if self
            .active
            .last()
            .is_none_or(|&s| self.submaps[s].keyframes >= n)
        {
            self.submaps.push(Submap {
                anchor: id,
                keyframes: 0,
                field: Some(Field::new(self.params.resolution, self.params.sigma)),
                hits: HashSet::new(),
                finished_hits: None,
                positions: Vec::new(),
                finished_stamp: None,
                last_keyframe: id,
            });
            self.active.push(self.submaps.len() - 1);
            self.stats.submaps += 1;
        }
        let kf = &self.keyframes[id];
        for &s in &self.active {
            let sub = &mut self.submaps[s];
            let rel = self.keyframes[sub.anchor].local.between(&kf.local);
            let hits: Vec<(f64, f64)> = kf.points.iter().map(|&p| rel.apply(p)).collect();
            if let Some(f) = sub.field.as_mut() {
                f.insert(&hits);
                sub.hits.extend(hits.iter().map(|&p| f.fine_of(p)));
            }
            sub.positions.push((rel.x, rel.y));
            sub.keyframes += 1;
            sub.last_keyframe = id;
        }
        if let Some(&s) = self.active.first()
            && self.submaps[s].keyframes >= 2 * n
        {
            self.active.remove(0);
            let sub = &mut self.submaps[s];
            sub.field = None;
            let hits = std::mem::take(&mut sub.hits);
            sub.finished_hits = Some(Arc::new(search::hit_points(&hits, &self.params)));
            sub.finished_stamp = Some(stamp);
        }
        id
    }

    /// The cached pyramid of submap `s`, if there is one.
    fn cached_pyramid(&self, s: usize) -> Option<Arc<Pyramid>> {
        self.cache
            .iter()
            .find(|(id, _)| *id == s)
            .map(|(_, p)| p.clone())
    }

    /// Keeps submap `s`'s pyramid as the most recently used (evicting the oldest).
    fn cache_pyramid(&mut self, s: usize, pyramid: Arc<Pyramid>) {
        self.cache.retain(|(id, _)| *id != s);
        if self.cache.len() >= PYRAMID_CACHE {
            self.cache.remove(0);
        }
        self.cache.push((s, pyramid));
    }

    /// Graph distance (m) from keyframe `from` to every keyframe: the shortest path through
    /// the constraints, where an odometry edge costs the distance driven and a loop closure
    /// the distance whose drift equals its standard deviation. Drift accumulates along it,
    /// so it bounds how far an estimate can be off relative to the keyframe.
    fn graph_distances(&self, from: usize) -> Vec<f64> {
        let n = self.graph.poses.len();
        let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        let closure_cost = if self.params.drift_per_metre > 0.0 {
            self.params.loop_sigma.0 / self.params.drift_per_metre
        } else {
            0.0
        };
        for c in &self.graph.constraints {
            let w = if c.huber.is_some() {
                closure_cost
            } else {
                c.z.x.hypot(c.z.y)
            };
            adj[c.a].push((c.b, w));
            adj[c.b].push((c.a, w));
        }
        let mut dist = vec![f64::INFINITY; n];
        let mut heap = std::collections::BinaryHeap::new();
        dist[from] = 0.0;
        heap.push(std::cmp::Reverse((Ordered(0.0), from)));
        while let Some(std::cmp::Reverse((Ordered(d), u))) = heap.pop() {
            if d > dist[u] {
                continue;
            }
            for &(v, w) in &adj[u] {
                let nd = d + w;
                if nd < dist[v] {
                    dist[v] = nd;
                    heap.push(std::cmp::Reverse((Ordered(nd), v)));
                }
            }
        }
        dist
    }

    /// The finished submaps old enough to close a loop with keyframe `id` whose keyframes lie
    /// within the search window of its estimate, most uncertain (largest graph distance)
    /// first, at most `loop_candidates`.
    fn loop_candidates(&self, id: usize) -> Vec<Candidate> {
        let kf_pose = self.graph.poses[id];
        let stamp = self.keyframes[id].stamp;
        let dist = self.graph_distances(id);
        let p = &self.params;
        let mut out: Vec<Candidate> = Vec::new();
        for (s, sub) in self.submaps.iter().enumerate() {
            let Some(done) = sub.finished_stamp else {
                continue;
            };
            if stamp - done < p.loop_min_age {
                continue;
            }
            let graph_m = dist[sub.anchor..=sub.last_keyframe]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            if !graph_m.is_finite() || graph_m < p.loop_min_graph_distance {
                continue;
            }
            let window = (p.loop_window_min + p.drift_per_metre * graph_m).min(p.loop_window_max);
            let heading =
                (p.loop_heading_min + p.heading_drift_per_metre * graph_m).min(p.loop_heading_max);
            let rel = self.graph.poses[sub.anchor].between(&kf_pose);
            let near = sub
                .positions
                .iter()
                .map(|q| (q.0 - rel.x).hypot(q.1 - rel.y))
                .fold(f64::INFINITY, f64::min);
            if near <= window + 1.0 {
                out.push(Candidate {
                    submap: s,
                    anchor: sub.anchor,
                    rel,
                    window,
                    heading,
                    graph_m,
                });
            }
        }
        out.sort_by(|a, b| b.graph_m.total_cmp(&a.graph_m));
        out.truncate(p.loop_candidates);
        out
    }

    /// Whether closures `a` and `b` (of two keyframes, `b` the later) tell the same story: the
    /// pose of `b`'s keyframe predicted from `a`'s closure and the front end's motion between
    /// the two keyframes agrees with `b`'s closure.
    fn consistent(&self, a: &Found, b: &Found) -> bool {
        let motion = self.keyframes[a.keyframe]
            .local
            .between(&self.keyframes[b.keyframe].local);
        let predicted = a.z.compose(&motion);
        let anchors =
            self.graph.poses[a.candidate.anchor].between(&self.graph.poses[b.candidate.anchor]);
        let measured = anchors.compose(&b.z);
        let driven = (b.travelled - a.travelled).abs();
        let p = &self.params;
        let tol_t = p.loop_confirm_tolerance.0 + p.odom_sigma_fraction * driven;
        let tol_r = p.loop_confirm_tolerance.1 + p.odom_sigma_fraction * 0.1 * driven;
        predicted.dist(&measured) <= tol_t && pose::wrap(predicted.th - measured.th).abs() <= tol_r
    }

    /// Takes the running search's closures (below), then starts keyframe `id`'s search in
    /// the finished submaps near it. Returns whether the poses moved.
    fn close_loops(&mut self, id: usize) -> Result<bool, SlamError> {
        let moved = self.take_search(Some(id))?;
        let candidates = self
            .loop_candidates(id)
            .into_iter()
            .filter_map(|c| {
                let target = search::Target {
                    hits: self.submaps[c.submap].finished_hits.clone()?,
                    pyramid: self.cached_pyramid(c.submap),
                };
                Some((c, target))
            })
            .collect();
        self.search = Some(search::Search::start(search::SearchJob {
            keyframe: id,
            points: self.keyframes[id].points.clone(),
            travelled: self.keyframes[id].travelled,
            candidates,
            params: self.params.clone(),
        }));
        Ok(moved)
    }

    /// Waits for the running loop-closure search, if any, and adds and optimises the
    /// closures it found; returns whether the poses moved. The SLAM does this itself at its
    /// next search; call it at the end of the input.
    pub fn flush(&mut self) -> Result<bool, SlamError> {
        self.take_search(None)
    }

    /// The running search's closures, added ([`Slam2d::add_searched`]); taken at keyframe
    /// `at`'s search, its time counts against the data's time since its own keyframe.
    fn take_search(&mut self, at: Option<usize>) -> Result<bool, SlamError> {
        let Some(s) = self.search.take() else {
            return Ok(false);
        };
        let searched = s.keyframe();
        let (found, took) = s.join();
        if let Some(id) = at {
            let t = &mut self.search_timing;
            let lead = self.keyframes[id].stamp - self.keyframes[searched].stamp;
            t.searches += 1;
            t.longest_s = t.longest_s.max(took);
            t.longest_wait_at_pace_s = t.longest_wait_at_pace_s.max(took - lead);
        }
        self.add_searched(searched, found)
    }

    /// Counts, confirms and adds the closures of keyframe `id`'s search. Closures found with
    /// a search window wider than `loop_trust_window` wait until a closure of a later
    /// keyframe agrees with them.
    fn add_searched(
        &mut self,
        id: usize,
        searched: Vec<search::Searched>,
    ) -> Result<bool, SlamError> {
        let travelled = self.keyframes[id].travelled;
        let confirm = self.params.loop_confirm_distance;
        let (waiting, expired): (Vec<Found>, Vec<Found>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|f| travelled - f.travelled <= confirm);
        self.pending = waiting;
        self.stats.unconfirmed += expired.len();
        for f in &expired {
            self.record(f, ClosureOutcome::Unconfirmed, 0.0);
        }
        let mut ready: Vec<Found> = Vec::new();
        let mut wide = false;
        for s in searched {
            self.cache_pyramid(s.candidate.submap, s.pyramid);
            self.stats.searches += 1;
            let Some(f) = s.found else {
                continue;
            };
            self.stats.found += 1;
            if f.score < self.params.loop_min_score || f.agreement < self.params.loop_min_agreement
            {
                self.stats.rejected_agreement += 1;
                continue;
            }
            if f.constraint < self.params.loop_min_constraint {
                self.stats.rejected_degenerate += 1;
                continue;
            }
            if f.alternative >= self.params.loop_unique_ratio {
                self.stats.rejected_ambiguous += 1;
                self.record(&f, ClosureOutcome::Ambiguous, 0.0);
                continue;
            }
            if s.candidate.window <= self.params.loop_trust_window {
                ready.push(f);
                continue;
            }
            // A wide search: kept until enough later closures agree with it.
            if self.pending.len() >= MAX_PENDING {
                let oldest = self.pending.remove(0);
                self.stats.unconfirmed += 1;
                self.record(&oldest, ClosureOutcome::Unconfirmed, 0.0);
            }
            self.stats.pending += 1;
            self.pending.push(f);
            wide = true;
        }
        if wide {
            ready.extend(self.confirmed_group());
        }
        self.add_closures(ready)
    }

    /// The largest set of waiting wide-window closures that agree pairwise, taken out of the
    /// waiting list once its keyframes lie `loop_confirm_span` apart (the waiting closures
    /// that disagree with it are dropped); empty until then.
    fn confirmed_group(&mut self) -> Vec<Found> {
        let set = consistency::largest_consistent_set(self.pending.len(), |i, j| {
            let (a, b) = (&self.pending[i], &self.pending[j]);
            if a.keyframe <= b.keyframe {
                self.consistent(a, b)
            } else {
                self.consistent(b, a)
            }
        });
        let (lo, hi) = set
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
                let t = self.pending[i].travelled;
                (lo.min(t), hi.max(t))
            });
        if set.len() < 2 || hi - lo < self.params.loop_confirm_span {
            return Vec::new();
        }
        let mut group = Vec::with_capacity(set.len());
        for (i, f) in std::mem::take(&mut self.pending).into_iter().enumerate() {
            if set.binary_search(&i).is_ok() {
                group.push(f);
            } else {
                self.stats.unconfirmed += 1;
                self.record(&f, ClosureOutcome::Unconfirmed, 0.0);
            }
        }
        self.stats.confirmed += group.len();
        group
    }

    /// Keeps closure `f` in the record with its `outcome` and whitened `error`.
    fn record(&mut self, f: &Found, outcome: ClosureOutcome, error: f64) {
        self.closures.push(LoopClosure {
            stamp: self.keyframes[f.keyframe].stamp,
            keyframe: f.keyframe,
            submap: f.candidate.submap,
            anchor: f.candidate.anchor,
            score: f.score,
            agreement: f.agreement,
            constraint: f.constraint,
            correction_m: f.z.dist(&f.candidate.rel),
            window_m: f.candidate.window,
            alternative: f.alternative,
            graph_distance_m: f.candidate.graph_m,
            relative: [f.z.x, f.z.y, f.z.th],
            accepted: outcome == ClosureOutcome::Accepted,
            outcome,
            error,
        });
    }

    /// Adds `found` as closures (Huber-kerneled), optimises, and removes those the optimised
    /// graph disagrees with. Returns whether the poses moved.
    fn add_closures(&mut self, found: Vec<Found>) -> Result<bool, SlamError> {
        if found.is_empty() {
            return Ok(false);
        }
        let first = self.graph.constraints.len();
        let (st, sr) = self.params.loop_sigma;
        for f in &found {
            self.graph.constraints.push(Constraint {
                a: f.candidate.anchor,
                b: f.keyframe,
                z: f.z,
                info: [1.0 / (st * st), 1.0 / (st * st), 1.0 / (sr * sr)],
                huber: Some(self.params.loop_huber),
            });
        }
        let saved = self.graph.poses.clone();
        self.stats.optimizations += 1;
        if let Err(e) = self.graph.optimize(self.params.iterations) {
            // The graph as it was: these closures are dropped.
            self.graph.constraints.truncate(first);
            self.graph.poses = saved;
            self.stats.solver_failures += 1;
            self.last_error = Some(e.to_string());
            return Ok(false);
        }
        let mut rejected = Vec::new();
        for (k, f) in found.iter().enumerate() {
            let ci = first + k;
            let error = self.graph.constraints[ci].whitened_error(&self.graph.poses);
            let accepted = error <= self.params.loop_max_error;
            if !accepted {
                rejected.push(ci);
            }
            let outcome = if accepted {
                ClosureOutcome::Accepted
            } else {
                ClosureOutcome::Inconsistent
            };
            self.record(f, outcome, error);
        }
        if !rejected.is_empty() {
            self.stats.rejected_inconsistent += rejected.len();
            for &ci in rejected.iter().rev() {
                self.graph.constraints.remove(ci);
            }
            self.graph.poses = saved.clone();
            if rejected.len() < found.len() {
                self.stats.optimizations += 1;
                if let Err(e) = self.graph.optimize(self.params.iterations) {
                    self.graph.constraints.truncate(first);
                    self.graph.poses = saved;
                    self.stats.solver_failures += 1;
                    self.last_error = Some(e.to_string());
                    return Ok(false);
                }
            }
        }
        let kept = found.len() - rejected.len();
        self.stats.accepted += kept;
        Ok(kept > 0)
    }
}

/// Pyramids of recently searched submaps kept (a few MB each): a keyframe is searched in up
/// to `loop_candidates` submaps, and its successors mostly in the same ones.
const PYRAMID_CACHE: usize = 2;

/// Wide-window closures waiting for agreement, at most (the oldest goes first).
const MAX_PENDING: usize = 128;

/// A finished submap to search for a keyframe.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    submap: usize,
    anchor: usize,
    /// The keyframe's estimate in the anchor's frame.
    rel: Pose2,
    /// Search half-widths (m, rad).
    window: f64,
    heading: f64,
    /// Graph distance between the keyframe and the submap, m.
    graph_m: f64,
}

/// A match that passed the branch and bound, with its scan checks.
#[derive(Debug, Clone, Copy)]
struct Found {
    keyframe: usize,
    candidate: Candidate,
    /// The keyframe in the anchor's frame.
    z: Pose2,
    score: f64,
    agreement: f64,
    constraint: f64,
    /// The branch and bound's pose and score (before the refinement).
    coarse: Pose2,
    coarse_score: f64,
    /// See [`LoopClosure::alternative`].
    alternative: f64,
    /// Path length at the keyframe, m.
    travelled: f64,
}

/// An `f64` ordered by `total_cmp`, for the graph search's heap.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ordered(f64);

impl Eq for Ordered {}

impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}
