//! The offline planner repairs its own plan from the validator's feedback (the same
//! validator the LLM loop uses) before returning it: plans that failed validation before —
//! the previous planner's unreachable survey of the closed barn, an inspection given to a
//! robot without a camera, a region named as an object — validate once repaired.

use std::collections::BTreeMap;

use basestation::offline::{OfflinePlanner, PlanningState, repair};
use basestation::plan::Plan;
use basestation::team::parse_team;
use basestation::validate::validate;
use behaviors::BehaviorCall;

fn farm() -> semantic_map::SemanticMap {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    semantic_map::read_prior_map_file(&root.join("maps/farm_depot_prior.json")).unwrap()
}

fn calls(texts: &[&str]) -> Vec<BehaviorCall> {
    texts
        .iter()
        .map(|t| BehaviorCall::parse(t).unwrap())
        .collect()
}

fn feedback(
    tasks: &[BehaviorCall],
    team: &[basestation::team::TeamMember],
    map: &semantic_map::SemanticMap,
) -> Vec<String> {
    let plan = Plan {
        tasks: tasks.to_vec(),
        dependencies: Vec::new(),
        mission_answer: None,
    };
    validate(&plan, team, &BTreeMap::new(), map)
}

#[test]
fn an_unreachable_region_becomes_an_exploration() {
    let map = farm();
    let team = parse_team("Jackal, Spot").unwrap();
    // What the planner before this change planned for "Inspect the forklift in the yard for
    // damage, then check the tractor …" on a map whose barn is closed: a survey of the barn.
    let before = calls(&[
        "ugv_map_region(region_node='barn_1')",
        "ugv_inspect(object_node='forklift_1', query='damage')",
    ]);
    let f = feedback(&before, &team, &map);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(f[0].contains("unreachable"), "{f:?}");
    let (tasks, deps, notes) = repair(before, vec![(0, 1)], &team, &map);
    let texts: Vec<String> = tasks.iter().map(ToString::to_string).collect();
    assert!(
        texts[0].starts_with("ugv_explore_to_node(region_node='barn_1'"),
        "{texts:?}"
    );
    assert_eq!(
        deps,
        vec![(0, 1)],
        "the dependency follows the repaired task"
    );
    assert!(
        notes[0].starts_with("repaired `ugv_map_region(region_node='barn_1'"),
        "{notes:?}"
    );
    assert!(feedback(&tasks, &team, &map).is_empty());
}

#[test]
fn an_impossible_robot_choice_is_chosen_again_and_kinds_are_fixed() {
    let map = farm();
    let team = parse_team("Husky, Jackal").unwrap();
    let before = calls(&[
        // The Husky has no camera.
        "ugv_inspect(object_node='forklift_1', query='damage', ugv_type='husky')",
        // A region is mapped, not inspected.
        "ugv_inspect(object_node='orchard_1', query='describe')",
        // An object is inspected, not mapped.
        "ugv_map_region(region_node='tractor_1')",
        // A node the map does not hold cannot be repaired: it is dropped, saying so.
        "ugv_navigate(region_node='windmill_1')",
    ]);
    assert_eq!(feedback(&before, &team, &map).len(), 4);
    let (tasks, _, notes) = repair(before, Vec::new(), &team, &map);
    let texts: Vec<String> = tasks.iter().map(ToString::to_string).collect();
    assert!(
        texts.contains(
            &"ugv_inspect(object_node='forklift_1', query='damage', ugv_type='jackal')".to_string()
        ),
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("ugv_map_region(region_node='orchard_1'")),
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("ugv_inspect(object_node='tractor_1'")),
        "{texts:?}"
    );
    assert!(!texts.iter().any(|t| t.contains("windmill")), "{texts:?}");
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("dropped `ugv_navigate(region_node='windmill_1')`")),
        "{notes:?}"
    );
    assert!(feedback(&tasks, &team, &map).is_empty());
}

#[test]
fn the_planners_own_unreachable_inspection_is_repaired() {
    let map = farm();
    let team = parse_team("Spot, Jackal").unwrap();
    let out = OfflinePlanner::default().plan(
        "Count the hay bales in the barn.",
        &team,
        &map,
        &PlanningState::default(),
    );
    println!("{:?}\n{}", out.tasks, out.grounding_explanation);
    assert!(
        out.tasks
            .iter()
            .any(|t| t.starts_with("ugv_explore_to_node(region_node='barn_1'")),
        "{:?}",
        out.tasks
    );
    assert!(
        out.grounding_explanation
            .contains("repaired `ugv_inspect(object_node='hay_bales_1'"),
        "{}",
        out.grounding_explanation
    );
    let plan = basestation::plan::plan_from_output(&out).unwrap();
    assert!(validate(&plan, &team, &BTreeMap::new(), &map).is_empty());
}
