//! Plan parsing, validation and prompts on the paper's triage mission.

use std::collections::BTreeMap;

use basestation::offline::{OfflinePlanner, PlanningState, coordinates};
use basestation::plan::{PlannerOutput, parse_reply, plan_from_output};
use basestation::prompt::{PromptInput, build, count_tokens};
use basestation::team::parse_team;
use basestation::validate::validate;
use semantic_map::parse_prior_map;

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

fn reply(tasks: &[&str], deps: &[[&str; 2]]) -> String {
    serde_json::json!({
        "conceptual_checklist": ["x"], "robot_team": "", "reasoning": "", "relevant_regions": [],
        "grounding_explanation": "", "tasking_explaination": "", "relevant_graph": "", "mission_answer": "",
        "tasks": tasks, "dependency_reasoning": "", "dependency_graph": deps, "is_extended": false
    })
    .to_string()
}

#[test]
fn paper_first_round_parses_and_validates() {
    let map = parse_prior_map(PRIOR).unwrap();
    let team = parse_team(TEAM).unwrap();
    let text = format!(
        "Here is the plan:\n```json\n{}\n```",
        reply(
            &[
                "uav_explore_to(x=45.0, y=100.0)",
                "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
                "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
            ],
            &[],
        )
    );
    let (_, plan) = parse_reply(&text).unwrap();
    assert_eq!(plan.tasks.len(), 3);
    assert_eq!(
        validate(&plan, &team, &BTreeMap::new(), &map),
        Vec::<String>::new()
    );
}

#[test]
fn malformed_replies_hallucinated_nodes_and_cycles_get_feedback() {
    let map = parse_prior_map(PRIOR).unwrap();
    let team = parse_team(TEAM).unwrap();
    assert!(parse_reply("I cannot help with that").is_err());
    let bad_json =
        parse_reply("{\"tasks\": [\"ugv_navigate(region_node='ground_3')\",]}").unwrap_err();
    assert!(
        bad_json[0].starts_with("the reply is not valid JSON"),
        "{bad_json:?}"
    );
    let a = "ugv_navigate(region_node='ground_2')";
    let b = "ugv_map_region(region_node='ground_3')";
    let cycle = parse_reply(&reply(&[a, b], &[[a, b], [b, a]])).unwrap_err();
    assert!(
        cycle
            .iter()
            .any(|f| f.starts_with("dependency_graph has a cycle")),
        "{cycle:?}"
    );
    let unknown_dep =
        parse_reply(&reply(&[a], &[[a, "ugv_navigate(region_node='ground_9')"]])).unwrap_err();
    assert!(
        unknown_dep[0].contains("which is not one of the tasks"),
        "{unknown_dep:?}"
    );
    let bad_call = parse_reply(&reply(&["ugv_teleport(region_node='ground_2')"], &[])).unwrap_err();
    assert!(
        bad_call[0].starts_with("tasks[0]: cannot parse"),
        "{bad_call:?}"
    );
    let (_, plan) = parse_reply(&reply(
        &[
            "ugv_navigate(region_node='ground_9', ugv_type='jackal')",
            "ugv_inspect(object_node='terrain_2', query='x')",
        ],
        &[],
    ))
    .unwrap();
    let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
    assert_eq!(feedback.len(), 2, "{feedback:?}");
    assert!(
        feedback[0].contains("\"ground_9\" is not a node of the semantic graph"),
        "{feedback:?}"
    );
    assert!(
        feedback[1].contains("terrain_2 is a region, not an object"),
        "{feedback:?}"
    );
    let (_, plan) = parse_reply(&reply(
        &["ugv_inspect(object_node='terrain_2', query='x', ugv_type='husky')"],
        &[],
    ))
    .unwrap();
    let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
    assert!(
        feedback[0].contains("husky_1 (husky) cannot run ugv_inspect: it has no camera"),
        "{feedback:?}"
    );
}

#[test]
fn prompt_for_the_triage_mission_stays_small() {
    let map = parse_prior_map(PRIOR).unwrap();
    let input = PromptInput {
        mission: MISSION,
        team: TEAM,
        robots: vec![
            "spot_1 at ground_1".into(),
            "husky_1 at ground_1".into(),
            "jackal_1 at ground_1".into(),
            "uav_1 at ground_1".into(),
        ],
        map: Some(&map),
        ..Default::default()
    };
    let (system, user) = build(&input);
    let tokens = count_tokens(&system) + count_tokens(&user);
    eprintln!(
        "triage prompt: {tokens} tokens (system {}, user {})",
        count_tokens(&system),
        count_tokens(&user)
    );
    assert!(tokens <= 2500, "{tokens} tokens");
    assert!(system.contains("def ugv_inspect("));
    assert!(user.contains("  terrain_1 region (20, -20) \"in rough terrain\""));
}

