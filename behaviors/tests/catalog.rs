//! The catalog on the paper's own example calls and prior maps.

use behaviors::{BehaviorCall, Platform, Robot, RobotSelector, check};
use proptest::prelude::*;
use semantic_map::parse_prior_map;

const TRIAGE_PRIOR: &str = include_str!("../../maps/triage_prior.json");

fn team() -> Vec<Robot> {
    vec![
        Robot::new("spot_1", Platform::Spot),
        Robot::new("husky_1", Platform::Husky),
        Robot::new("jackal_1", Platform::Jackal),
        Robot::new("uav_1", Platform::Uav),
    ]
}

#[test]
fn paper_triage_calls_parse_and_are_feasible_on_its_prior() {
    let map = parse_prior_map(TRIAGE_PRIOR).unwrap();
    let team = team();
    let by = |name: &str| team.iter().find(|r| r.name == name).unwrap();
    for (call, robot) in [
        ("uav_explore_to(x=45.0, y=100.0)", "uav_1"),
        (
            "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
            "jackal_1",
        ),
        (
            "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
            "husky_1",
        ),
    ] {
        let parsed = BehaviorCall::parse(call).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(parsed.to_string(), call, "canonical form is the paper's");
        check(&parsed, by(robot), Some("ground_1"), &map).unwrap_or_else(|e| panic!("{call}: {e}"));
    }
    // The second round: the paper writes explore_to_node without the ugv_ prefix.
    let explore =
        BehaviorCall::parse("explore_to_node(region_node='road_2_from_uav', \n ugv_type='spot')")
            .unwrap();
    assert_eq!(explore.name(), "ugv_explore_to_node");
    assert_eq!(explore.selector(), RobotSelector::Platform(Platform::Spot));
    let inspect = BehaviorCall::parse(
        "ugv_inspect(object_node='discovered_person_0', query='signs of chemical exposure or distress', ugv_type='spot')",
    )
    .unwrap();
    assert_eq!(inspect.target_node(), Some("discovered_person_0"));
}

#[test]
fn simulated_mission_calls_name_robots() {
    let prior = r#"{"regions": [{"name": "region_1", "coords": [0, 0]}, {"name": "region_2", "coords": [40, -20]},
        {"name": "region_3", "coords": [70, -27]}, {"name": "region_4", "coords": [53, -101]}, {"name": "region_5", "coords": [113, -118]}],
      "objects": [{"name": "building_1", "coords": [91, -40]}, {"name": "building_2", "coords": [134, -127]}],
      "region_connections": [["region_1", "region_2"], ["region_2", "region_3"], ["region_2", "region_4"], ["region_4", "region_5"]],
      "object_connections": [["region_3", "building_1"], ["region_5", "building_2"]]}"#;
    let map = parse_prior_map(prior).unwrap();
    let warty = Robot::new("warty", Platform::Warthog);
    let wanda = Robot::new("wanda", Platform::Warthog);
    let call =
        BehaviorCall::parse("ugv_map_region(region_node='region_5', ugv_type='wanda')").unwrap();
    assert_eq!(call.selector(), RobotSelector::Robot("wanda".into()));
    check(&call, &wanda, Some("region_1"), &map).unwrap();
    let refused = check(&call, &warty, Some("region_1"), &map).unwrap_err();
    assert_eq!(
        refused.feedback,
        "warty (warthog) is not wanda as the call asks"
    );
    assert!(refused.capability);
}

#[test]
fn husky_cannot_inspect() {
    let map = parse_prior_map(TRIAGE_PRIOR).unwrap();
    let mut map = map;
    map.apply(
        &semantic_map::DeltaBatch::new("jackal_1", 1, 1.0)
            .with(semantic_map::DeltaOp::AddNodes(vec![
                semantic_map::Node::object("discovered_person_0", -3.2, 24.2),
            ]))
            .with(semantic_map::DeltaOp::AddConnections(vec![
                semantic_map::Connection::new("discovered_person_0", "ground_2"),
            ])),
    )
    .unwrap();
    let call =
        BehaviorCall::parse("ugv_inspect(object_node='discovered_person_0', query='injuries?')")
            .unwrap();
    let husky = Robot::new("husky_1", Platform::Husky);
    let refusal = check(&call, &husky, Some("ground_1"), &map).unwrap_err();
    assert_eq!(
        refusal.feedback,
        "husky_1 (husky) cannot run ugv_inspect: it has no camera"
    );
    assert!(refusal.capability);
    check(
        &call,
        &Robot::new("spot_1", Platform::Spot),
        Some("ground_1"),
        &map,
    )
    .unwrap();
}

