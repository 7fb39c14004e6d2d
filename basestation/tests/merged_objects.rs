//! Two robots that map one physical object each name it themselves; the planner reads the
//! map with same-object nodes merged, so the object is inspected once, not once per robot
//! (with the map as it is, the offline planner inspected `husky_1_b1_person_0` and
//! `jackal_1_b1_person_0`).

mod common;

use std::collections::BTreeMap;

use basestation::event_log;
use basestation::mission::MissionConfig;
use basestation::offline::OfflinePlanner;
use basestation::team::parse_team;
use behaviors::Outcome;
use protocol::to_agent;
use protocol::to_basestation::{self, DeltaEnvelope, OutcomeReport};
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, parse_prior_map};

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const MISSION: &str = "Find the people around ground 2 and inspect each person.";
const TEAM: &str = "You have one Clearpath Husky and one Clearpath Jackal.";

/// The person both robots see on their first drive, where each robot's tracker put it
/// (0.4 m apart: one object to the same-object rule's 1.5 m gate).
fn person(robot: &str, x: f64, y: f64) -> Node {
    let mut n = Node::object(format!("{robot}_b1_person_0"), x, y);
    n.label = "person".into();
    n.robot = Some(robot.into());
    n
}

#[test]
fn one_person_seen_by_two_robots_is_inspected_once() {
    let dir = std::env::temp_dir().join(format!("merged-objects-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let config = MissionConfig::new(MISSION);
    let mut mission = event_log::resume(config, team, prior, &dir.join("mission.jsonl")).unwrap();
    let mut planner = OfflinePlanner::default();
    // Each robot finishes a subtask 20 s after it arrived.
    let mut queues: BTreeMap<String, Vec<(u64, String, f64)>> = BTreeMap::new();
    // Deltas and outcomes are two streams, each numbered from 1 per robot.
    let mut delta_seq: BTreeMap<String, u64> = BTreeMap::new();
    let mut outcome_seq: BTreeMap<String, u64> = BTreeMap::new();
    let mut reported: Vec<String> = Vec::new();
    let mut now = 0.0;
    while mission.answer().is_none() && now < 1500.0 {
        let mut inbox = mission.step(now, &mut planner).unwrap();
        let mut replies = Vec::new();
        for robot in ["husky_1", "jackal_1"] {
            let queue = queues.entry(robot.into()).or_default();
            replies.push(common::queue_heartbeat(robot, now, queue));
            let Some((id, call, due)) = queue.first().cloned() else {
                continue;
            };
            if now < due {
                continue;
            }
            queue.remove(0);
            // The first subtask to finish: both robots have seen the person by now, each
            // through its own tracker, and each sends its node.
            if reported.is_empty() {
                for (who, at) in [("jackal_1", (-3.2, 24.2)), ("husky_1", (-3.5, 24.45))] {
                    reported.push(who.into());
                    let s = delta_seq.entry(who.into()).or_default();
                    *s += 1;
                    let mut batch = DeltaBatch::new(who.to_string(), *s, now);
                    batch.ops = vec![
                        DeltaOp::AddNodes(vec![person(who, at.0, at.1)]),
                        DeltaOp::AddConnections(vec![Connection::new(
                            format!("{who}_b1_person_0"),
                            "ground_2",
                        )]),
                    ];
                    replies.push(to_basestation::Message::Deltas(DeltaEnvelope {
                        batch,
                        created_unix_ns: 0,
                        subtask: (who == robot).then_some(id),
                    }));
                }
            }
            let mut outcome = Outcome::success(id, robot, &call);
            if call.starts_with("ugv_inspect") {
                outcome.answer = Some("one person, sitting, conscious".into());
            }
            let s = outcome_seq.entry(robot.into()).or_default();
            *s += 1;
            replies.push(to_basestation::Message::Outcome(OutcomeReport::new(
                *s, now, outcome,
            )));
        }
        for message in replies {
            inbox.extend(mission.receive(now, message).unwrap());
        }
        for (robot, message) in inbox {
            if let to_agent::Message::Subtask(s) = message
                && !queues.values().flatten().any(|q| q.0 == s.id)
            {
                queues
                    .entry(robot)
                    .or_default()
                    .push((s.id, s.call, now + 20.0));
            }
        }
        now += 5.0;
    }
    let calls: Vec<String> = mission
        .subtasks()
        .iter()
        .map(|s| s.call.to_string())
        .collect();
    eprintln!("after {now} s: {calls:#?}");
    for o in mission.map().objects() {
        eprintln!("object {} ({}) by {:?}", o.name, o.label, o.robot);
    }
    assert!(
        mission.map().contains("husky_1_b1_person_0")
            && mission.map().contains("jackal_1_b1_person_0"),
        "both robots' nodes are in the map (the merge is the planner's view)"
    );
    let inspections: Vec<&String> = calls
        .iter()
        .filter(|c| c.starts_with("ugv_inspect") && c.contains("_b1_person_0"))
        .collect();
    assert_eq!(
        inspections.len(),
        1,
        "one inspection of the one person: {inspections:?}"
    );
}
