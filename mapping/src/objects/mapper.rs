//! Confirmed tracks → object nodes of the semantic map, published as minimal delta batches.
//!
//! Each confirmed track gets a stable name `{prefix}_{label}_{n}` (`discovered_person_0`;
//! `n` counts per label and skips names the map already has) and is connected to the
//! nearest region within `max_connection_distance` that is in line of sight. Line of sight
//! is a [`LineOfSight`] query so the UGV occupancy grid can plug in; the default
//! [`AlwaysClear`] is a straight line through nothing. Each update emits only what changed
//! beyond the thresholds: new nodes and connections, removed nodes (tracks deleted or merged),
//! position/confidence/label/description/last-seen updates, and a reconnection when a nearer
//! visible region appears (by more than `reconnect_hysteresis`) or the old one disappears.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::ObjectsError;
use super::tracker::TrackView;
use semantic_map::delta::{Connection, DeltaBatch, DeltaOp, NodeUpdate};
use semantic_map::map::SemanticMap;
use semantic_map::node::{Node, NodeKind, Position, validate_name};

/// A free-space query: is the straight segment from an object to a region unobstructed?
pub trait LineOfSight {
    /// `true` when nothing blocks the segment `object → region` (map-frame x, y, metres).
    fn clear(&self, object: [f64; 2], region: [f64; 2]) -> bool;
}

/// Line of sight against nothing: every segment is clear.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AlwaysClear;

impl LineOfSight for AlwaysClear {
    fn clear(&self, _object: [f64; 2], _region: [f64; 2]) -> bool {
        true
    }
}

impl<F: Fn([f64; 2], [f64; 2]) -> bool> LineOfSight for F {
    fn clear(&self, object: [f64; 2], region: [f64; 2]) -> bool {
        self(object, region)
    }
}

/// Line of sight from a point-occupancy lookup (e.g. the UGV grid:
/// `|x, y| grid.state_at(x, y) == CellState::Occupied`), sampled every `step` metres. The
/// first `object_radius` metres from the object are skipped: the object itself shows up as
/// occupied cells.
#[derive(Debug, Clone, Copy)]
pub struct OccupancyLineOfSight<F> {
    /// `true` where the map frame point (x, y) is an obstacle.
    pub occupied: F,
    /// Sampling step, metres (use at most the grid cell size).
    pub step: f64,
    /// Length skipped at the object end, metres.
    pub object_radius: f64,
}

impl<F: Fn(f64, f64) -> bool> OccupancyLineOfSight<F> {
    /// A query sampling every `step` metres, skipping 0.5 m at the object.
    pub fn new(occupied: F, step: f64) -> Self {
        OccupancyLineOfSight {
            occupied,
            step,
            object_radius: 0.5,
        }
    }
}

impl<F: Fn(f64, f64) -> bool> LineOfSight for OccupancyLineOfSight<F> {
    fn clear(&self, object: [f64; 2], region: [f64; 2]) -> bool {
        let (dx, dy) = (region[0] - object[0], region[1] - object[1]);
        let len = (dx * dx + dy * dy).sqrt();
        if !len.is_finite() {
            return false;
        }
        let step = if self.step.is_finite() && self.step > 0.0 {
            self.step
        } else {
            0.1
        };
        let n = (len / step).ceil() as usize;
        (0..=n).all(|i| {
            let s = (i as f64 * step).min(len);
            s < self.object_radius || {
                let f = if len > 0.0 { s / len } else { 0.0 };
                !(self.occupied)(object[0] + f * dx, object[1] + f * dy)
            }
        })
    }
}

/// Object-mapper parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapperConfig {
    /// Name prefix (default `discovered`).
    pub name_prefix: String,
    /// Farthest region an object may connect to, metres (default 15).
    pub max_connection_distance: f64,
    /// A new region must be nearer by this much to take over the connection (default 0.5 m).
    pub reconnect_hysteresis: f64,
    /// Smallest position change published, metres (default 0.1).
    pub min_move: f64,
    /// Smallest confidence change published (default 0.05).
    pub min_confidence_change: f64,
    /// `last_seen` alone is refreshed at most this often, seconds (default 10).
    pub refresh_interval: f64,
    /// Tracks below this confidence are not added (default 0).
    pub min_confidence: f64,
}

