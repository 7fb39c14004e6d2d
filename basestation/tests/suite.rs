//! The closed-loop suite (`basestation suite`): every mission of the paper's two tables has a
//! suite entry whose goals name facts its world and prior map hold; a short subset runs end to
//! end in process (mission state machine + sim agents) and succeeds; the JSON report has the
//! fixed keys; and the whole suite with the MiniLM-grounded offline planner scores what
//! docs/suite.md records, mission by mission (tests/suite_figures.rs).

use basestation::offline::OfflinePlanner;
use basestation::planner::MissionPlanner;
use basestation::suite::{
    Goal, SuiteOptions, check_goals, missions, robot_matches, run_mission, select, summary_json,
    target_matches, world_of,
};
use basestation::team::parse_team;

#[test]
fn every_paper_mission_has_an_expert_plan_and_goals() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let all = missions().unwrap();
    assert_eq!(all.len(), 34);
    assert_eq!(all.iter().filter(|m| m.table == "sim").count(), 17);
    for m in &all {
        assert!(!m.expert.is_empty(), "{}", m.name);
        assert!(!m.goals.is_empty(), "{}", m.name);
        let team = parse_team(&m.team).unwrap();
        for step in &m.expert {
            assert!(
                team.iter().any(|t| robot_matches(&step.robot, t)),
                "{}: no robot of the team fits {:?}",
                m.name,
                step.robot
            );
        }
        let spec = world_of(m, &root).unwrap_or_else(|e| panic!("{e}"));
        let prior = semantic_map::read_prior_map_file(&root.join(&m.prior)).unwrap();
        check_goals(m, &spec, &prior).unwrap_or_else(|e| panic!("{e}"));
        for g in &m.goals {
            assert!(
                !matches!(g, Goal::Inspected { facts, .. } if facts.iter().any(|f| f.trim().is_empty())),
                "{}: an inspection goal with an empty fact accepts any answer",
                m.name
            );
        }
    }
    assert!(target_matches("barrel", Some("chemical_barrel_spot_1_3_1")));
    assert!(!target_matches("region_1", Some("region_10")));
    assert!(target_matches("region_2|region_1", Some("region_1")));
    let team = parse_team("Jackal (x2). One jackal has a larger payload capacity.").unwrap();
    let carriers: Vec<bool> = team.iter().map(|t| robot_matches("carrier", t)).collect();
    assert_eq!(carriers.iter().filter(|c| **c).count(), 1, "{team:?}");
    for (t, c) in team.iter().zip(&carriers) {
        assert_eq!(robot_matches("!carrier", t), !c);
    }
}

#[test]
fn a_goal_naming_a_fact_the_world_does_not_hold_is_refused() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut m = select(missions().unwrap(), &["sim_overpass_blockade".to_string()]).remove(0);
    let spec = world_of(&m, &root).unwrap();
    let prior = semantic_map::read_prior_map_file(&root.join(&m.prior)).unwrap();
    for (goal, expected) in [
        (
            r#"{"kind": "inspected", "object": "overpass", "facts": ["condition: an alien landing"]}"#,
            "does not say",
        ),
        (
            r#"{"kind": "inspected", "object": "overpass", "facts": ["colour"]}"#,
            "no attribute",
        ),
        (
            r#"{"kind": "inspected", "object": "overpass", "facts": []}"#,
            "names no fact",
        ),
        (
            r#"{"kind": "reached", "regions": ["region_99"], "robot": "any"}"#,
            "no region region_99",
        ),
        (
            r#"{"kind": "delivered", "object": "unicorn_1", "robot": "carrier", "within_m": 5}"#,
            "no object unicorn_1",
        ),
    ] {
        m.goals = vec![serde_json::from_str(goal).unwrap()];
        let e = check_goals(&m, &spec, &prior).unwrap_err().to_string();
        assert!(
            e.contains(expected) && e.contains("sim_overpass_blockade"),
            "{e}"
        );
    }
}

#[test]
fn a_short_subset_succeeds_in_closed_loop() {
    let chosen = select(
        missions().unwrap(),
        &[
            "sim_overpass_blockade".to_string(),
            "real_map_north".to_string(),
        ],
    );
    assert_eq!(chosen.len(), 2);
    let mut planner = MissionPlanner::new(OfflinePlanner::default(), None);
    let opts = SuiteOptions {
        max_sim_s: 600.0,
        ..SuiteOptions::default()
    };
    let mut results = Vec::new();
    for m in &chosen {
        let r = run_mission(m, &mut planner, &opts).unwrap();
        println!(
            "{}: success {} ST {:.2} Opt {:?} tokens {} in {:.0} sim s, {:.1} s wall; {:?}",
            r.name,
            r.success,
            r.subtasks_ratio,
            r.optimal_assignment,
            r.tokens,
            r.sim_s,
            r.wall_s,
            r.failed_goals
        );
        for s in &r.subtask_log {
            println!("  {} → {} ({})", s.call, s.robot, s.outcome);
        }
        assert!(r.success, "{}: {:?}", r.name, r.failed_goals);
        assert!(r.tokens > 0);
        results.push(r);
    }
    let summary = summary_json(&results);
    assert!(summary["all"]["success_rate"].as_f64().unwrap() > 0.99);
    let m = serde_json::to_value(&results[0]).unwrap();
    for key in [
        "name",
        "category",
        "success",
        "subtasks_ratio",
        "optimal_assignment",
        "tokens",
    ] {
        assert!(m.get(key).is_some(), "{key}");
    }
}
