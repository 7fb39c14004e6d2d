//! The generation prompt on the map a `demo --short` run ended with (tests/data: 64 regions,
//! 15 objects, the UAV's road graph and the Spot's and Husky's work) in its second round: all
//! of the map beyond the prior arrives as updates, the first round's tasks have outcomes. The
//! prompt keeps within its budget and still carries every node the mission, the plan and the
//! outcomes name, the robots' places and the paths from them, where the whole graph (what
//! the prompt carried before) is several times the budget.

mod common;

use std::collections::BTreeMap;

use basestation::offline::LexicalSimilarity;
use basestation::prompt::{
    PROMPT_BUDGET, PromptInput, build, compact_map, count_tokens, ground_mission,
};
use semantic_map::render::render_batch;
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, SemanticMap, parse_prior_map};

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const DEMO_MAP: &str = include_str!("data/triage_demo_short_map.json");
const MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

const BARREL: &str = "uav_1_b1_chemical_barrel_12_from_uav";
const SPOT_AT: &str = "uav_1_b1_road_39_from_uav";

/// Every node and connection of `map` that `prior` lacks, as one batch per observing robot.
fn updates_beyond(map: &SemanticMap, prior: &SemanticMap) -> Vec<String> {
    let mut nodes: BTreeMap<String, Vec<Node>> = BTreeMap::new();
    for n in map.nodes().filter(|n| !prior.contains(&n.name)) {
        let robot = n.robot.clone().unwrap_or_else(|| "uav_1".into());
        nodes.entry(robot).or_default().push(n.clone());
    }
    let mut out = Vec::new();
    for (robot, added) in nodes {
        let names: Vec<&str> = added.iter().map(|n| n.name.as_str()).collect();
        let connections: Vec<Connection> = map
            .edges()
            .filter(|(k, _)| names.contains(&k.0.as_str()) || names.contains(&k.1.as_str()))
            .map(|(k, _)| Connection::new(&k.0, &k.1))
            .collect();
        let batch = DeltaBatch::new(&robot, 1, 0.0)
            .with(DeltaOp::AddNodes(added))
            .with(DeltaOp::AddConnections(connections));
        out.push(render_batch(&batch));
    }
    out
}

fn second_round<'a>(map: &'a SemanticMap, prior: &SemanticMap) -> PromptInput<'a> {
    second_round_of(map, prior, BARREL, SPOT_AT)
}

/// The second round on `map`: the UAV found `barrel`, the Spot stands at `spot_at`.
fn second_round_of<'a>(
    map: &'a SemanticMap,
    prior: &SemanticMap,
    barrel: &str,
    spot_at: &str,
) -> PromptInput<'a> {
    let inspect = format!(
        "ugv_inspect(object_node='{barrel}', query='signs of chemical leakage, spills or people in distress', ugv_type='spot')"
    );
    PromptInput {
        mission: MISSION,
        team: TEAM,
        robots: vec![
            "husky_1 (husky) at terrain_1".into(),
            "jackal_1 (jackal) at ground_3".into(),
            format!("spot_1 (spot) at {spot_at}"),
            "uav_1 (uav) at ground_1".into(),
        ],
        map: Some(map),
        ground_locations: vec!["terrain_1".into(), "ground_3".into(), spot_at.into()],
        grounding: None,
        updates: updates_beyond(map, prior),
        completed: vec![
            "jackal_1 ugv_navigate(region_node='ground_3', ugv_type='jackal'): succeeded".into(),
            "uav_1 uav_explore_to(x=45.0, y=100.0): succeeded; answer: reached within 1.8 m"
                .into(),
            "husky_1 ugv_map_region(region_node='terrain_1', ugv_type='husky'): succeeded; answer: terrain_1: no objects in view".into(),
        ],
        previous_tasks: vec![
            "ugv_navigate(region_node='ground_3', ugv_type='jackal')".into(),
            "uav_explore_to(x=45.0, y=100.0)".into(),
            "ugv_map_region(region_node='terrain_1', ugv_type='husky')".into(),
            inspect,
        ],
        feedback: Vec::new(),
    }
}