/// A heartbeat can name the robot's new region before the map update that adds it: such a
/// robot waits (a map reason, not a capability) instead of being sent on a path no one
/// can check.
#[test]
fn a_location_not_yet_in_the_map_waits_for_its_update() {
    let map = parse_prior_map(TRIAGE_PRIOR).unwrap();
    let jackal = Robot::new("jackal_1", Platform::Jackal);
    let nav = BehaviorCall::parse("ugv_navigate(region_node='ground_3')").unwrap();
    let e = check(&nav, &jackal, Some("jackal_1_b1_path_1"), &map).unwrap_err();
    assert_eq!(
        e.feedback,
        "jackal_1's location (jackal_1_b1_path_1) is not in the map yet; its map update has not arrived"
    );
    assert!(!e.capability);
    check(&nav, &jackal, Some("ground_1"), &map).unwrap();
    check(&nav, &jackal, None, &map).unwrap();
}

#[test]
fn feedback_for_hallucinated_unreachable_and_misused_targets() {
    let mut map = parse_prior_map(TRIAGE_PRIOR).unwrap();
    let jackal = Robot::new("jackal_1", Platform::Jackal);
    let at = Some("ground_1");
    let nav =
        |node: &str| BehaviorCall::parse(&format!("ugv_navigate(region_node='{node}')")).unwrap();
    let e = check(&nav("ground_9"), &jackal, at, &map).unwrap_err();
    assert!(e.feedback.starts_with("\"ground_9\" is not a node of the semantic graph; existing regions with similar names: ground_1"), "{e}");
    // A UAV region not connected to the ground graph.
    map.apply(
        &semantic_map::DeltaBatch::new("uav_1", 1, 1.0)
            .with(semantic_map::DeltaOp::AddNodes(vec![
                semantic_map::Node::region("road_1_from_uav", 35.4, 54.4),
                semantic_map::Node::region("road_2_from_uav", 27.5, 49.9),
            ]))
            .with(semantic_map::DeltaOp::AddConnections(vec![
                semantic_map::Connection::new("road_1_from_uav", "road_2_from_uav"),
            ])),
    )
    .unwrap();
    let e = check(&nav("road_2_from_uav"), &jackal, at, &map).unwrap_err();
    assert_eq!(
        e.feedback,
        "road_2_from_uav is unreachable from jackal_1's location (ground_1); the closest reachable pair is ground_3–road_2_from_uav (27.9 m apart); try ugv_explore_to_node(region_node='road_2_from_uav')"
    );
    let explore =
        BehaviorCall::parse("ugv_explore_to_node(region_node='road_2_from_uav', ugv_type='spot')")
            .unwrap();
    check(&explore, &Robot::new("spot_1", Platform::Spot), at, &map).unwrap();
    let e = check(
        &BehaviorCall::parse("ugv_explore_to_node(region_node='ground_3')").unwrap(),
        &jackal,
        at,
        &map,
    )
    .unwrap_err();
    assert!(
        e.feedback
            .contains("already exists; use ugv_navigate(region_node='ground_3')"),
        "{e}"
    );
    let e = check(
        &BehaviorCall::parse("ugv_explore_to_coord(x=2, y=44)").unwrap(),
        &jackal,
        at,
        &map,
    )
    .unwrap_err();
    assert!(
        e.feedback
            .starts_with("(2, 44) is within 10 m of ground_3 (2.2 m away)"),
        "{e}"
    );
    check(
        &BehaviorCall::parse("ugv_explore_to_coord(x=45, y=100)").unwrap(),
        &jackal,
        at,
        &map,
    )
    .unwrap();
    let e = check(
        &BehaviorCall::parse("uav_explore_to(x=1, y=2)").unwrap(),
        &jackal,
        at,
        &map,
    )
    .unwrap_err();
    assert!(e.capability);
    let e = check(
        &nav("ground_2"),
        &Robot::new("uav_1", Platform::Uav),
        at,
        &map,
    )
    .unwrap_err();
    assert_eq!(
        e.feedback,
        "uav_1 is a UAV; ugv_navigate needs a ground robot"
    );
}

