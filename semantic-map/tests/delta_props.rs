//! Property tests of the delta contract: order-independent merging where the merge rule says
//! so, diff/apply, encode/decode round trips, atomicity, and the decoder on random bytes.

use std::collections::{BTreeMap, BTreeSet};

use proptest::prelude::*;
use semantic_map::{
    Connection, DeltaBatch, DeltaOp, MapReplica, MapSnapshot, Node, NodeKind, NodeUpdate, Position,
    SemanticMap,
};

const ROBOTS: [&str; 3] = ["husky_1", "jackal_1", "spot_1"];

/// Prior map: regions p0..p5 in a chain, objects q0..q2 seen from p0, p2, p4.
fn base_map() -> SemanticMap {
    let mut map = SemanticMap::new();
    for i in 0..6 {
        map.insert_prior_node(Node::region(format!("p{i}"), i as f64 * 5.0, 0.0))
            .unwrap();
    }
    for i in 0..5 {
        map.insert_prior_edge(&Connection::new(format!("p{i}"), format!("p{}", i + 1)))
            .unwrap();
    }
    for i in 0..3 {
        map.insert_prior_node(Node::object(format!("q{i}"), i as f64 * 10.0, 3.0))
            .unwrap();
        map.insert_prior_edge(&Connection::new(format!("q{i}"), format!("p{}", i * 2)))
            .unwrap();
    }
    map
}

/// What one robot believes exists, so every op it emits is valid in any arrival order.
struct RobotView {
    name: &'static str,
    known: BTreeMap<String, NodeKind>,
    own_edges: BTreeSet<(String, String)>,
    next_own: usize,
    seq: u64,
    stamp: f64,
}

impl RobotView {
    fn new(name: &'static str) -> Self {
        let mut known = BTreeMap::new();
        for i in 0..6 {
            known.insert(format!("p{i}"), NodeKind::Region);
        }
        for i in 0..3 {
            known.insert(format!("q{i}"), NodeKind::Object);
        }
        RobotView {
            name,
            known,
            own_edges: BTreeSet::new(),
            next_own: 0,
            seq: 0,
            stamp: 0.0,
        }
    }

    fn pick(&self, seed: u8, kind: Option<NodeKind>) -> Option<String> {
        let names: Vec<&String> = self
            .known
            .iter()
            .filter(|(_, k)| kind.is_none_or(|want| **k == want))
            .map(|(n, _)| n)
            .collect();
        (!names.is_empty()).then(|| names[seed as usize % names.len()].clone())
    }

    fn own(&self, name: &str) -> bool {
        name.starts_with(self.name)
    }

