//! The mission report a person reads: for a finished mission (the subtasks and the map a
//! `demo --short` run ended with, one failure added) it lists each inspected object with what
//! and where it is, the robot and the VLM's words, what was mapped and found, and each failure
//! with its reason; the JSON carries the same; the map PNG names those nodes and has a legend
//! and a scale bar.

use std::collections::BTreeMap;

use basestation::report::{MissionReport, SubtaskReport, render_png};
use mapping::viz::report_map::{INSPECTED, NodeNote, PLATE_TEXT};
use semantic_map::parse_prior_map;

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const DEMO_MAP: &str = include_str!("data/triage_demo_short_map.json");
const BARREL: &str = "uav_1_b1_chemical_barrel_12_from_uav";
const PERSON: &str = "uav_1_b1_person_1_from_uav";
const QUERY: &str = "signs of chemical leakage, spills or people in distress";

fn subtask(id: u64, call: &str, robot: &str, state: &str) -> SubtaskReport {
    SubtaskReport {
        id,
        call: call.into(),
        robot: robot.into(),
        state: state.into(),
        reason: None,
        answer: None,
        after: Vec::new(),
    }
}

fn finished_mission() -> MissionReport {
    let inspect =
        |o: &str| format!("ugv_inspect(object_node='{o}', query='{QUERY}', ugv_type='spot')");
    let mut navigate = subtask(
        1,
        "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
        "jackal_1",
        "failed",
    );
    navigate.reason = Some("path between ground_2 and ground_3 was blocked".into());
    let mut uav = subtask(2, "uav_explore_to(x=45.0, y=100.0)", "uav_1", "succeeded");
    uav.answer = Some("reached within 1.8 m".into());
    let mut husky = subtask(
        3,
        "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
        "husky_1",
        "succeeded",
    );
    husky.answer = Some("terrain_1: no objects in view".into());
    let mut barrel = subtask(4, &inspect(BARREL), "spot_1", "succeeded");
    barrel.answer = Some("chemical barrel: a blue 55-gallon drum with a hazmat label, tipped against a bollard. condition: leaking; spill_radius_m: 1.5.".into());
    let mut person = subtask(5, &inspect(PERSON), "spot_1", "succeeded");
    person.answer =
        Some("person: a person standing on the west sidewalk. signs_of_exposure: none.".into());
    let retry = subtask(
        6,
        "ugv_navigate(region_node='ground_3', ugv_type='jackal')",
        "jackal_1",
        "succeeded",
    );
    let never = subtask(
        7,
        "ugv_map_region(region_node='terrain_2', ugv_type='husky')",
        "",
        "pending",
    );
    MissionReport {
        mission: "triage".into(),
        completed: true,
        answer: Some("planner's answer".into()),
        subtasks: vec![navigate, uav, husky, barrel, person, retry, never],
        ..MissionReport::default()
    }
}