/// The node's line in the prompt's map section.
fn has_node_line(user: &str, name: &str) -> bool {
    user.lines().any(|l| l.starts_with(&format!("  {name} ")))
}

#[test]
fn the_second_round_prompt_of_the_demo_fits_and_keeps_what_the_mission_names() {
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(DEMO_MAP).unwrap();
    assert_eq!((map.regions().count(), map.objects().count()), (64, 15));
    let input = second_round(&map, &prior);
    let (system, user) = build(&input);
    let tokens = count_tokens(&system) + count_tokens(&user);
    // What the same call carried before: the whole graph and every update as rendered.
    let whole = count_tokens(&system)
        + count_tokens(&compact_map(&map))
        + count_tokens(&input.updates.join("\n\n"));
    eprintln!(
        "second-round prompt: {tokens} tokens (system {}; whole graph and raw updates: {whole})\n{user}",
        count_tokens(&system)
    );
    assert!(tokens <= PROMPT_BUDGET, "{tokens} tokens");
    assert!(whole > 3 * PROMPT_BUDGET, "{whole}");
    // Every node the mission, the plan and the outcomes name, with its line.
    for name in ["terrain_1", "ground_3", BARREL] {
        assert!(has_node_line(&user, name), "{name} has no line:\n{user}");
    }
    // The robots and their places: each robot's line, each place with its node line.
    for robot in input.robots.iter() {
        assert!(user.contains(robot.as_str()), "{robot}");
    }
    for place in ["terrain_1", "ground_3", SPOT_AT, "ground_1"] {
        assert!(has_node_line(&user, place), "{place} has no line:\n{user}");
    }
    // What the mission's terms ground to: the barrel and the people the UAV saw.
    let grounded = ground_mission(MISSION, &map, &LexicalSimilarity);
    let people: Vec<&str> = grounded
        .iter()
        .filter(|g| g.node.contains("_person_"))
        .map(|g| g.node.as_str())
        .collect();
    assert_eq!(people.len(), 3, "{grounded:?}");
    for p in &people {
        assert!(has_node_line(&user, p), "{p} has no line:\n{user}");
    }
    // Nodes near the mission's coordinate, and a path from the Spot to the barrel.
    assert!(
        user.contains("coordinate (45, 100): within 10 m: uav_1_b1_road_40_from_uav 2 m"),
        "{user}"
    );
    assert!(
        user.lines().any(|l| l
            .starts_with(&format!("  {BARREL} (at uav_1_b1_road_40_from_uav): "))
            && l.contains(&format!("{SPOT_AT} 6 m/1 hops"))),
        "no path from the Spot to the barrel:\n{user}"
    );
    // The updates, summarised per robot: what the UAV added.
    assert!(
        user.lines()
            .any(|l| l.starts_with("uav_1 (1 batches): +") && l.contains("objects")),
        "{user}"
    );
    // The finished tasks are listed once, with their outcomes; the open one as the plan.
    assert!(
        user.contains("\njackal_1 ugv_navigate(ground_3): succeeded\n"),
        "{user}"
    );
    assert_eq!(user.matches("ugv_navigate(").count(), 1, "{user}");
    assert!(user.contains("<previous plan: tasks not finished yet>\nugv_inspect("));
}

#[test]
fn a_node_named_only_in_feedback_is_shown() {
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(DEMO_MAP).unwrap();
    let mut input = second_round(&map, &prior);
    input.feedback = vec![
        "ugv_navigate(region_node='uav_1_b1_road_7_from_uav', ugv_type='husky'): no path from terrain_1".into(),
    ];
    let (system, user) = build(&input);
    assert!(count_tokens(&system) + count_tokens(&user) <= PROMPT_BUDGET);
    assert!(has_node_line(&user, "uav_1_b1_road_7_from_uav"), "{user}");
}

