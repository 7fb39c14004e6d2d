//! The bad-input corpus: malformed prior maps and batches, each rejected with its
//! specific message, none panicking, and nothing already accepted lost.

mod common;

use semantic_map::{DeltaBatch, parse_prior_map};

const REGIONS: &str =
    r#""regions": [{"name": "a", "coords": [0, 0]}, {"name": "b", "coords": [1, 0]}]"#;

/// (case, prior-map text, expected error text)
fn prior_corpus() -> Vec<(&'static str, String, &'static str)> {
    let with = |extra: &str| format!("{{{REGIONS}, {extra}}}");
    vec![
        ("not json", "{\"regions\": [".into(), "(file): not valid JSON at line 1"),
        ("top level list", "[]".into(), "(file): expected a JSON object, found a list"),
        ("missing regions", "{\"objects\": []}".into(), "(file): missing \"regions\""),
        ("typo key", with("\"region_conections\": []"), "region_conections: unknown key"),
        ("regions not list", "{\"regions\": 3}".into(), "regions: expected a list, found a number"),
        ("node not object", "{\"regions\": [\"a\"]}".into(), "regions[0]: expected an object, found a string"),
        ("missing name", "{\"regions\": [{\"coords\": [0, 0]}]}".into(), "regions[0]: missing \"name\""),
        ("missing coords", "{\"regions\": [{\"name\": \"a\"}]}".into(), "regions[0]: node \"a\": missing \"coords\""),
        ("one coordinate", "{\"regions\": [{\"name\": \"a\", \"coords\": [0]}]}".into(), "regions[0].coords: expected [x, y] or [x, y, z], found 1 numbers"),
        ("coord text", "{\"regions\": [{\"name\": \"a\", \"coords\": [0, \"north\"]}]}".into(), "regions[0].coords[1]: expected a number, found the string \"north\""),
        ("nan string", "{\"regions\": [{\"name\": \"a\", \"coords\": [\"NaN\", 0]}]}".into(), "regions[0].coords[0]: NaN is not a finite number"),
        ("inf string", "{\"regions\": [{\"name\": \"a\", \"coords\": [0, \"inf\"]}]}".into(), "regions[0].coords[1]: inf is not a finite number"),
        ("huge number", "{\"regions\": [{\"name\": \"a\", \"coords\": [1e999, 0]}]}".into(), "(file): not valid JSON"),
        ("duplicate region", "{\"regions\": [{\"name\": \"a\", \"coords\": [0, 0]}, {\"name\": \"a\", \"coords\": [1, 1]}]}".to_string(), "regions[1]: duplicate node name \"a\""),
        ("object named like region", with("\"objects\": [{\"name\": \"b\", \"coords\": [5, 5]}]"), "objects[0]: duplicate node name \"b\""),
        ("name with space", "{\"regions\": [{\"name\": \"my region\", \"coords\": [0, 0]}]}".into(), "regions[0]: invalid name \"my region\": it contains ' '"),
        ("empty name", "{\"regions\": [{\"name\": \"\", \"coords\": [0, 0]}]}".into(), "regions[0]: invalid name \"\": it is empty"),
        ("unknown node in edge", with("\"region_connections\": [[\"a\", \"b\"], [\"b\", \"sidewalk_9\"]]"), "region_connections[1]: unknown node \"sidewalk_9\""),
        ("edge of three names", with("\"region_connections\": [[\"a\", \"b\", \"c\"]]"), "region_connections[0][2]: expected edge attributes, found a string"),
        ("edge not list", with("\"region_connections\": [\"a-b\"]"), "region_connections[0]: expected [\"node_a\", \"node_b\"], found a string"),
        ("self loop", with("\"region_connections\": [[\"a\", \"a\"]]"), "region_connections[0]: cannot connect \"a\" to itself"),
        ("duplicate edge reversed", with("\"region_connections\": [[\"a\", \"b\"], [\"b\", \"a\"]]"), "region_connections[1]: connection \"b\"–\"a\" is listed twice (also region_connections[0])"),
        ("object-object edge", with("\"objects\": [{\"name\": \"o1\", \"coords\": [0, 1]}, {\"name\": \"o2\", \"coords\": [0, 2]}], \"object_connections\": [[\"o1\", \"o2\"]]"), "object_connections[0]: cannot connect object \"o1\" to object \"o2\""),
        ("region edge in object list", with("\"object_connections\": [[\"a\", \"b\"]]"), "object_connections[0]: \"a\"–\"b\" joins two regions; it belongs in region_connections"),
        ("object edge in region list", with("\"objects\": [{\"name\": \"o1\", \"coords\": [0, 1]}], \"region_connections\": [[\"o1\", \"a\"]]"), "region_connections[0]: \"o1\"–\"a\" joins an object and a region; it belongs in object_connections"),
        ("init at unknown", with("\"init_location\": \"nowhere\""), "init_location: unknown node \"nowhere\""),
        ("init at object", with("\"objects\": [{\"name\": \"o1\", \"coords\": [0, 1]}], \"init_location\": \"o1\""), "init_location: \"o1\" is an object, but init_location must be a region"),
        ("init not string", with("\"current_location\": 4"), "current_location: expected a region name, found a number"),
        ("conflicting init", with("\"init_location\": \"a\", \"robot_location\": \"b\""), "robot_location: \"b\" disagrees with init_location \"a\""),
        ("negative cost", with("\"region_connections\": [[\"a\", \"b\", {\"cost\": -1}]]"), "region_connections[0][2].cost: must not be negative"),
        ("bad confidence", "{\"regions\": [], \"objects\": [{\"name\": \"o\", \"coords\": [0, 0], \"confidence\": 3}]}".into(), "objects[0]: node \"o\": invalid confidence: 3 is outside [0, 1]"),
        ("wrong type tag", "{\"regions\": [{\"name\": \"a\", \"coords\": [0, 0], \"type\": \"object\"}]}".into(), "regions[0].type: node \"a\" is listed as region but has type \"object\""),
    ]
}