#[test]
fn the_report_lists_findings_mapping_and_failures() {
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(DEMO_MAP).unwrap();
    let mut report = finished_mission();
    report.describe(&map, &prior);
    // Findings: each inspected object, what it is, where, the robot and the VLM's words.
    assert_eq!(report.findings.len(), 2);
    let barrel = &report.findings[0];
    assert_eq!(barrel.object, BARREL);
    assert_eq!(barrel.label, "chemical barrel");
    assert_eq!(barrel.robot, "spot_1");
    assert_eq!(barrel.query, QUERY);
    assert!(barrel.answer.contains("condition: leaking"));
    assert_eq!(barrel.seen_from, ["uav_1_b1_road_40_from_uav"]);
    let p = barrel.position.unwrap();
    assert!(
        (p[0] - 45.0).abs() < 10.0 && (p[1] - 100.0).abs() < 10.0,
        "{p:?}"
    );
    // What was mapped: the UAV's flight, the Husky's region, and the objects found.
    let mapped: Vec<(&str, &str)> = report
        .mapped
        .iter()
        .map(|m| (m.robot.as_str(), m.target.as_str()))
        .collect();
    assert_eq!(
        mapped,
        [
            ("uav_1", "(45, 100)"),
            ("husky_1", "terrain_1"),
            ("jackal_1", "ground_3")
        ]
    );
    assert_eq!(report.discoveries.len(), 15);
    assert_eq!(report.new_regions, 59);
    // Failures with their reasons; the retried one says so; the one never run says why.
    assert_eq!(report.failures.len(), 2);
    assert_eq!(
        report.failures[0].reason,
        "path between ground_2 and ground_3 was blocked"
    );
    assert_eq!(report.failures[0].retried_by, Some(6));
    assert_eq!(
        report.failures[1].reason,
        "never dispatched before the mission ended"
    );
    // The text a person reads says all of it.
    let text = report.render();
    eprintln!("{text}");
    for needle in [
        "Findings (2 inspected):",
        &format!("- chemical barrel ({BARREL}) at (4"),
        "seen from uav_1_b1_road_40_from_uav: spot_1 asked \"signs of chemical leakage",
        "and saw \"chemical barrel: a blue 55-gallon drum",
        &format!("- person ({PERSON})"),
        "Mapped: the map grew from 5 to 64 regions and from 0 to 15 objects.",
        "- husky_1 ugv_map_region terrain_1: \"terrain_1: no objects in view\"",
        "- objects found: ",
        "Not done:",
        "- #1 ugv_navigate(region_node='ground_3', ugv_type='jackal') on jackal_1: path between ground_2 and ground_3 was blocked (retried as #6, which succeeded)",
        "- #7 ugv_map_region(region_node='terrain_2', ugv_type='husky'): never dispatched before the mission ended",
        "answer: planner's answer",
    ] {
        assert!(text.contains(needle), "{needle:?} missing from:\n{text}");
    }
    // The JSON: the old keys and the new ones.
    let json = serde_json::to_value(&report).unwrap();
    for key in [
        "answer",
        "subtasks",
        "map",
        "findings",
        "mapped",
        "discoveries",
        "failures",
        "summary",
    ] {
        assert!(json.get(key).is_some(), "{key}");
    }
    assert_eq!(json["findings"][0]["robot"], "spot_1");
    assert_eq!(json["failures"][1]["state"], "pending");
}

#[test]
fn the_report_map_names_what_the_report_talks_about() {
    let prior = parse_prior_map(PRIOR).unwrap();
    let map = parse_prior_map(DEMO_MAP).unwrap();
    let mut report = finished_mission();
    report.describe(&map, &prior);
    let notes = report.notes();
    assert_eq!(notes.get(BARREL), Some(&NodeNote::Inspected));
    assert_eq!(notes.get("terrain_1"), Some(&NodeNote::Mapped));
    // The blocked drive was retried and succeeded: its target is mapped, not failed.
    assert_eq!(notes.get("ground_3"), Some(&NodeNote::Mapped));
    let tracks = BTreeMap::from([("spot_1".to_string(), vec![[0.0, 0.0], [44.0, 98.0]])]);
    let d = mapping::viz::report_drawing(&mapping::viz::ReportMapInput {
        map: &map,
        prior: &prior,
        tracks: &tracks,
        notes: &notes,
        size: 1000,
    });
    for name in [BARREL, PERSON, "terrain_1", "ground_3", "spot_1"] {
        assert!(d.labels.iter().any(|l| l == name), "{name} not labelled");
    }
    assert!(d.legend.iter().any(|e| e.text == "inspected object"));
    assert!(d.scale_bar_m > 0.0);
    let img = render_png(&map, &prior, &tracks, &notes, 1000);
    assert_eq!(img.dimensions(), (d.width, d.height));
    assert!(img.pixels().any(|p| p.0 == INSPECTED));
    assert!(img.pixels().filter(|p| p.0 == PLATE_TEXT).count() > 500);
}