impl Default for MapperConfig {
    fn default() -> Self {
        MapperConfig {
            name_prefix: "discovered".into(),
            max_connection_distance: 15.0,
            reconnect_hysteresis: 0.5,
            min_move: 0.1,
            min_confidence_change: 0.05,
            refresh_interval: 10.0,
            min_confidence: 0.0,
        }
    }
}

impl MapperConfig {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), ObjectsError> {
        let fields = [
            ("max_connection_distance", self.max_connection_distance),
            ("reconnect_hysteresis", self.reconnect_hysteresis),
            ("min_move", self.min_move),
            ("min_confidence_change", self.min_confidence_change),
            ("refresh_interval", self.refresh_interval),
            ("min_confidence", self.min_confidence),
        ];
        for (field, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ObjectsError::InvalidConfig {
                    field,
                    reason: format!("{v} must be a finite number ≥ 0"),
                });
            }
        }
        let probe = format!("{}_x_0", self.name_prefix);
        if self.name_prefix.is_empty() || validate_name(&probe).is_err() {
            return Err(ObjectsError::InvalidConfig {
                field: "name_prefix",
                reason: format!(
                    "{:?} does not make valid node names (no spaces, quotes, commas or brackets)",
                    self.name_prefix
                ),
            });
        }
        Ok(())
    }
}

/// Counts of what the mapper published.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MapperStats {
    /// Batches emitted.
    pub batches: u64,
    /// Object nodes added.
    pub added: u64,
    /// Node updates sent.
    pub updated: u64,
    /// Object nodes removed.
    pub removed: u64,
    /// Connections added (first connections and reconnections).
    pub connected: u64,
}

#[derive(Debug, Clone)]
struct Published {
    node: Node,
    region: Option<String>,
}

/// Turns confirmed tracks into object nodes and delta batches for one robot.
#[derive(Debug, Clone)]
pub struct ObjectMapper {
    robot: String,
    seq: u64,
    config: MapperConfig,
    published: BTreeMap<u32, Published>,
    counters: BTreeMap<String, u32>,
    forgotten: BTreeSet<u32>,
    descriptions: BTreeMap<u32, String>,
    stats: MapperStats,
}

/// The label part of a node name: lower case, spaces and dashes to `_`, other characters that
/// names may not hold dropped (`"Traffic cone"` → `traffic_cone`).
pub fn name_slug(label: &str) -> String {
    let mut s = String::new();
    for c in label.trim().chars().flat_map(char::to_lowercase) {
        let c = if c.is_whitespace() || c == '-' {
            '_'
        } else {
            c
        };
        if c.is_control() || "'\",()[]{}".contains(c) || (c == '_' && s.ends_with('_')) {
            continue;
        }
        s.push(c);
    }
    let s = s.trim_matches('_').to_string();
    if s.is_empty() { "object".into() } else { s }
}

impl ObjectMapper {
    /// A mapper publishing as `robot`, sequence numbers from `first_seq`.
    pub fn new(robot: &str, first_seq: u64, config: MapperConfig) -> Result<Self, ObjectsError> {
        validate_name(robot).map_err(|e| ObjectsError::Mapper(format!("robot name: {e}")))?;
        config.validate()?;
        Ok(ObjectMapper {
            robot: robot.to_string(),
            seq: first_seq,
            config,
            published: BTreeMap::new(),
            counters: BTreeMap::new(),
            forgotten: BTreeSet::new(),
            descriptions: BTreeMap::new(),
            stats: MapperStats::default(),
        })
    }

    /// What was published so far.
    pub fn stats(&self) -> &MapperStats {
        &self.stats
    }

    /// The node name of a track, once published.
    pub fn name_of(&self, track_id: u32) -> Option<&str> {
        self.published.get(&track_id).map(|p| p.node.name.as_str())
    }

    /// The region a published object is connected to.
    pub fn region_of(&self, track_id: u32) -> Option<&str> {
        self.published.get(&track_id)?.region.as_deref()
    }

