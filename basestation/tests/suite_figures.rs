//! The whole suite with the MiniLM-grounded offline planner, as `basestation suite --llm
//! offline` runs it, scores what docs/suite.md records: these missions succeed and those fail,
//! mission by mission (a change in the planner, the agents or the evaluator that flips one must
//! update the record and the document). Needs the MiniLM model (`$SPINE_MINILM_DIR` or
//! `../shared/data/models/minilm`): without it the test says so and stops, and fails under
//! `SPINE_REQUIRE_DATA=1`; it never falls back to the names-only planner.

mod common;

use basestation::offline::OfflinePlanner;
use basestation::planner::MissionPlanner;
use basestation::suite::{SuiteOptions, missions, run_mission, summary_json};

/// The missions that succeed (docs/suite.md, "Results").
const SUCCEED: [&str; 27] = [
    "sim_overpass_blockade",
    "sim_office_emergency",
    "sim_factory_fire",
    "sim_factory_fire_one_detector",
    "sim_comms_factory_hq",
    "sim_tsunami_docks_2",
    "sim_gate_intruder_office",
    "sim_ambulance_package",
    "sim_tsunami_docks_3",
    "sim_spill_hq_gate",
    "sim_spill_office_gate",
    "sim_spill_containment",
    "sim_spill_containment_radio30",
    "sim_comms_three",
    "sim_gate_intruder_factory",
    "sim_tsunami_docks_4",
    "real_inspect_two_regions",
    "real_map_north",
    "real_mapping",
    "real_map_north_three",
    "real_barrel_containment",
    "real_find_barrel_containment",
    "real_barrel_block_road",
    "real_find_barrel_block",
    "real_comms_barrel",
    "real_triage_spill",
    "real_triage_missing_person",
];

/// The missions that fail, and a part of the reason each run gives.
const FAIL: [(&str, &str); 7] = [
    ("sim_cargo_container_factory", "0 of 1 regions mapped"),
    (
        "real_package_traffic",
        "no non-carrier robot at ground_2/ground_3 at the end",
    ),
    (
        "real_package_cars",
        "no non-carrier robot at ground_2/ground_3 at the end",
    ),
    ("real_infrastructure", "0 of 2 regions mapped"),
    ("real_infrastructure_comms", "0 of 1 regions mapped"),
    (
        "real_find_barrel_traffic",
        "no non-carrier robot at ground_2/ground_3/ground_4/ground_5/",
    ),
    (
        "real_triage_paper_example",
        "chemical_barrel_1 not inspected",
    ),
];

#[test]
fn the_suite_scores_what_docs_suite_md_records() {
    let Some(similarity) = common::minilm() else {
        return;
    };
    let mut planner =
        MissionPlanner::new(OfflinePlanner::with_similarity(Box::new(similarity)), None);
    let all = missions().unwrap();
    assert_eq!(all.len(), SUCCEED.len() + FAIL.len());
    let mut results = Vec::new();
    for m in &all {
        let r = run_mission(m, &mut planner, &SuiteOptions::default()).unwrap();
        println!(
            "{}: {} ST {:.2}; {}",
            r.name,
            if r.success { "success" } else { "FAILED" },
            r.subtasks_ratio,
            r.failed_goals.join("; ")
        );
        results.push(r);
    }
    // Every generation call's prompt keeps within its budget (docs/suite.md, Tok.).
    for r in &results {
        assert!(
            r.tokens_max <= basestation::prompt::PROMPT_BUDGET,
            "{}: a prompt of {} tokens",
            r.name,
            r.tokens_max
        );
    }
    let mut wrong = Vec::new();
    for r in &results {
        if SUCCEED.contains(&r.name.as_str()) && !r.success {
            wrong.push(format!(
                "{} now fails: {}",
                r.name,
                r.failed_goals.join("; ")
            ));
        }
        if let Some((_, why)) = FAIL.iter().find(|(n, _)| *n == r.name) {
            let reasons = r.failed_goals.join("; ");
            if r.success {
                wrong.push(format!("{} now succeeds", r.name));
            } else if !reasons.contains(why) {
                wrong.push(format!("{} fails for another reason: {reasons}", r.name));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "the suite no longer scores what docs/suite.md records (update both):\n{}",
        wrong.join("\n")
    );
    let summary = summary_json(&results);
    let rate = |t: &str| summary[t]["all"]["success_rate"].as_f64().unwrap();
    assert_eq!((rate("sim") * 17.0).round(), 16.0);
    assert_eq!((rate("real") * 17.0).round(), 11.0);
}
