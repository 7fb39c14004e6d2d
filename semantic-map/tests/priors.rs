//! Prior-map JSON: the real deployment files, the paper's format, round trips.

mod common;

use semantic_map::{Connectivity, EdgeKind, parse_prior_map, read_prior_map_file, write_prior_map};

#[test]
fn real_prior_maps_load_with_their_counts() {
    // (file, regions, objects, region edges, object edges, components, init)
    let expected = [
        ("priors/perch.json", 3, 2, 2, 2, 1, "region_1"),
        ("priors/graph_1.json", 3, 1, 2, 1, 1, "region_1"),
        ("priors/outdoor_perch.json", 18, 0, 12, 0, 6, "courtyard_1"),
    ];
    for (file, regions, objects, rc, oc, components, init) in expected {
        let Some(path) = common::shared(file) else {
            continue;
        };
        let map = read_prior_map_file(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(map.regions().count(), regions, "{file}");
        assert_eq!(map.objects().count(), objects, "{file}");
        assert_eq!(map.region_connections().count(), rc, "{file}");
        assert_eq!(map.object_connections().count(), oc, "{file}");
        assert_eq!(map.component_count(), components, "{file}");
        assert_eq!(map.init_location(), Some(init), "{file}");
        // Written back and read again, the map is the same.
        let again = parse_prior_map(&write_prior_map(&map)).unwrap();
        assert_eq!(again, map, "{file} round trip");
    }
}

#[test]
fn region_first_object_connections_and_string_coords_are_read() {
    let Some(path) = common::shared("priors/perch.json") else {
        return;
    };
    let map = read_prior_map_file(&path).unwrap();
    let chair = map.node("chair_1").unwrap();
    assert_eq!((chair.position.x, chair.position.y), (3.0, -5.0));
    assert_eq!(chair.label, "chair");
    let edge = map.edge("region_3", "chair_1").unwrap();
    assert_eq!(edge.kind, EdgeKind::Visibility);
    let seen: Vec<_> = map
        .objects_visible_from("region_3")
        .unwrap()
        .iter()
        .map(|n| n.name.clone())
        .collect();
    assert_eq!(seen, ["chair_1"]);
}

#[test]
fn paper_triage_prior_parses_with_descriptions() {
    let map = common::triage();
    assert_eq!(map.regions().count(), 5);
    assert_eq!(
        map.node("terrain_1").unwrap().description.as_deref(),
        Some("in rough terrain")
    );
    assert_eq!(map.components(Connectivity::Traversable).len(), 1);
    assert_eq!(map.init_location(), Some("ground_1"));
}

#[test]
fn extended_fields_round_trip() {
    let text = r#"{
      "regions": [{"name": "r1", "coords": [1.5, 2, 0.25], "label": "road", "attributes": {"terrain": "asphalt"}},
                  {"name": "r2", "coords": [4, 6]}],
      "objects": [{"name": "barrel_0", "coords": [3, 3], "robot": "spot_1", "confidence": 0.8,
                   "first_seen": 1.0, "last_seen": 2.5, "description": "leaking", "colour": "blue"}],
      "region_connections": [["r1", "r2", {"cost": 2.5, "terrain": "grass"}]],
      "object_connections": [["barrel_0", "r2"]],
      "robot_locations": {"spot_1": "r2"}
    }"#;
    let map = parse_prior_map(text).unwrap();
    let barrel = map.node("barrel_0").unwrap();
    assert_eq!(
        barrel.attributes["colour"], "blue",
        "unknown node fields are kept as attributes"
    );
    assert_eq!(barrel.confidence, Some(0.8));
    assert_eq!(map.node("r1").unwrap().position.z, Some(0.25));
    assert_eq!(
        map.edge("r2", "r1").unwrap().terrain.as_deref(),
        Some("grass")
    );
    assert_eq!(map.robot_location("spot_1"), Some("r2"));
    let again = parse_prior_map(&write_prior_map(&map)).unwrap();
    assert_eq!(again, map);
}