    /// Names of published objects with no region in line of sight yet.
    pub fn unconnected(&self) -> Vec<&str> {
        self.published
            .values()
            .filter(|p| p.region.is_none())
            .map(|p| p.node.name.as_str())
            .collect()
    }

    /// Sets a track's description (e.g. a VLM caption); sent with the next batch.
    pub fn describe(&mut self, track_id: u32, text: &str) -> Result<(), ObjectsError> {
        let t = text.trim();
        if t.is_empty() {
            return Err(ObjectsError::Mapper(format!(
                "description of track {track_id} is empty"
            )));
        }
        self.descriptions.insert(track_id, t.to_string());
        Ok(())
    }

    fn new_name(&mut self, label: &str, map: &SemanticMap) -> Result<String, ObjectsError> {
        let slug = name_slug(label);
        let n = self.counters.entry(slug.clone()).or_insert(0);
        loop {
            let name = format!("{}_{}_{}", self.config.name_prefix, slug, *n);
            *n += 1;
            let mine = self.published.values().any(|p| p.node.name == name);
            if !mine && !map.contains(&name) {
                validate_name(&name).map_err(|e| {
                    ObjectsError::Mapper(format!("label {label:?} gives no valid name: {e}"))
                })?;
                return Ok(name);
            }
        }
    }

    fn pick_region(
        &self,
        map: &SemanticMap,
        at: [f64; 2],
        current: Option<&str>,
        los: &dyn LineOfSight,
    ) -> Option<String> {
        let candidates = map.regions_within(at[0], at[1], self.config.max_connection_distance);
        let best = candidates
            .iter()
            .find(|(r, _)| los.clear(at, [r.position.x, r.position.y]));
        let current = current.and_then(|c| {
            let node = map.node(c).filter(|n| n.kind == NodeKind::Region)?;
            let d = node.position.distance_xy(&Position::xy(at[0], at[1]));
            (d <= self.config.max_connection_distance
                && los.clear(at, [node.position.x, node.position.y]))
            .then_some((c, d))
        });
        match (best, current) {
            (Some((b, bd)), Some((c, cd))) => {
                if *bd < cd - self.config.reconnect_hysteresis {
                    Some(b.name.clone())
                } else {
                    Some(c.to_string())
                }
            }
            (Some((b, _)), None) => Some(b.name.clone()),
            (None, Some((c, _))) => Some(c.to_string()),
            (None, None) => None,
        }
    }

    /// One step: `tracks` are the tracker's confirmed tracks now; `map` is the map these
    /// batches are applied to (regions from the region mapper or the prior, and what this
    /// mapper published). Returns the batch to publish, or `None` when nothing changed. The
    /// mapper assumes every batch it returns is applied. A published object that someone
    /// else removed from `map` is not re-added.
    pub fn update(
        &mut self,
        map: &SemanticMap,
        tracks: &[TrackView],
        stamp: f64,
        los: &dyn LineOfSight,
    ) -> Result<Option<DeltaBatch>, ObjectsError> {
        check_tracks(tracks, stamp)?;
        let mut changes = Changes::default();
        let mut next = self.published.clone();
        self.drop_gone(map, tracks, &mut next, &mut changes);
        let mut sorted: Vec<&TrackView> = tracks.iter().collect();
        sorted.sort_by_key(|t| t.id);
        for t in sorted {
            if self.forgotten.contains(&t.id) {
                continue;
            }
            let description = self.descriptions.remove(&t.id);
            match next.get_mut(&t.id) {
                None => {
                    if let Some(p) = self.publish_new(map, t, description, los, &mut changes)? {
                        next.insert(t.id, p);
                    }
                }
                Some(p) => {
                    let at = [t.point_in_map[0], t.point_in_map[1]];
                    if let Some(u) = self.follow_track(p, t, description) {
                        changes.updates.push(u);
                    }
                    self.keep_connected(map, p, at, los, &mut changes);
                }
            }
        }
        self.published = next;
        Ok(self.batch_of(changes, stamp))
    }