    /// Turns action seeds into one valid batch.
    fn batch(&mut self, actions: &[(u8, u8, u8, u8)], stamp_step: u8) -> DeltaBatch {
        self.seq += 1;
        self.stamp += stamp_step as f64;
        let mut batch = DeltaBatch::new(self.name, self.seq, self.stamp);
        for &(kind, a, b, c) in actions {
            let op = match kind % 7 {
                0 => {
                    // Add an own node.
                    let object = a % 3 == 0;
                    let name = format!(
                        "{}_{}{}",
                        self.name,
                        if object { "obj" } else { "reg" },
                        self.next_own
                    );
                    self.next_own += 1;
                    let mut node = if object {
                        Node::object(&name, b as f64, c as f64)
                    } else {
                        Node::region(&name, b as f64, c as f64)
                    };
                    node.robot = Some(self.name.to_string());
                    node.first_seen = Some(self.stamp);
                    self.known.insert(name, node.kind);
                    DeltaOp::AddNodes(vec![node])
                }
                1 => {
                    // Add (or refresh) a shared node: racing same-name adds across robots.
                    let object = a % 2 == 0;
                    let name = format!("{}{}", if object { "t" } else { "s" }, b % 3);
                    let mut node = if object {
                        Node::object(&name, c as f64, b as f64)
                    } else {
                        Node::region(&name, c as f64, b as f64)
                    };
                    node.description = (c % 2 == 0).then(|| format!("seen by {}", self.name));
                    node.attributes
                        .insert(format!("k{}", c % 3), serde_json::json!(self.name));
                    node.last_seen = Some(self.stamp);
                    self.known.insert(name, node.kind);
                    DeltaOp::AddNodes(vec![node])
                }
                2 => {
                    let Some(x) = self.pick(a, None) else {
                        continue;
                    };
                    let want = if self.known[&x] == NodeKind::Object {
                        Some(NodeKind::Region)
                    } else {
                        None
                    };
                    let Some(y) = self.pick(b, want) else {
                        continue;
                    };
                    if x == y {
                        continue;
                    }
                    self.own_edges.insert(key(&x, &y));
                    let mut connection = Connection::new(x, y);
                    connection.cost = (c % 4 == 0).then_some(c as f64);
                    DeltaOp::AddConnections(vec![connection])
                }
                3 => {
                    // Remove an edge this robot added (or a prior one).
                    let candidates: Vec<_> = self.own_edges.iter().cloned().collect();
                    let pair = if a % 3 == 0 || candidates.is_empty() {
                        let i = b as usize % 5;
                        (format!("p{i}"), format!("p{}", i + 1))
                    } else {
                        candidates[b as usize % candidates.len()].clone()
                    };
                    self.own_edges.remove(&pair);
                    DeltaOp::RemoveConnections(vec![pair])
                }
                4 => {
                    // Remove an own node.
                    let own: Vec<String> =
                        self.known.keys().filter(|n| self.own(n)).cloned().collect();
                    if own.is_empty() {
                        continue;
                    }
                    let name = own[a as usize % own.len()].clone();
                    self.known.remove(&name);
                    self.own_edges.retain(|(x, y)| *x != name && *y != name);
                    DeltaOp::RemoveNodes(vec![name])
                }
                5 => {
                    let Some(region) = self.pick(a, Some(NodeKind::Region)) else {
                        continue;
                    };
                    DeltaOp::UpdateRobotLocation {
                        robot: None,
                        region: Some(region),
                    }
                }
                _ => {
                    // Racing attribute updates on any known node.
                    let Some(name) = self.pick(a, None) else {
                        continue;
                    };
                    let mut update = NodeUpdate {
                        name,
                        ..NodeUpdate::default()
                    };
                    let value =
                        (c % 3 != 0).then(|| serde_json::json!(format!("{}:{c}", self.name)));
                    update.attributes.insert(format!("k{}", b % 3), value);
                    if c % 5 == 0 {
                        update.description = Some(format!("note {c}"));
                    }
                    if c % 7 == 0 {
                        update.position = Some(Position::xy(f64::from(b), f64::from(c)));
                        update.last_seen = Some(f64::from(c));
                    }
                    if c % 11 == 0 {
                        update.label = Some(format!("label {b}"));
                        update.confidence = Some(f64::from(b) / 255.0);
                    }
                    DeltaOp::UpdateNodeAttributes(vec![update])
                }
            };
            batch.ops.push(op);
        }
        if batch.ops.is_empty() {
            batch.ops.push(DeltaOp::NoUpdates);
        }
        batch
    }
}

fn key(a: &str, b: &str) -> (String, String) {
    if a < b {
        (a.to_string(), b.to_string())
    } else {
        (b.to_string(), a.to_string())
    }
}

type Plan = Vec<Vec<(Vec<(u8, u8, u8, u8)>, u8)>>;

fn plan() -> impl Strategy<Value = Plan> {
    let action = (any::<u8>(), any::<u8>(), any::<u8>(), any::<u8>());
    let batch = (prop::collection::vec(action, 1..6), 0u8..4);
    prop::collection::vec(prop::collection::vec(batch, 1..6), ROBOTS.len())
}

fn batches(plan: &Plan) -> Vec<Vec<DeltaBatch>> {
    plan.iter()
        .zip(ROBOTS)
        .map(|(robot_plan, name)| {
            let mut view = RobotView::new(name);
            robot_plan
                .iter()
                .map(|(actions, step)| view.batch(actions, *step))
                .collect()
        })
        .collect()
}

/// Interleaves per-robot streams, keeping each robot's order, choosing by `choices`.
fn interleave(streams: &[Vec<DeltaBatch>], choices: &[u8]) -> Vec<DeltaBatch> {
    let mut cursors = vec![0; streams.len()];
    let total: usize = streams.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(total);
    let mut c = 0;
    while out.len() < total {
        let open: Vec<usize> = (0..streams.len())
            .filter(|&r| cursors[r] < streams[r].len())
            .collect();
        let r = open[choices.get(c).copied().unwrap_or(0) as usize % open.len()];
        c += 1;
        out.push(streams[r][cursors[r]].clone());
        cursors[r] += 1;
    }
    out
}

