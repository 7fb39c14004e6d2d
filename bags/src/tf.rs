//! A TF buffer: the tree of `parent_from_child` transforms from `/tf` and `/tf_static`, looked
//! up as `target_from_source` at a time with linear/slerp interpolation.

use std::collections::HashMap;

use nalgebra::{Isometry3, Quaternion as NQuat, Translation3, UnitQuaternion, Vector3 as NVec};

use crate::bag::{Bag, MessageFilter};
use crate::error::{BagError, TfError};
use crate::msgs::{TfMessage, Transform, TransformStamped};

/// Converts a message transform to a nalgebra isometry (`parent_from_child`).
pub fn to_isometry(t: &Transform) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(NQuat::new(
        t.rotation.w,
        t.rotation.x,
        t.rotation.y,
        t.rotation.z,
    ));
    Isometry3::from_parts(
        Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        q,
    )
}

/// Converts a message pose to a nalgebra isometry (`frame_from_body`, e.g. an odometry pose
/// is `odom_from_base_link`).
pub fn pose_to_isometry(p: &crate::msgs::Pose) -> Isometry3<f64> {
    to_isometry(&Transform {
        translation: p.position,
        rotation: p.orientation,
    })
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    is_static: bool,
    /// `(stamp ns, parent_from_child)`, sorted by stamp.
    samples: Vec<(u64, Isometry3<f64>)>,
}

/// Static and dynamic transforms by child frame.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    edges: HashMap<String, Edge>,
    max_extrapolation_ns: u64,
}

impl Default for TfBuffer {
    fn default() -> Self {
        Self::new(100_000_000)
    }
}

fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, 1e-9)
        .unwrap_or(if s < 0.5 { a.rotation } else { b.rotation });
    Isometry3::from_parts(Translation3::from(t), r)
}

impl TfBuffer {
    /// An empty buffer that allows lookups up to `max_extrapolation_ns` outside the data.
    pub fn new(max_extrapolation_ns: u64) -> Self {
        TfBuffer {
            edges: HashMap::new(),
            max_extrapolation_ns,
        }
    }

    /// Builds a buffer from every `tf2_msgs/msg/TFMessage` topic of `bag` (topics whose name
    /// ends in `tf_static` are static).
    pub fn from_bag(bag: &Bag) -> Result<Self, BagError> {
        let mut buf = TfBuffer::default();
        let topics: Vec<String> = bag
            .topics()
            .iter()
            .filter(|t| crate::schema::canonical_type(&t.type_name, "") == "tf2_msgs/msg/TFMessage")
            .map(|t| t.name.clone())
            .collect();
        for m in bag.messages(&MessageFilter::all().topics(topics)) {
            let msg: TfMessage = m.decode_as()?;
            let is_static = m.topic.name.ends_with("tf_static");
            for t in &msg.transforms {
                buf.add(t, is_static);
            }
        }
        Ok(buf)
    }

    /// Adds one transform (`header.frame_id` = parent, `child_frame_id` = child).
    pub fn add(&mut self, t: &TransformStamped, is_static: bool) {
        let parent = t.header.frame_id.trim_start_matches('/').to_string();
        let child = t.child_frame_id.trim_start_matches('/').to_string();
        let iso = to_isometry(&t.transform);
        let stamp = t.header.stamp.nanos();
        let e = self.edges.entry(child).or_insert_with(|| Edge {
            parent: parent.clone(),
            is_static,
            samples: Vec::new(),
        });
        if e.parent != parent || e.is_static != is_static {
            // Re-parented (or changed static/dynamic): the newest definition wins.
            *e = Edge {
                parent,
                is_static,
                samples: Vec::new(),
            };
        }
        if is_static {
            e.samples = vec![(stamp, iso)];
            return;
        }
        let i = e.samples.partition_point(|s| s.0 <= stamp);
        if i > 0 && e.samples[i - 1].0 == stamp {
            e.samples[i - 1].1 = iso;
        } else {
            e.samples.insert(i, (stamp, iso));
        }
    }