    /// Published objects whose track ended are removed (when the map still has them); those
    /// someone else removed from the map are forgotten (never added again).
    fn drop_gone(
        &mut self,
        map: &SemanticMap,
        tracks: &[TrackView],
        next: &mut BTreeMap<u32, Published>,
        changes: &mut Changes,
    ) {
        let live: BTreeSet<u32> = tracks.iter().map(|t| t.id).collect();
        for (id, p) in &self.published {
            if !live.contains(id) {
                if map.contains(&p.node.name) {
                    changes.removed.push(p.node.name.clone());
                }
                next.remove(id);
            } else if !map.contains(&p.node.name) {
                // Removed by someone else: respect that.
                self.forgotten.insert(*id);
                next.remove(id);
            }
        }
    }

    /// A track not published yet becomes an object node once it is confident enough
    /// (connected to the region that sees it); below that its description waits.
    fn publish_new(
        &mut self,
        map: &SemanticMap,
        t: &TrackView,
        description: Option<String>,
        los: &dyn LineOfSight,
        changes: &mut Changes,
    ) -> Result<Option<Published>, ObjectsError> {
        let confidence = t.confidence.clamp(0.0, 1.0);
        if confidence < self.config.min_confidence {
            if let Some(d) = description {
                self.descriptions.insert(t.id, d);
            }
            return Ok(None);
        }
        let at = [t.point_in_map[0], t.point_in_map[1]];
        let name = self.new_name(&t.label, map)?;
        let mut node = Node::new(
            name.clone(),
            NodeKind::Object,
            Position {
                x: at[0],
                y: at[1],
                z: Some(t.point_in_map[2]),
            },
        );
        node.label = t.label.clone();
        node.description = description;
        node.robot = Some(self.robot.clone());
        node.first_seen = Some(t.first_seen.min(t.last_seen));
        node.last_seen = Some(t.last_seen);
        node.confidence = Some(confidence);
        node.attributes
            .insert("class".into(), serde_json::Value::from(t.class.clone()));
        node.validate()
            .map_err(|e| ObjectsError::Mapper(format!("track {}: {e}", t.id)))?;
        let region = self.pick_region(map, at, None, los);
        if let Some(r) = &region {
            changes.connect.push(Connection::new(name, r.clone()));
        }
        changes.added.push(node.clone());
        Ok(Some(Published { node, region }))
    }

    /// What changed of a published object since it was last published (position beyond
    /// `min_move`, label, confidence beyond `min_confidence_change`, description, and the
    /// last sighting when something else changed or `refresh_interval` passed), applied to
    /// `p`; `None` when nothing did.
    fn follow_track(
        &self,
        p: &mut Published,
        t: &TrackView,
        description: Option<String>,
    ) -> Option<NodeUpdate> {
        let confidence = t.confidence.clamp(0.0, 1.0);
        let mut u = NodeUpdate {
            name: p.node.name.clone(),
            ..NodeUpdate::default()
        };
        let mut changed = false;
        let old = p.node.position;
        let dz = old.z.map_or(0.0, |z| z - t.point_in_map[2]);
        let (x, y) = (t.point_in_map[0], t.point_in_map[1]);
        let moved = ((old.x - x).powi(2) + (old.y - y).powi(2) + dz * dz).sqrt();
        if moved >= self.config.min_move.max(1e-12) {
            let pos = Position {
                x,
                y,
                z: Some(t.point_in_map[2]),
            };
            u.position = Some(pos);
            p.node.position = pos;
            changed = true;
        }
        if p.node.label != t.label {
            u.label = Some(t.label.clone());
            p.node.label = t.label.clone();
            changed = true;
        }
        let old_c = p.node.confidence.unwrap_or(0.0);
        if (old_c - confidence).abs() >= self.config.min_confidence_change.max(1e-12) {
            u.confidence = Some(confidence);
            p.node.confidence = Some(confidence);
            changed = true;
        }
        if let Some(d) = description
            && p.node.description.as_deref() != Some(d.as_str())
        {
            u.description = Some(d.clone());
            p.node.description = Some(d);
            changed = true;
        }
        let last = p.node.last_seen.unwrap_or(f64::NEG_INFINITY);
        if t.last_seen > last && (changed || t.last_seen - last >= self.config.refresh_interval) {
            u.last_seen = Some(t.last_seen);
            p.node.last_seen = Some(t.last_seen);
            changed = true;
        }
        changed.then_some(u)
    }

