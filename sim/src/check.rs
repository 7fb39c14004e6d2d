//! Checks a map built from a recorded bag against the world's ground truth: where its region
//! nodes lie (ground the platform can drive, ground no platform can, buildings, water,
//! objects) and how well they cover the driven route.

use std::collections::BTreeMap;
use std::path::Path;

use bags::{Bag, PoseStamped};
use semantic_map::SemanticMap;
use serde::Serialize;

use crate::error::SimError;
use crate::geom::{self, P2};
use crate::platform::Profile;
use crate::world::WorldSpec;

/// A region node that is not where it should be.
#[derive(Debug, Clone, Serialize)]
pub struct Violation {
    /// Node name.
    pub name: String,
    /// Position, metres.
    pub position: [f64; 2],
    /// What is there (`building "office_a"`, `rough terrain`, `object "car_1"`, `outside`).
    pub what: String,
}

/// The result of [`check_map`].
#[derive(Debug, Clone, Serialize)]
pub struct MapCheck {
    /// Region nodes checked.
    pub regions: usize,
    /// Region nodes per terrain class under them (`outside` beyond the bounds).
    pub by_terrain: BTreeMap<String, usize>,
    /// Regions on building, water, an object footprint or outside the world: never
    /// traversable.
    pub off_ground: Vec<Violation>,
    /// Regions on ground the platform cannot drive (rough terrain for a Jackal).
    pub off_platform: Vec<Violation>,
    /// Trajectory samples (every 0.5 m driven).
    pub route_samples: usize,
    /// Samples with a region node within `radius`.
    pub route_covered: usize,
    /// `route_covered / route_samples`.
    pub coverage: f64,
    /// Largest distance from a route sample to its nearest region, metres.
    pub worst_gap: f64,
    /// Coverage radius used, metres.
    pub radius: f64,
    /// Metres driven.
    pub route_length: f64,
}

/// The true trajectory (`/ground_truth/pose`, or `/<robot>/ground_truth/pose`) of a bag.
pub fn truth_trajectory(bag_path: &Path) -> Result<Vec<P2>, SimError> {
    let bag = Bag::open(bag_path)?;
    let topic = bag
        .topics()
        .iter()
        .find(|t| t.name.ends_with("ground_truth/pose"))
        .map(|t| t.name.clone())
        .ok_or_else(|| {
            SimError::Truth(format!(
                "{}: no ground_truth/pose topic",
                bag_path.display()
            ))
        })?;
    let msgs: Vec<(u64, PoseStamped)> = bag.read_all(&topic)?;
    Ok(msgs
        .iter()
        .map(|(_, o)| [o.pose.position.x, o.pose.position.y])
        .collect())
}

/// Checks `map`'s region nodes against `world` for `profile`, and their coverage of
/// `trajectory` (every sample should have a region within `radius`).
pub fn check_map(
    world: &WorldSpec,
    map: &SemanticMap,
    profile: &Profile,
    trajectory: &[P2],
    radius: f64,
) -> MapCheck {
    let mut off_ground = Vec::new();
    let mut off_platform = Vec::new();
    let regions: Vec<(&str, P2)> = map
        .regions()
        .map(|n| (n.name.as_str(), [n.position.x, n.position.y]))
        .collect();
    let mut by_terrain: BTreeMap<String, usize> = BTreeMap::new();
    for &(name, p) in &regions {
        let class = world
            .terrain_at(p[0], p[1])
            .map_or("outside", |c| c.as_str());
        *by_terrain.entry(class.to_string()).or_default() += 1;
        let v = |what: String| Violation {
            name: name.to_string(),
            position: p,
            what,
        };
        match world.terrain_at(p[0], p[1]) {
            None => off_ground.push(v("outside the world".into())),
            Some(c) if !c.is_ground() => off_ground.push(v(match world.area_at(p[0], p[1]) {
                Some(a) => format!("{c} \"{}\"", a.name),
                None => c.to_string(),
            })),
            Some(c) => {
                if let Some(o) = world
                    .objects
                    .iter()
                    .find(|o| geom::point_in_polygon(p, &o.corners))
                {
                    off_ground.push(v(format!("object \"{}\"", o.name)));
                } else if !profile.traversable(c) {
                    off_platform.push(v(format!("{c} terrain")));
                }
            }
        }
    }
    // Resample the route every 0.5 m.
    let mut samples: Vec<P2> = Vec::new();
    let mut length = 0.0;
    for (i, p) in trajectory.iter().enumerate() {
        if i > 0 {
            length += (p[0] - trajectory[i - 1][0]).hypot(p[1] - trajectory[i - 1][1]);
        }
        if samples
            .last()
            .is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= 0.5)
        {
            samples.push(*p);
        }
    }
    let mut covered = 0;
    let mut worst: f64 = 0.0;
    for s in &samples {
        let d = regions
            .iter()
            .map(|(_, q)| (q[0] - s[0]).hypot(q[1] - s[1]))
            .fold(f64::INFINITY, f64::min);
        if d <= radius {
            covered += 1;
        }
        worst = worst.max(d);
    }
    MapCheck {
        regions: regions.len(),
        by_terrain,
        off_ground,
        off_platform,
        route_samples: samples.len(),
        route_covered: covered,
        coverage: if samples.is_empty() {
            0.0
        } else {
            covered as f64 / samples.len() as f64
        },
        worst_gap: worst,
        radius,
        route_length: length,
    }
}
