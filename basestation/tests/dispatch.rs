//! Assignment rounds on the triage mission.

use std::collections::BTreeMap;

use basestation::dispatch::{RadioConstraint, assign_round};
use basestation::team::parse_team;
use behaviors::BehaviorCall;
use semantic_map::parse_prior_map;

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

fn calls(texts: &[&str]) -> Vec<BehaviorCall> {
    texts
        .iter()
        .map(|t| BehaviorCall::parse(t).unwrap())
        .collect()
}

#[test]
fn paper_first_round_goes_to_the_named_robots_and_spot_idles() {
    let map = parse_prior_map(PRIOR).unwrap();
    let team = parse_team(TEAM).unwrap();
    let tasks = calls(&[
        "uav_explore_to(x=45.0, y=100.0)",
        "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
        "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
    ]);
    let free: Vec<String> = team.iter().map(|m| m.robot.name.clone()).collect();
    let round = assign_round(
        &tasks,
        &[0, 1, 2],
        &team,
        &free,
        &BTreeMap::new(),
        &map,
        None,
    )
    .unwrap();
    let by_task: BTreeMap<usize, &str> = round
        .dispatched
        .iter()
        .map(|d| (d.task, d.robot.as_str()))
        .collect();
    assert_eq!(by_task[&0], "uav_1");
    assert_eq!(by_task[&1], "jackal_1");
    assert_eq!(by_task[&2], "husky_1");
    assert_eq!(round.idle, ["spot_1"]);
    assert!(round.waiting.is_empty());
}

#[test]
fn capability_and_travel_time_decide() {
    let mut map = parse_prior_map(PRIOR).unwrap();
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
    let team = parse_team(TEAM).unwrap();
    let tasks = calls(&[
        "ugv_inspect(object_node='discovered_person_0', query='injuries?')",
        "ugv_map_region(region_node='terrain_2')",
    ]);
    let mut locations = BTreeMap::new();
    locations.insert("jackal_1".to_string(), "ground_3".to_string());
    locations.insert("spot_1".to_string(), "terrain_2".to_string());
    locations.insert("husky_1".to_string(), "ground_1".to_string());
    // Only husky and jackal free: the husky (no camera) cannot inspect, so it maps terrain_2.
    let round = assign_round(
        &tasks,
        &[0, 1],
        &team,
        &["husky_1".into(), "jackal_1".into()],
        &locations,
        &map,
        None,
    )
    .unwrap();
    let by_task: BTreeMap<usize, &str> = round
        .dispatched
        .iter()
        .map(|d| (d.task, d.robot.as_str()))
        .collect();
    assert_eq!(by_task[&0], "jackal_1");
    assert_eq!(by_task[&1], "husky_1");
    // Only the husky free: the inspection waits.
    let round = assign_round(
        &tasks,
        &[0],
        &team,
        &["husky_1".into()],
        &locations,
        &map,
        None,
    )
    .unwrap();
    assert_eq!(round.waiting, [0]);
    assert_eq!(round.idle, ["husky_1"]);
}

#[test]
fn radio_range_is_honoured_by_the_assignment() {
    let map = parse_prior_map(PRIOR).unwrap();
    let team = parse_team("Warthog (x2). Warthog 2 is equipped with a communication radio capable of communicating within a 30 meter radius.").unwrap();
    let tasks = calls(&["ugv_navigate(region_node='ground_3')"]);
    let free: Vec<String> = team.iter().map(|m| m.robot.name.clone()).collect();
    // ground_3 is 45 m from ground_1: the radio robot may not relay from there.
    let limit = RadioConstraint {
        anchor: "ground_1".into(),
        range_m: 30.0,
    };
    let round = assign_round(
        &tasks,
        &[0],
        &team,
        &free,
        &BTreeMap::new(),
        &map,
        Some(&limit),
    )
    .unwrap();
    assert_eq!(round.dispatched.len(), 1);
    assert_eq!(
        round.dispatched[0].robot, "warthog_1",
        "the out-of-range radio robot is not sent"
    );
}