    /// Every frame named by a transform.
    pub fn frames(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .edges
            .keys()
            .cloned()
            .chain(self.edges.values().map(|e| e.parent.clone()))
            .collect();
        f.sort();
        f.dedup();
        f
    }

    fn known(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    fn edge_at(&self, child: &str, e: &Edge, time: u64) -> Result<Isometry3<f64>, TfError> {
        let s = &e.samples;
        if e.is_static || s.len() == 1 && time == 0 {
            return Ok(s[0].1);
        }
        if time == 0 {
            return Ok(s[s.len() - 1].1); // time 0 means "latest", as in tf2
        }
        let (first, last) = (s[0].0, s[s.len() - 1].0);
        let outside = if time < first {
            first - time
        } else {
            time.saturating_sub(last)
        };
        if outside > 0 {
            if outside > self.max_extrapolation_ns {
                return Err(TfError::Extrapolation {
                    parent: e.parent.clone(),
                    child: child.to_string(),
                    time,
                    first,
                    last,
                    by_ns: outside,
                    limit_ns: self.max_extrapolation_ns,
                });
            }
            return Ok(if time < first {
                s[0].1
            } else {
                s[s.len() - 1].1
            });
        }
        let i = s.partition_point(|x| x.0 <= time);
        let (a, b) = (&s[i - 1], s.get(i).unwrap_or(&s[i - 1]));
        if b.0 == a.0 {
            return Ok(a.1);
        }
        Ok(interpolate(
            &a.1,
            &b.1,
            (time - a.0) as f64 / (b.0 - a.0) as f64,
        ))
    }

    /// `frame` and its ancestors up to its root (a loop in the data stops the walk).
    fn ancestors(&self, frame: &str) -> Vec<String> {
        let mut frames = vec![frame.to_string()];
        while let Some(e) = self.edges.get(frames.last().expect("not empty")) {
            if frames.contains(&e.parent) {
                break;
            }
            frames.push(e.parent.clone());
        }
        frames
    }

    /// Chain from `frame` to its root: `(frame, root_from_frame)` per ancestor.
    fn chain(&self, frame: &str, time: u64) -> Result<Vec<(String, Isometry3<f64>)>, TfError> {
        let frames = self.ancestors(frame);
        let mut out = vec![(frame.to_string(), Isometry3::identity())];
        let mut acc = Isometry3::identity(); // ancestor_from_frame
        for pair in frames.windows(2) {
            let e = &self.edges[&pair[0]];
            acc = self.edge_at(&pair[0], e, time)? * acc;
            out.push((pair[1].clone(), acc));
        }
        Ok(out)
    }

    /// `target_from_source` at `time_ns` (0 = latest), interpolating each dynamic edge.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        time_ns: u64,
    ) -> Result<Isometry3<f64>, TfError> {
        let (target, source) = (
            target.trim_start_matches('/'),
            source.trim_start_matches('/'),
        );
        for f in [target, source] {
            if !self.known(f) {
                return Err(TfError::UnknownFrame {
                    frame: f.to_string(),
                    known: self.frames().join(", "),
                });
            }
        }
        if target == source {
            return Ok(Isometry3::identity());
        }
        let sc = self.chain(source, time_ns)?;
        let tc = self.chain(target, time_ns)?;
        for (f, anc_from_source) in &sc {
            if let Some((_, anc_from_target)) = tc.iter().find(|(g, _)| g == f) {
                return Ok(anc_from_target.inverse() * anc_from_source);
            }
        }
        Err(TfError::NotConnected {
            target: target.to_string(),
            source_frame: source.to_string(),
        })
    }

