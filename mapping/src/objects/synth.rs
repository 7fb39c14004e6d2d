//! A synthetic detection sequence with known truth, and the tracking metrics the issue asks
//! for: ID switches, false tracks, objects missed, duplicates, position error.
//!
//! The robot drives along a straight line; objects within `sensor_range` are in view. Each
//! frame an object in view is detected with probability `detection_probability`, with
//! Gaussian noise (σ = `noise_sigma + noise_per_metre · range` per axis), and
//! Poisson(`false_positives_per_frame`) false detections fall uniformly in view. The default
//! scene holds two chairs 0.9 m apart and a person 0.7 m from a bottle.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::ObjectsError;
use super::tracker::{Observation, Tracker};
use crate::assignment::{FORBIDDEN, complete};

/// A small deterministic generator (SplitMix64) with uniform, normal and Poisson draws.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Poisson with mean `lambda` (Knuth).
    pub fn poisson(&mut self, lambda: f64) -> usize {
        let l = (-lambda).exp();
        let (mut k, mut p) = (0, 1.0);
        loop {
            p *= self.uniform();
            if p <= l {
                return k;
            }
            k += 1;
        }
    }
}

/// A true object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthObject {
    /// Its label.
    pub label: String,
    /// Position in the map frame, metres.
    pub point_in_map: [f64; 3],
}

/// Parameters of the synthetic sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// The objects.
    pub objects: Vec<TruthObject>,
    /// Frames.
    pub frames: usize,
    /// Seconds between frames.
    pub dt: f64,
    /// Robot start (x, y) and velocity (m/s along x, y).
    pub start: [f64; 2],
    /// See `start`.
    pub velocity: [f64; 2],
    /// Objects closer than this (horizontally) are in view, metres.
    pub sensor_range: f64,
    /// Chance of detecting an object in view.
    pub detection_probability: f64,
    /// Noise σ per axis at zero range, metres.
    pub noise_sigma: f64,
    /// Noise σ growth per metre of range.
    pub noise_per_metre: f64,
    /// Mean false detections per frame.
    pub false_positives_per_frame: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for Scenario {
    fn default() -> Self {
        let o = |label: &str, x: f64, y: f64, z: f64| TruthObject {
            label: label.into(),
            point_in_map: [x, y, z],
        };
        Scenario {
            objects: vec![
                o("person", 4.0, 2.0, 0.9),
                o("chair", 8.0, -1.5, 0.45),
                o("chair", 8.9, -1.5, 0.45), // two close objects of one label
                o("car", 14.0, 4.0, 0.8),
                o("person", 18.0, -2.0, 0.9),
                o("bottle", 18.0, -2.7, 0.8), // close to a person, another label
                o("chair", 22.0, 1.0, 0.45),
                o("car", 26.0, -4.0, 0.8),
                o("person", 30.0, 3.0, 0.9),
                o("bottle", 33.0, 0.5, 0.4),
            ],
            frames: 200,
            dt: 0.2,
            start: [0.0, 0.0],
            velocity: [1.0, 0.0],
            sensor_range: 7.0,
            detection_probability: 0.8,
            noise_sigma: 0.08,
            noise_per_metre: 0.02,
            false_positives_per_frame: 0.6,
            seed: 1,
        }
    }
}

/// One frame of the sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time, seconds.
    pub stamp: f64,
    /// Robot position (x, y).
    pub robot: [f64; 2],
    /// Detections with the index of the true object (`None`: false positive).
    pub observations: Vec<(Observation, Option<usize>)>,
}

impl Scenario {
    /// The labels of the scene (the tracker's vocabulary).
    pub fn labels(&self) -> Vec<String> {
        let set: BTreeSet<&str> = self.objects.iter().map(|o| o.label.as_str()).collect();
        set.into_iter().map(String::from).collect()
    }

    /// Whether a point is in view from robot position `robot`.
    pub fn in_view(&self, robot: [f64; 2], p: [f64; 3]) -> bool {
        (p[0] - robot[0]).hypot(p[1] - robot[1]) <= self.sensor_range
    }