#[test]
fn malformed_prior_maps_are_rejected_with_their_message() {
    let corpus = prior_corpus();
    assert!(corpus.len() >= 20);
    for (case, text, expected) in corpus {
        let result = std::panic::catch_unwind(|| parse_prior_map(&text));
        let result = result.unwrap_or_else(|_| panic!("{case}: panicked"));
        let error = result.err().unwrap_or_else(|| panic!("{case}: accepted"));
        let message = error.to_string();
        assert!(
            message.starts_with(expected),
            "{case}: got {message:?}, want {expected:?}"
        );
    }
}

/// (case, batch JSON ops applied to the two-region map a–b, expected error text)
fn batch_corpus() -> Vec<(&'static str, &'static str, &'static str)> {
    vec![
        (
            "unknown node in connection",
            r#"[{"add_connections": [{"a": "a", "b": "zz"}]}]"#,
            "ops[0] (add_connections)[0]: unknown node \"zz\"",
        ),
        (
            "duplicate name in one add",
            r#"[{"add_nodes": [{"name": "c", "type": "region", "position": {"x": 0, "y": 0}}, {"name": "c", "type": "region", "position": {"x": 1, "y": 0}}]}]"#,
            "ops[0] (add_nodes)[1]: duplicate node name \"c\"",
        ),
        (
            "object to object",
            r#"[{"add_nodes": [{"name": "o1", "type": "object", "position": {"x": 0, "y": 0}}, {"name": "o2", "type": "object", "position": {"x": 1, "y": 0}}]}, {"add_connections": [{"a": "o1", "b": "o2"}]}]"#,
            "ops[1] (add_connections)[0]: cannot connect object \"o1\" to object \"o2\"",
        ),
        (
            "kind conflict",
            r#"[{"add_nodes": [{"name": "a", "type": "object", "position": {"x": 0, "y": 0}}]}]"#,
            "ops[0] (add_nodes)[0]: node \"a\" exists as region; it cannot be re-added as object",
        ),
        (
            "remove unknown",
            r#"[{"remove_nodes": ["a", "ghost"]}]"#,
            "ops[0] (remove_nodes)[1]: unknown node \"ghost\"",
        ),
        (
            "remove missing edge",
            r#"[{"add_nodes": [{"name": "c", "type": "region", "position": {"x": 0, "y": 5}}]}, {"remove_connections": [["a", "c"]]}]"#,
            "ops[1] (remove_connections)[0]: no connection between \"a\" and \"c\"",
        ),
        (
            "robot at object",
            r#"[{"add_nodes": [{"name": "o1", "type": "object", "position": {"x": 0, "y": 0}}]}, {"update_robot_location": {"region": "o1"}}]"#,
            "ops[1] (update_robot_location): \"o1\" is an object, but a robot location must be a region",
        ),
        (
            "robot at unknown",
            r#"[{"update_robot_location": {"region": "nowhere"}}]"#,
            "ops[0] (update_robot_location): unknown node \"nowhere\"",
        ),
        (
            "update unknown",
            r#"[{"update_node_attributes": [{"name": "ghost", "description": "x"}]}]"#,
            "ops[0] (update_node_attributes)[0]: unknown node \"ghost\"",
        ),
        (
            "confidence range",
            r#"[{"update_node_attributes": [{"name": "a", "confidence": 1.5}]}]"#,
            "ops[0] (update_node_attributes)[0]: node \"a\": invalid confidence: 1.5 is outside [0, 1]",
        ),
        (
            "negative length",
            r#"[{"add_connections": [{"a": "a", "b": "b", "length": -2}]}]"#,
            "ops[0] (add_connections)[0]: node \"a--b\": invalid length: -2 is negative",
        ),
        (
            "bad node name",
            r#"[{"add_nodes": [{"name": "x,y", "type": "region", "position": {"x": 0, "y": 0}}]}]"#,
            "ops[0] (add_nodes)[0]: invalid name \"x,y\": it contains ','",
        ),
        (
            "self loop",
            r#"[{"add_connections": [{"a": "b", "b": "b"}]}]"#,
            "ops[0] (add_connections)[0]: cannot connect \"b\" to itself",
        ),
    ]
}

