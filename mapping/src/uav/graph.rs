//! The UAV's road graph in ENU (plain data) and its conversion to the semantic map.

use std::collections::BTreeSet;

use serde_json::json;

use semantic_map::delta::{Connection, DeltaBatch, DeltaOp};
use semantic_map::map::SemanticMap;
use semantic_map::node::{Node, NodeKind, Position};

use super::{Result, UavError};

/// What a road node stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoadNodeKind {
    /// A point on a road (the paper's node, or a skeleton vertex between junctions).
    Road,
    /// A junction of three or more road segments.
    Junction,
    /// The end of a road segment (dead end, or where the road leaves the image).
    End,
}

/// A region node on a road.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadNode {
    /// ENU position, metres.
    pub xy: [f64; 2],
    /// What it stands for.
    pub kind: RoadNodeKind,
    /// How many image observations were merged into it.
    pub observations: u32,
    /// Index of the footprint that first saw it.
    pub first_footprint: usize,
}

/// An object placed near the road.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectNode {
    /// Class label (`car`, `building`).
    pub label: String,
    /// ENU position, metres (the object-mask point closest to the road).
    pub xy: [f64; 2],
    /// The road node it is connected to.
    pub region: usize,
    /// Mask area, square metres.
    pub area_m2: f64,
}

/// A road graph: region nodes on roads, road edges (node index pairs, smaller first) and
/// objects.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoadGraph {
    /// Region nodes; the index is the node's id (`road_{index}`).
    pub nodes: Vec<RoadNode>,
    /// Undirected edges `(a, b)` with `a < b`.
    pub edges: BTreeSet<(usize, usize)>,
    /// Objects.
    pub objects: Vec<ObjectNode>,
}

impl RoadGraph {
    /// Adds an edge between two distinct nodes (no-op for a self-loop or an existing edge).
    pub fn connect(&mut self, a: usize, b: usize) -> bool {
        if a == b {
            return false;
        }
        self.edges.insert((a.min(b), a.max(b)))
    }

    /// Index of the node closest to `p` and its distance, if any.
    pub fn closest_node(&self, p: [f64; 2]) -> Option<(usize, f64)> {
        self.nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (i, dist(n.xy, p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Edges as ENU segments.
    pub fn segments(&self) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        self.edges
            .iter()
            .map(|&(a, b)| (self.nodes[a].xy, self.nodes[b].xy))
    }

    /// Number of edges at each node.
    pub fn degrees(&self) -> Vec<usize> {
        let mut d = vec![0; self.nodes.len()];
        for &(a, b) in &self.edges {
            d[a] += 1;
            d[b] += 1;
        }
        d
    }

    /// The node name used in the semantic map.
    pub fn node_name(index: usize) -> String {
        format!("road_{index}")
    }

    /// The graph as a semantic map: region nodes `road_{i}` (label `road`, description
    /// `from_uav`, attribute `road_kind`), region–region edges, and object nodes
    /// `{label}_{k}` joined to their region. `robot` and `stamp` mark the observer.
    pub fn to_semantic_map(&self, robot: &str, stamp: f64) -> Result<SemanticMap> {
        let mut nodes = Vec::with_capacity(self.nodes.len() + self.objects.len());
        for (i, n) in self.nodes.iter().enumerate() {
            let mut node = Node::new(
                Self::node_name(i),
                NodeKind::Region,
                Position::xy(n.xy[0], n.xy[1]),
            );
            node.label = "road".into();
            node.description = Some("from_uav".into());
            node.robot = Some(robot.to_string());
            let kind = match n.kind {
                RoadNodeKind::Road => "road",
                RoadNodeKind::Junction => "junction",
                RoadNodeKind::End => "end",
            };
            node.attributes.insert("road_kind".into(), json!(kind));
            node.attributes
                .insert("observations".into(), json!(n.observations));
            nodes.push(node);
        }
        let mut conns: Vec<Connection> = self
            .edges
            .iter()
            .map(|&(a, b)| Connection::new(Self::node_name(a), Self::node_name(b)))
            .collect();
        for (k, o) in self.objects.iter().enumerate() {
            let name = format!("{}_{k}", sanitize(&o.label));
            let mut node = Node::new(
                name.clone(),
                NodeKind::Object,
                Position::xy(o.xy[0], o.xy[1]),
            );
            node.label = o.label.clone();
            node.description = Some("from_uav".into());
            node.robot = Some(robot.to_string());
            node.attributes
                .insert("area_m2".into(), json!(round2(o.area_m2)));
            nodes.push(node);
            conns.push(Connection::new(name, Self::node_name(o.region)));
        }
        let batch = DeltaBatch::new(robot, 1, stamp)
            .with(DeltaOp::AddNodes(nodes))
            .with(DeltaOp::AddConnections(conns));
        let mut map = SemanticMap::new();
        map.apply(&batch).map_err(|e| UavError::Map {
            what: "road graph".into(),
            message: e.to_string(),
        })?;
        Ok(map)
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn sanitize(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| {
            if c.is_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "object".into() } else { s }
}

/// Euclidean distance of two points.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}