    /// Generates the frames.
    pub fn generate(&self) -> Vec<Frame> {
        let mut rng = Rng::new(self.seed);
        let labels = self.labels();
        (0..self.frames)
            .map(|f| {
                let stamp = f as f64 * self.dt;
                let robot = [
                    self.start[0] + self.velocity[0] * stamp,
                    self.start[1] + self.velocity[1] * stamp,
                ];
                let mut observations = Vec::new();
                for (i, o) in self.objects.iter().enumerate() {
                    if !self.in_view(robot, o.point_in_map)
                        || rng.uniform() >= self.detection_probability
                    {
                        continue;
                    }
                    let range = (o.point_in_map[0] - robot[0]).hypot(o.point_in_map[1] - robot[1]);
                    let s = self.noise_sigma + self.noise_per_metre * range;
                    let p = o.point_in_map.map(|v| v + s * rng.normal());
                    observations.push((
                        Observation {
                            label: o.label.clone(),
                            class: o.label.clone(),
                            score: (0.55 + 0.4 * rng.uniform()) as f32,
                            point_in_map: p,
                            sigma: Some([s; 3]),
                        },
                        Some(i),
                    ));
                }
                for _ in 0..rng.poisson(self.false_positives_per_frame) {
                    let a = 2.0 * std::f64::consts::PI * rng.uniform();
                    let r = self.sensor_range * rng.uniform().sqrt();
                    let label = labels[(rng.uniform() * labels.len() as f64) as usize].clone();
                    observations.push((
                        Observation {
                            class: label.clone(),
                            label,
                            score: (0.35 + 0.3 * rng.uniform()) as f32,
                            point_in_map: [
                                robot[0] + r * a.cos(),
                                robot[1] + r * a.sin(),
                                1.5 * rng.uniform(),
                            ],
                            sigma: Some([self.noise_sigma + self.noise_per_metre * r; 3]),
                        },
                        None,
                    ));
                }
                // Detector output order carries no identity.
                for i in (1..observations.len()).rev() {
                    let j = (rng.uniform() * (i + 1) as f64) as usize;
                    observations.swap(i, j.min(i));
                }
                Frame {
                    stamp,
                    robot,
                    observations,
                }
            })
            .collect()
    }
}

/// The tracking metrics of one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingMetrics {
    /// Frames processed.
    pub frames: usize,
    /// True objects in the scene.
    pub truth_objects: usize,
    /// True objects detected at least 3 times (the ones a tracker can confirm).
    pub truth_seen: usize,
    /// Observations (true + false).
    pub observations: usize,
    /// False-positive observations.
    pub false_observations: usize,
    /// Distinct confirmed track ids over the run.
    pub confirmed_ids: usize,
    /// Times a true object's matched track id changed.
    pub id_switches: usize,
    /// Confirmed ids matched to no true object in most frames they lived.
    pub false_tracks: usize,
    /// Confirmed tracks at the end matched to no true object.
    pub false_tracks_at_end: usize,
    /// Seen true objects with no track at the end.
    pub missed_at_end: usize,
    /// Unmatched tracks at the end within 1.5 m of a true object of their label.
    pub duplicates_at_end: usize,
    /// Position RMSE of matched tracks at the end, metres.
    pub rmse_at_end: f64,
    /// Most hypotheses alive at once.
    pub max_hypotheses: usize,
    /// Each ID switch: (frame, true object, previous id, new id).
    pub switches: Vec<(usize, usize, u32, u32)>,
}

/// Distance within which a track counts as a true object's.
pub const MATCH_DISTANCE: f64 = 1.0;