    /// Keeps a published object's connection valid and to the nearest visible region.
    fn keep_connected(
        &self,
        map: &SemanticMap,
        p: &mut Published,
        at: [f64; 2],
        los: &dyn LineOfSight,
        changes: &mut Changes,
    ) {
        let name = p.node.name.clone();
        let current = p
            .region
            .clone()
            .filter(|r| map.contains(r) && map.edge(&name, r).is_some());
        let region = self.pick_region(map, at, current.as_deref(), los);
        if region != current {
            if let Some(old) = &current {
                changes.disconnect.push((name.clone(), old.clone()));
            }
            if let Some(r) = &region {
                changes.connect.push(Connection::new(name, r.clone()));
            }
        }
        p.region = region;
    }

    /// The step's changes as one batch (removals, additions, updates, then connections),
    /// counted; `None` when there are none.
    fn batch_of(&mut self, c: Changes, stamp: f64) -> Option<DeltaBatch> {
        let mut batch = DeltaBatch::new(self.robot.clone(), self.seq, stamp);
        self.stats.added += c.added.len() as u64;
        self.stats.removed += c.removed.len() as u64;
        self.stats.updated += c.updates.len() as u64;
        self.stats.connected += c.connect.len() as u64;
        if !c.removed.is_empty() {
            batch.ops.push(DeltaOp::RemoveNodes(c.removed));
        }
        if !c.added.is_empty() {
            batch.ops.push(DeltaOp::AddNodes(c.added));
        }
        if !c.updates.is_empty() {
            batch.ops.push(DeltaOp::UpdateNodeAttributes(c.updates));
        }
        if !c.disconnect.is_empty() {
            batch.ops.push(DeltaOp::RemoveConnections(c.disconnect));
        }
        if !c.connect.is_empty() {
            batch.ops.push(DeltaOp::AddConnections(c.connect));
        }
        if batch.ops.is_empty() {
            return None;
        }
        self.seq += 1;
        self.stats.batches += 1;
        Some(batch)
    }
}

/// What one mapper step changes in the map.
#[derive(Default)]
struct Changes {
    removed: Vec<String>,
    added: Vec<Node>,
    updates: Vec<NodeUpdate>,
    disconnect: Vec<(String, String)>,
    connect: Vec<Connection>,
}

/// Every track's position finite and its id given once; the stamp finite.
fn check_tracks(tracks: &[TrackView], stamp: f64) -> Result<(), ObjectsError> {
    if !stamp.is_finite() {
        return Err(ObjectsError::Mapper(format!("stamp {stamp} is not finite")));
    }
    for (i, t) in tracks.iter().enumerate() {
        if t.point_in_map.iter().any(|v| !v.is_finite()) {
            return Err(ObjectsError::Mapper(format!(
                "tracks[{i}] (id {}): position {:?} is not finite",
                t.id, t.point_in_map
            )));
        }
        if tracks[..i].iter().any(|o| o.id == t.id) {
            return Err(ObjectsError::Mapper(format!(
                "tracks[{i}]: id {} given twice",
                t.id
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_make_valid_names() {
        assert_eq!(name_slug("person"), "person");
        assert_eq!(name_slug(" Traffic  cone "), "traffic_cone");
        assert_eq!(name_slug("fire-hydrant (red)"), "fire_hydrant_red");
        assert_eq!(name_slug("\"\""), "object");
    }

    #[test]
    fn occupancy_line_of_sight_skips_the_object() {
        // A wall at x in [2, 2.2]; the object itself occupies a disc of 0.3 m at the origin.
        let occ = |x: f64, y: f64| (2.0..=2.2).contains(&x) || x * x + y * y < 0.09;
        let los = OccupancyLineOfSight::new(occ, 0.05);
        assert!(!los.clear([0.0, 0.0], [5.0, 0.0]));
        assert!(los.clear([0.0, 0.0], [1.5, 1.0]));
        assert!(los.clear([0.0, 0.0], [-4.0, 0.0]));
    }
}