#[test]
fn the_first_round_prompt_carries_the_whole_small_prior() {
    let prior = parse_prior_map(PRIOR).unwrap();
    let input = PromptInput {
        mission: MISSION,
        team: TEAM,
        robots: vec!["spot_1 (spot) at ground_1".into()],
        map: Some(&prior),
        ..Default::default()
    };
    let (_, user) = build(&input);
    for n in prior.nodes() {
        assert!(has_node_line(&user, &n.name), "{} missing:\n{user}", n.name);
    }
    assert!(!user.contains("not shown:"), "{user}");
}

/// The last round of the demo: every task finished with its outcome, the mission's terms
/// grounded by MiniLM (what `demo` plans with), which grounds more nodes than the names do.
#[test]
fn the_last_round_prompt_with_minilm_grounding_fits() {
    let Some(minilm) = common::minilm() else {
        return;
    };
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(DEMO_MAP).unwrap();
    let mut input = second_round(&map, &prior);
    input.grounding = Some(ground_mission(MISSION, &map, &minilm));
    let people = [
        "uav_1_b1_person_10_from_uav",
        "uav_1_b1_person_11_from_uav",
        "uav_1_b1_person_1_from_uav",
    ];
    let query = "signs of chemical leakage, spills or people in distress";
    for object in std::iter::once(BARREL).chain(people) {
        let call = format!("ugv_inspect(object_node='{object}', query='{query}', ugv_type='spot')");
        input.completed.push(format!(
            "spot_1 {call}: succeeded; answer: person: a person sitting near the barrel. condition: appears unharmed; posture: sitting; signs_of_exposure: possible chemical exposure."
        ));
        if !input.previous_tasks.contains(&call) {
            input.previous_tasks.push(call);
        }
    }
    input.updates.clear();
    let (system, user) = build(&input);
    let tokens = count_tokens(&system) + count_tokens(&user);
    eprintln!("last-round prompt with MiniLM grounding: {tokens} tokens\n{user}");
    assert!(tokens <= PROMPT_BUDGET, "{tokens} tokens");
    for name in std::iter::once(BARREL)
        .chain(people)
        .chain(["terrain_1", "ground_3"])
    {
        assert!(has_node_line(&user, name), "{name} has no line:\n{user}");
    }
    assert!(!user.contains("<previous plan"), "{user}");
}

/// The same round on the map the full demo (with the LiDAR mapper) ended with: 104 regions.
#[test]
fn the_second_round_prompt_of_the_full_demo_fits() {
    const FULL_MAP: &str = include_str!("data/triage_demo_full_map.json");
    const FULL_BARREL: &str = "uav_1_b1_chemical_barrel_13_from_uav";
    const FULL_SPOT_AT: &str = "uav_1_b1_road_45_from_uav";
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(FULL_MAP).unwrap();
    assert_eq!(map.regions().count(), 104);
    let input = second_round_of(&map, &prior, FULL_BARREL, FULL_SPOT_AT);
    let (system, user) = build(&input);
    let tokens = count_tokens(&system) + count_tokens(&user);
    let whole = count_tokens(&system)
        + count_tokens(&compact_map(&map))
        + count_tokens(&input.updates.join("\n\n"));
    eprintln!("full demo, second round: {tokens} tokens (whole graph and raw updates: {whole})");
    assert!(tokens <= PROMPT_BUDGET, "{tokens} tokens:\n{user}");
    for name in [
        "terrain_1",
        "ground_3",
        FULL_BARREL,
        FULL_SPOT_AT,
        "ground_1",
    ] {
        assert!(has_node_line(&user, name), "{name} has no line:\n{user}");
    }
    for robot in &input.robots {
        assert!(user.contains(robot.as_str()), "{robot}");
    }
}