#[test]
fn malformed_calls_are_explained() {
    let cases = [
        ("ugv_fly(region_node='a')", "unknown behavior \"ugv_fly\""),
        ("ugv_navigate(region_node='a'", "expected ',' or ')'"),
        (
            "ugv_navigate(node='a')",
            "ugv_navigate has no argument \"node\" (it takes region_node, ugv_type)",
        ),
        ("ugv_navigate()", "missing argument \"region_node\""),
        (
            "ugv_navigate(region_node='a', region_node='b')",
            "argument \"region_node\" given twice",
        ),
        (
            "uav_explore_to(x='north', y=3)",
            "argument \"x\" must be a number, found \"north\"",
        ),
        (
            "uav_explore_to(x=1, y=2) and more",
            "unexpected text after the call",
        ),
        (
            "ugv_inspect(object_node='a', query='unterminated)",
            "unterminated string",
        ),
        (
            "uav_explore_to(1, 2, 3)",
            "uav_explore_to takes at most 2 arguments",
        ),
        ("", "expected a behavior name"),
        (
            "set_labels(labels=[1, 2])",
            "labels must be non-empty strings",
        ),
    ];
    for (call, expected) in cases {
        let e = BehaviorCall::parse(call).unwrap_err();
        assert!(e.message.contains(expected), "{call}: {e}");
    }
    assert_eq!(
        BehaviorCall::parse("uav_explore_to(45, -3.5)")
            .unwrap()
            .to_string(),
        "uav_explore_to(x=45.0, y=-3.5)"
    );
    assert_eq!(
        BehaviorCall::parse("set_labels(labels=['person'], robot_name='jackal_1')")
            .unwrap()
            .selector(),
        RobotSelector::Robot("jackal_1".into())
    );
    let labels =
        BehaviorCall::parse("set_labels(['chemical barrel', \"person\"], robot='jackal_1')")
            .unwrap();
    assert_eq!(
        labels.to_string(),
        "set_labels(labels=['chemical barrel', 'person'], robot='jackal_1')"
    );
}

proptest! {
    #[test]
    fn call_strings_round_trip(node in "[a-z][a-z0-9_]{0,12}", query in "[ -~]{1,40}", x in -1e4f64..1e4, y in -1e4f64..1e4, which in 0usize..5, sel in 0usize..3) {
        let selector = ["any", "spot", "husky_1"][sel];
        let call = match which {
            0 => format!("ugv_navigate(region_node='{node}', ugv_type='{selector}')"),
            1 => format!("ugv_inspect(object_node='{node}', query='{}', ugv_type='{selector}')", query.replace('\\', "\\\\").replace('\'', "\\'")),
            2 => format!("ugv_explore_to_coord(x={x}, y={y}, ugv_type='{selector}')"),
            3 => format!("uav_map(region_node='{node}')"),
            _ => format!("uav_explore_to(x={x}, y={y})"),
        };
        // A query of blanks only is refused by name; every other call prints back to itself.
        if which == 1 && query.trim().is_empty() {
            let err = BehaviorCall::parse(&call).unwrap_err();
            prop_assert_eq!(err.message, "argument \"query\" is empty");
            return Ok(());
        }
        let parsed = BehaviorCall::parse(&call).unwrap();
        let again = BehaviorCall::parse(&parsed.to_string()).unwrap();
        prop_assert_eq!(again, parsed);
    }

    #[test]
    fn parser_never_panics(text in "\\PC{0,80}") {
        let _ = BehaviorCall::parse(&text);
    }
}
