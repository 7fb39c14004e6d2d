//! The offline planner on every mission of the paper's two appendix tables: the first round
//! must parse and validate on the mission's prior map and contain what an expert's first round
//! contains (the `expect` entries; docs/offline_planner.md), or, where the map holds nothing the
//! mission names, plan nothing and say so.

use std::collections::BTreeMap;

use basestation::offline::{OfflinePlanner, PlanningState};
use basestation::plan::plan_from_output;
use basestation::team::parse_team;
use basestation::validate::validate;

#[test]
fn offline_planner_on_the_paper_missions() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let suite: serde_json::Value =
        serde_json::from_str(include_str!("../missions/paper_missions.json")).unwrap();
    let planner = OfflinePlanner::default();
    let mut misses = Vec::new();
    let missions = suite["missions"].as_array().unwrap();
    assert_eq!(missions.len(), 34);
    for m in missions {
        let name = m["name"].as_str().unwrap();
        let map =
            semantic_map::read_prior_map_file(&root.join(m["prior"].as_str().unwrap())).unwrap();
        let team =
            parse_team(m["team"].as_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let output = planner.plan(
            m["mission"].as_str().unwrap(),
            &team,
            &map,
            &PlanningState::default(),
        );
        let plan = plan_from_output(&output).unwrap_or_else(|f| panic!("{name}: {f:?}"));
        // A map holding nothing the mission names: nothing planned, and the answer says what
        // could not be grounded.
        match m["unresolved"].as_str() {
            Some(phrase) => {
                assert!(plan.tasks.is_empty(), "{name}: {:?}", plan.task_strings());
                assert!(
                    output.mission_answer.contains(phrase),
                    "{name}: {}",
                    output.mission_answer
                );
            }
            None => assert!(!plan.tasks.is_empty(), "{name}: no tasks"),
        }
        let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
        assert!(feedback.is_empty(), "{name}: {feedback:?}");
        let tasks = plan.task_strings().join(" | ");
        let missing: Vec<&str> = m["expect"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|e| e.as_str())
            .filter(|e| !tasks.contains(e))
            .collect();
        println!("{name}: {tasks}");
        if !missing.is_empty() {
            misses.push(format!("{name}: missing {missing:?}"));
        }
    }
    println!(
        "\n{} of {} first rounds contain everything an expert's does",
        missions.len() - misses.len(),
        missions.len()
    );
    assert!(
        misses.is_empty(),
        "first rounds without what an expert's contains:\n{}",
        misses.join("\n")
    );
}