    /// The newest time a lookup between `target` and `source` interpolates at, without
    /// holding the newest sample of an edge past its stamp: the oldest of the newest samples
    /// of the dynamic edges between the two frames (below their common ancestor). `u64::MAX`
    /// when every such edge is static; `None` when a frame is unknown or they are not
    /// connected.
    pub fn newest_common_ns(&self, target: &str, source: &str) -> Option<u64> {
        let (target, source) = (
            target.trim_start_matches('/'),
            source.trim_start_matches('/'),
        );
        if !(self.known(target) && self.known(source)) {
            return None;
        }
        let (ts, ss) = (self.ancestors(target), self.ancestors(source));
        let common = ss.iter().find(|f| ts.contains(f))?;
        let newest = [&ts, &ss]
            .into_iter()
            .flat_map(|chain| chain.iter().take_while(|f| *f != common))
            .filter_map(|f| self.edges.get(f))
            .filter(|e| !e.is_static)
            .filter_map(|e| e.samples.last().map(|s| s.0))
            .min();
        Some(newest.unwrap_or(u64::MAX))
    }

    /// Transforms a point given in `source` into `target` at `time_ns`.
    pub fn transform_point(
        &self,
        target: &str,
        source: &str,
        time_ns: u64,
        p: [f64; 3],
    ) -> Result<[f64; 3], TfError> {
        let q = self.lookup(target, source, time_ns)?
            * nalgebra::Point3::from(NVec::new(p[0], p[1], p[2]));
        Ok([q.x, q.y, q.z])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Quaternion, Time, Vector3};

    fn ts(parent: &str, child: &str, t: u64, x: f64, yaw: f64) -> TransformStamped {
        let (s, c) = (yaw / 2.0).sin_cos();
        TransformStamped {
            header: Header {
                stamp: Time::from_nanos(t),
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x, y: 0.0, z: 0.0 },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: s,
                    w: c,
                },
            },
        }
    }

    #[test]
    fn interpolates_and_chains() {
        let mut b = TfBuffer::new(10);
        b.add(&ts("odom", "base_link", 1_000, 0.0, 0.0), false);
        b.add(
            &ts("odom", "base_link", 2_000, 2.0, std::f64::consts::FRAC_PI_2),
            false,
        );
        b.add(&ts("base_link", "laser", 0, 0.5, 0.0), true);
        let odom_from_laser = b.lookup("odom", "laser", 1_500).unwrap();
        let yaw = odom_from_laser.rotation.euler_angles().2;
        assert!((yaw - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        let expect_x = 1.0 + 0.5 * yaw.cos();
        assert!((odom_from_laser.translation.x - expect_x).abs() < 1e-9);
        let inv = b.lookup("laser", "odom", 1_500).unwrap();
        assert!(((inv * odom_from_laser).translation.vector.norm()) < 1e-12);
        assert!(matches!(
            b.lookup("odom", "laser", 5_000),
            Err(TfError::Extrapolation { .. })
        ));
        assert!(b.lookup("odom", "laser", 2_005).is_ok());
        assert!(matches!(
            b.lookup("map", "laser", 1_500),
            Err(TfError::UnknownFrame { .. })
        ));
    }

    #[test]
    fn the_newest_common_time_is_the_oldest_newest_dynamic_sample() {
        let mut b = TfBuffer::new(10);
        b.add(&ts("base_link", "laser", 0, 0.5, 0.0), true);
        assert_eq!(b.newest_common_ns("base_link", "laser"), Some(u64::MAX));
        b.add(&ts("odom", "base_link", 1_000, 0.0, 0.0), false);
        b.add(&ts("odom", "base_link", 2_000, 1.0, 0.0), false);
        assert_eq!(b.newest_common_ns("odom", "laser"), Some(2_000));
        assert_eq!(b.newest_common_ns("/laser", "odom"), Some(2_000));
        b.add(&ts("map", "odom", 1_500, 0.0, 0.0), false);
        assert_eq!(b.newest_common_ns("map", "laser"), Some(1_500));
        assert_eq!(b.newest_common_ns("odom", "laser"), Some(2_000));
        assert_eq!(b.newest_common_ns("odom", "camera"), None);
    }
}
