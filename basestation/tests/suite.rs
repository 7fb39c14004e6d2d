//! The closed-loop suite (`basestation suite`): every mission of the paper's two tables has a
//! suite entry; a short subset runs end to end in process (mission state machine + sim agents)
//! and succeeds; the JSON report has the fixed keys. The full suite is a release command
//! (`cargo run --release -p basestation -- suite`, docs/suite.md).

use basestation::offline::OfflinePlanner;
use basestation::planner::MissionPlanner;
use basestation::suite::{
    SuiteOptions, missions, robot_matches, run_mission, select, summary_json, target_matches,
};
use basestation::team::parse_team;

#[test]
fn every_paper_mission_has_an_expert_plan_and_goals() {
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
        sim::WorldSpec::load(&m.world).unwrap();
    }
    assert!(target_matches("barrel", Some("chemical_barrel_spot_1_3_1")));
    assert!(!target_matches("region_1", Some("region_10")));
    assert!(target_matches("region_2|region_1", Some("region_1")));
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