fn base() -> semantic_map::SemanticMap {
    parse_prior_map(&format!(
        "{{{REGIONS}, \"region_connections\": [[\"a\", \"b\"]]}}"
    ))
    .unwrap()
}

#[test]
fn malformed_batches_are_rejected_and_leave_the_map_unchanged() {
    for (case, ops, expected) in batch_corpus() {
        let mut map = base();
        // A valid op first, so a partial application would show.
        let mut batch =
            DeltaBatch::new("jackal_1", 1, 10.0).with(semantic_map::DeltaOp::AddNodes(vec![
                semantic_map::Node::region("fresh", 9.0, 9.0),
            ]));
        batch.ops.extend(
            serde_json::from_str::<Vec<semantic_map::DeltaOp>>(ops)
                .unwrap_or_else(|e| panic!("{case}: {e}")),
        );
        let before = map.clone();
        let error = map
            .apply(&batch)
            .err()
            .unwrap_or_else(|| panic!("{case}: accepted"));
        let message = error.to_string();
        let shifted = shift_op_index(expected);
        assert!(
            message.contains(&shifted),
            "{case}: got {message:?}, want {shifted:?}"
        );
        assert_eq!(map, before, "{case}: map changed");
        assert!(!map.contains("fresh"), "{case}: partial batch applied");
    }
}

/// The corpus numbers ops from 0; the test puts one valid op in front.
fn shift_op_index(text: &str) -> String {
    let start = text.find("ops[").unwrap() + 4;
    let end = start + text[start..].find(']').unwrap();
    let index: usize = text[start..end].parse().unwrap();
    format!("{}{}{}", &text[..start], index + 1, &text[end..])
}

#[test]
fn non_finite_numbers_in_batches_are_rejected() {
    let mut map = base();
    let before = map.clone();
    let mut node = semantic_map::Node::region("c", 0.0, 0.0);
    node.position.y = f64::NAN;
    let batch =
        DeltaBatch::new("jackal_1", 1, 1.0).with(semantic_map::DeltaOp::AddNodes(vec![node]));
    let message = map.apply(&batch).unwrap_err().to_string();
    assert_eq!(
        message,
        "batch jackal_1#1: ops[0] (add_nodes)[0]: node \"c\": position is not a finite number"
    );
    let bad_stamp =
        DeltaBatch::new("jackal_1", 1, f64::INFINITY).with(semantic_map::DeltaOp::NoUpdates);
    let message = map.apply(&bad_stamp).unwrap_err().to_string();
    assert!(
        message.contains("stamp is not a finite number"),
        "{message}"
    );
    assert_eq!(map, before);
}