#[test]
fn offline_planner_on_the_triage_mission() {
    let map = parse_prior_map(PRIOR).unwrap();
    let team = parse_team(TEAM).unwrap();
    assert_eq!(coordinates(MISSION), [(45.0, 100.0)]);
    let planner = OfflinePlanner::default();
    let output: PlannerOutput = planner.plan(MISSION, &team, &map, &PlanningState::default());
    let plan = plan_from_output(&output).unwrap();
    let tasks = plan.task_strings();
    eprintln!("{tasks:#?}");
    assert!(tasks.contains(&"uav_explore_to(x=45.0, y=100.0)".to_string()));
    assert!(tasks.contains(&"ugv_navigate(region_node='ground_3', ugv_type='jackal')".to_string()));
    assert!(
        tasks.contains(&"ugv_map_region(region_node='terrain_1', ugv_type='husky')".to_string())
    );
    assert_eq!(
        validate(&plan, &team, &BTreeMap::new(), &map),
        Vec::<String>::new()
    );
    assert!(output.mission_answer.is_empty());
    // Round two: the UAV found roads, the Jackal a person; the Spot explores the UAV regions
    // and someone inspects the person.
    let mut map = map;
    map.apply(&semantic_map::DeltaBatch::new("uav_1", 1, 10.0).with(
        semantic_map::DeltaOp::AddNodes(vec![{
            let mut n = semantic_map::Node::region("road_1_from_uav", 35.4, 54.4);
            n.description = Some("from_uav".into());
            n
        }]),
    ))
    .unwrap();
    map.apply(
        &semantic_map::DeltaBatch::new("jackal_1", 1, 11.0)
            .with(semantic_map::DeltaOp::AddNodes(vec![
                semantic_map::Node::object("discovered_person_0", -3.2, 24.2),
            ]))
            .with(semantic_map::DeltaOp::AddConnections(vec![
                semantic_map::Connection::new("discovered_person_0", "ground_2"),
            ])),
    )
    .unwrap();
    let state = PlanningState {
        planned: tasks.clone(),
        round: 1,
        ..Default::default()
    };
    let second = plan_from_output(&planner.plan(MISSION, &team, &map, &state))
        .unwrap()
        .task_strings();
    eprintln!("{second:#?}");
    assert!(
        second.contains(
            &"ugv_explore_to_node(region_node='road_1_from_uav', ugv_type='spot')".to_string()
        ),
        "{second:?}"
    );
    assert!(
        second
            .iter()
            .any(|t| t.starts_with("ugv_inspect(object_node='discovered_person_0'")),
        "{second:?}"
    );
    // Round three with nothing new: the planner answers.
    let mut all = tasks;
    all.extend(second);
    let state = PlanningState {
        planned: all,
        round: 2,
        answers: vec!["A person lies near ground_2.".into()],
        ..Default::default()
    };
    let done = planner.plan(MISSION, &team, &map, &state);
    assert!(done.mission_answer.contains("A person lies near ground_2."));
}

#[test]
fn the_first_complete_json_value_of_a_reply_is_the_plan() {
    let a = "ugv_navigate(region_node='ground_3', ugv_type='jackal')";
    let plan_text = reply(&[a], &[]);
    // Prose after the object that holds a brace of its own.
    let (_, plan) = parse_reply(&format!(
        "{plan_text}\nNote: the jackal relays (see {{comms}} above)."
    ))
    .unwrap();
    assert_eq!(plan.task_strings(), vec![a.to_string()]);
    // Prose before, with a brace, then a fenced block.
    let (_, plan) = parse_reply(&format!(
        "I considered {{the map}} first.\n```json\n{plan_text}\n```\nThat is all {{really}}."
    ))
    .unwrap();
    assert_eq!(plan.task_strings(), vec![a.to_string()]);
    // Two objects: the first one counts.
    let other = reply(&["uav_explore_to(x=45.0, y=100.0)"], &[]);
    let (_, plan) = parse_reply(&format!("{plan_text} {other}")).unwrap();
    assert_eq!(plan.task_strings(), vec![a.to_string()]);
    // A reply cut off inside the object says so.
    let cut = &plan_text[..plan_text.len() / 2];
    let feedback = parse_reply(cut).unwrap_err();
    assert!(
        feedback[0].starts_with("the reply is not valid JSON") && feedback[0].contains("EOF"),
        "{feedback:?}"
    );
    // A value of the wrong shape says what was expected where.
    let feedback = parse_reply("{\"tasks\": 3}").unwrap_err();
    assert!(
        feedback[0].starts_with("the reply is not valid JSON")
            && feedback[0].contains("expected a sequence")
            && feedback[0].contains("column"),
        "{feedback:?}"
    );
}