fn apply_all(order: &[DeltaBatch]) -> SemanticMap {
    let mut map = base_map();
    for batch in order {
        map.apply(batch).unwrap_or_else(|e| panic!("{e}"));
    }
    map
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn merged_map_does_not_depend_on_arrival_order(
        plan in plan(),
        first in prop::collection::vec(any::<u8>(), 40),
        second in prop::collection::vec(any::<u8>(), 40),
    ) {
        let streams = batches(&plan);
        let a = apply_all(&interleave(&streams, &first));
        let b = apply_all(&interleave(&streams, &second));
        prop_assert_eq!(&a, &b);
        // Robot by robot, whole streams one after another, in reverse robot order.
        let serial: Vec<DeltaBatch> = streams.iter().rev().flatten().cloned().collect();
        prop_assert_eq!(&a, &apply_all(&serial));
    }

    #[test]
    fn replica_with_reordered_and_repeated_delivery_matches(
        plan in plan(),
        choices in prop::collection::vec(any::<u8>(), 40),
        shuffle in prop::collection::vec(any::<u16>(), 40),
    ) {
        let streams = batches(&plan);
        let expected = apply_all(&interleave(&streams, &choices));
        // Deliver in an arbitrary order (gaps within a robot), each batch twice.
        let mut all: Vec<DeltaBatch> = streams.iter().flatten().cloned().collect();
        let n = all.len();
        for (i, s) in shuffle.iter().enumerate().take(n) {
            all.swap(i, *s as usize % n);
        }
        let mut replica = MapReplica::new(base_map());
        for batch in all.iter().chain(all.iter()) {
            replica.receive(batch.clone()).unwrap();
        }
        prop_assert_eq!(replica.map(), &expected);
        prop_assert!(replica.waiting_for().is_empty());
    }

    #[test]
    fn diff_applied_to_old_gives_new(plan in plan(), choices in prop::collection::vec(any::<u8>(), 40), cut in any::<prop::sample::Index>()) {
        let order = interleave(&batches(&plan), &choices);
        let split = cut.index(order.len() + 1);
        let old = apply_all(&order[..split]);
        let new = apply_all(&order);
        let delta = semantic_map::diff::diff(&old, &new, "differ", 1, 1e9);
        let mut patched = old.clone();
        patched.apply(&delta).unwrap();
        prop_assert_eq!(&patched, &new);
        // And the diff of a map with itself is a heartbeat.
        let same = semantic_map::diff::diff(&new, &new, "differ", 2, 1e9);
        prop_assert_eq!(same.ops, vec![DeltaOp::NoUpdates]);
    }

    #[test]
    fn encode_decode_round_trips(plan in plan(), choices in prop::collection::vec(any::<u8>(), 40)) {
        let order = interleave(&batches(&plan), &choices);
        for batch in &order {
            let bytes = postcard::to_allocvec(batch).unwrap();
            prop_assert_eq!(&postcard::from_bytes::<DeltaBatch>(&bytes).unwrap(), batch);
            let text = serde_json::to_string(batch).unwrap();
            prop_assert_eq!(&serde_json::from_str::<DeltaBatch>(&text).unwrap(), batch);
        }
        let mut replica = MapReplica::new(base_map());
        for batch in &order {
            replica.receive(batch.clone()).unwrap();
        }
        let snapshot = replica.snapshot();
        let bytes = postcard::to_allocvec(&snapshot).unwrap();
        let back: MapSnapshot = postcard::from_bytes(&bytes).unwrap();
        prop_assert_eq!(&back, &snapshot);
        // Full state (versions, tombstones) survives too: merging continues identically.
        prop_assert_eq!(serde_json::to_value(&back.map).unwrap(), serde_json::to_value(&snapshot.map).unwrap());
    }

    #[test]
    fn a_batch_with_one_bad_op_leaves_the_map_unchanged(
        plan in plan(),
        choices in prop::collection::vec(any::<u8>(), 40),
        at in any::<prop::sample::Index>(),
        bad_kind in 0u8..5,
    ) {
        let order = interleave(&batches(&plan), &choices);
        let (last, earlier) = order.split_last().unwrap();
        let map = apply_all(earlier);
        let bad = match bad_kind {
            0 => DeltaOp::AddConnections(vec![Connection::new("p0", "nowhere")]),
            1 => DeltaOp::RemoveNodes(vec!["ghost".into()]),
            2 => DeltaOp::UpdateRobotLocation { robot: None, region: Some("q0".into()) },
            3 => DeltaOp::AddNodes(vec![Node::object("p1", 0.0, 0.0)]),
            _ => DeltaOp::AddConnections(vec![Connection::new("q0", "q1")]),
        };
        let mut batch = last.clone();
        batch.ops.insert(at.index(batch.ops.len() + 1), bad);
        let before = serde_json::to_value(&map).unwrap();
        let mut after = map.clone();
        prop_assert!(after.apply(&batch).is_err());
        prop_assert_eq!(serde_json::to_value(&after).unwrap(), before);
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn decoder_survives_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = postcard::from_bytes::<DeltaBatch>(&bytes);
        let _ = postcard::from_bytes::<MapSnapshot>(&bytes);
    }

    #[test]
    fn decoder_survives_mutated_messages(
        plan in plan(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let streams = batches(&plan);
        let mut bytes = postcard::to_allocvec(&streams[0][0]).unwrap();
        for (i, x) in flips {
            let at = i.index(bytes.len());
            bytes[at] ^= x;
        }
        let _ = postcard::from_bytes::<DeltaBatch>(&bytes);
        let _ = postcard::from_bytes::<DeltaBatch>(&bytes[..cut.index(bytes.len() + 1)]);
    }
}