fn match_tracks(truth: &[TruthObject], tracks: &[(u32, String, [f64; 3])]) -> Vec<(usize, usize)> {
    if truth.is_empty() || tracks.is_empty() {
        return Vec::new();
    }
    let transpose = tracks.len() > truth.len();
    let (rows, cols) = if transpose {
        (truth.len(), tracks.len())
    } else {
        (tracks.len(), truth.len())
    };
    let mut cost = vec![vec![FORBIDDEN; cols + rows]; rows];
    for (r, row) in cost.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate().take(cols) {
            let (ti, tr) = if transpose { (c, r) } else { (r, c) };
            let t = &tracks[ti];
            let o = &truth[tr];
            let d = (0..2)
                .map(|k| (t.2[k] - o.point_in_map[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d <= MATCH_DISTANCE && t.1 == o.label {
                *v = d - 10.0;
            }
        }
        row[cols + r] = 0.0;
    }
    let Some((_, assign)) = complete(&cost) else {
        return Vec::new();
    };
    assign
        .into_iter()
        .enumerate()
        .filter(|&(_, c)| c < cols)
        .map(|(r, c)| if transpose { (c, r) } else { (r, c) })
        .collect()
}

/// Runs `tracker` over `frames` (with the scenario's view for miss accounting) and scores it
/// against the truth.
pub fn evaluate(
    scenario: &Scenario,
    frames: &[Frame],
    tracker: &mut Tracker,
) -> Result<TrackingMetrics, ObjectsError> {
    let mut m = TrackingMetrics {
        frames: frames.len(),
        truth_objects: scenario.objects.len(),
        ..Default::default()
    };
    let mut seen = vec![0usize; scenario.objects.len()];
    let mut last_id: Vec<Option<u32>> = vec![None; scenario.objects.len()];
    // Per track id: (frames alive, frames matched).
    let mut life: BTreeMap<u32, (usize, usize)> = BTreeMap::new();
    let mut end: Vec<(u32, String, [f64; 3])> = Vec::new();
    for (fi, f) in frames.iter().enumerate() {
        let obs: Vec<Observation> = f.observations.iter().map(|o| o.0.clone()).collect();
        m.observations += obs.len();
        for (_, t) in &f.observations {
            match t {
                Some(i) => seen[*i] += 1,
                None => m.false_observations += 1,
            }
        }
        let robot = f.robot;
        tracker.update_in_view(f.stamp, &obs, &|p| scenario.in_view(robot, p))?;
        m.max_hypotheses = m.max_hypotheses.max(tracker.hypothesis_count());
        let tracks: Vec<(u32, String, [f64; 3])> = tracker
            .tracks()
            .into_iter()
            .map(|t| (t.id, t.label, t.point_in_map))
            .collect();
        let matches = match_tracks(&scenario.objects, &tracks);
        for t in &tracks {
            life.entry(t.0).or_default().0 += 1;
        }
        for &(ti, oi) in &matches {
            let id = tracks[ti].0;
            life.entry(id).or_default().1 += 1;
            if let Some(prev) = last_id[oi]
                && prev != id
            {
                m.id_switches += 1;
                m.switches.push((fi, oi, prev, id));
            }
            last_id[oi] = Some(id);
        }
        end = tracks;
    }
    m.truth_seen = seen.iter().filter(|&&s| s >= 3).count();
    m.confirmed_ids = life.len();
    m.false_tracks = life.values().filter(|(a, h)| 2 * h < *a).count();
    let matches = match_tracks(&scenario.objects, &end);
    let matched_tracks: BTreeSet<usize> = matches.iter().map(|x| x.0).collect();
    let matched_truth: BTreeSet<usize> = matches.iter().map(|x| x.1).collect();
    m.missed_at_end = (0..scenario.objects.len())
        .filter(|i| seen[*i] >= 3 && !matched_truth.contains(i))
        .count();
    for (ti, t) in end.iter().enumerate() {
        if matched_tracks.contains(&ti) {
            continue;
        }
        let near_same = scenario.objects.iter().any(|o| {
            o.label == t.1 && (o.point_in_map[0] - t.2[0]).hypot(o.point_in_map[1] - t.2[1]) < 1.5
        });
        if near_same {
            m.duplicates_at_end += 1;
        } else {
            m.false_tracks_at_end += 1;
        }
    }
    let sq: Vec<f64> = matches
        .iter()
        .map(|&(ti, oi)| {
            (0..3)
                .map(|k| (end[ti].2[k] - scenario.objects[oi].point_in_map[k]).powi(2))
                .sum()
        })
        .collect();
    m.rmse_at_end = if sq.is_empty() {
        0.0
    } else {
        (sq.iter().sum::<f64>() / sq.len() as f64).sqrt()
    };
    Ok(m)
}
