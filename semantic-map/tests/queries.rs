//! Graph and spatial queries on small hand-checked maps.

mod common;

use semantic_map::{Connection, Connectivity, DeltaBatch, DeltaOp, MapError, Node, SemanticMap};

/// Two islands: a–b–c (with a shortcut a–c of explicit length 10) and d–e; object o seen from b.
fn islands() -> SemanticMap {
    let mut map = SemanticMap::new();
    for (name, x, y) in [
        ("a", 0.0, 0.0),
        ("b", 3.0, 4.0),
        ("c", 6.0, 0.0),
        ("d", 20.0, 0.0),
        ("e", 25.0, 0.0),
    ] {
        map.insert_prior_node(Node::region(name, x, y)).unwrap();
    }
    map.insert_prior_node(Node::object("o", 3.0, 6.0)).unwrap();
    for (a, b) in [("a", "b"), ("b", "c"), ("d", "e")] {
        map.insert_prior_edge(&Connection::new(a, b)).unwrap();
    }
    let mut shortcut = Connection::new("a", "c");
    shortcut.length = Some(11.0);
    map.insert_prior_edge(&shortcut).unwrap();
    map.insert_prior_edge(&Connection::new("o", "b")).unwrap();
    map
}

#[test]
fn shortest_path_uses_edge_lengths() {
    let map = islands();
    let path = map.shortest_path("a", "c").unwrap().unwrap();
    assert_eq!(path.regions, ["a", "b", "c"]);
    assert!((path.length - 10.0).abs() < 1e-9);
    assert_eq!(map.shortest_path("a", "e").unwrap(), None);
    assert!(map.path_exists("c", "a").unwrap());
    assert!(!map.path_exists("a", "d").unwrap());
    assert_eq!(
        map.shortest_path("a", "o").unwrap_err(),
        MapError::NotARegion {
            name: "o".into(),
            role: "a path's goal"
        }
    );
    assert_eq!(
        map.shortest_path("zz", "a").unwrap_err(),
        MapError::UnknownNode { name: "zz".into() }
    );
}

#[test]
fn components_and_closest_pair_give_validator_feedback() {
    let map = islands();
    assert_eq!(map.component_count(), 2);
    let parts = map.components(Connectivity::AllEdges);
    assert_eq!(parts, vec![vec!["a", "b", "c", "o"], vec!["d", "e"]]);
    assert_eq!(
        map.components(Connectivity::Traversable)[0],
        ["a", "b", "c"]
    );
    let feedback = map.closest_reachable("a", "e").unwrap().unwrap();
    assert_eq!((feedback.from.as_str(), feedback.to.as_str()), ("c", "d"));
    assert!((feedback.distance - 14.0).abs() < 1e-9);
    assert_eq!(map.closest_reachable("a", "c").unwrap(), None);
}

#[test]
fn spatial_lookups() {
    let map = islands();
    let (near, d) = map.nearest_region(19.0, 1.0).unwrap();
    assert_eq!(near.name, "d");
    assert!((d - 2f64.sqrt()).abs() < 1e-9);
    // The object is nearest to (3, 7), but nearest_region only returns regions.
    assert_eq!(map.nearest_region(3.0, 7.0).unwrap().0.name, "b");
    let k: Vec<_> = map
        .k_nearest_nodes(3.0, 7.0, 2)
        .into_iter()
        .map(|(n, _)| n.name.clone())
        .collect();
    assert_eq!(k, ["o", "b"]);
    let within: Vec<_> = map
        .regions_within(0.0, 0.0, 6.0)
        .into_iter()
        .map(|(n, _)| n.name.clone())
        .collect();
    assert_eq!(within, ["a", "b", "c"]);
    assert!(map.regions_within(0.0, 0.0, f64::NAN).is_empty());
    let seen: Vec<_> = map
        .objects_visible_from("b")
        .unwrap()
        .into_iter()
        .map(|n| n.name.clone())
        .collect();
    assert_eq!(seen, ["o"]);
    let viewpoints: Vec<_> = map
        .regions_seeing("o")
        .unwrap()
        .into_iter()
        .map(|n| n.name.clone())
        .collect();
    assert_eq!(viewpoints, ["b"]);
    assert!(SemanticMap::new().nearest_region(0.0, 0.0).is_none());
}

#[test]
fn queries_follow_map_changes() {
    let mut map = islands();
    assert!(!map.path_exists("a", "e").unwrap());
    let bridge = DeltaBatch::new("husky_1", 1, 5.0)
        .with(DeltaOp::AddConnections(vec![Connection::new("c", "d")]));
    map.apply(&bridge).unwrap();
    assert_eq!(
        map.shortest_path("a", "e").unwrap().unwrap().regions,
        ["a", "b", "c", "d", "e"]
    );
    // A blocked passage: remove_connections, and the planner sees no path again.
    let blocked = DeltaBatch::new("husky_1", 2, 6.0)
        .with(DeltaOp::RemoveConnections(vec![("d".into(), "c".into())]));
    map.apply(&blocked).unwrap();
    assert!(!map.path_exists("a", "e").unwrap());
    // Moving a node changes edge lengths computed from positions.
    let moved = DeltaBatch::new("husky_1", 3, 7.0).with(DeltaOp::UpdateNodeAttributes(vec![
        semantic_map::NodeUpdate {
            name: "b".into(),
            position: Some(semantic_map::Position::xy(3.0, 40.0)),
            ..Default::default()
        },
    ]));
    map.apply(&moved).unwrap();
    assert_eq!(
        map.shortest_path("a", "c").unwrap().unwrap().regions,
        ["a", "c"]
    );
}
