//! A whole mission against scripted agents (no network): the triage mission runs rounds,
//! a silent robot's subtask fails with that reason instead of passing as success, the
//! basestation is killed mid-mission and resumes from its log without dispatching a
//! subtask twice, and the mission ends with an answer.

mod common;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use basestation::event_log::{self, EventLog};
use basestation::mission::{Event, EventSink, Mission, MissionConfig, SubtaskState};
use basestation::offline::OfflinePlanner;
use basestation::team::parse_team;
use behaviors::Outcome;
use protocol::to_agent;
use protocol::to_basestation::{self, DeltaEnvelope, OutcomeReport};
use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, parse_prior_map};

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

/// Scripted agents: each runs its queue, finishing a subtask 20 s after receiving it; the
/// silent robot never answers after its first subtask.
struct Agents {
    queues: BTreeMap<String, Vec<(u64, String, f64)>>,
    outcome_seq: BTreeMap<String, u64>,
    delta_seq: BTreeMap<String, u64>,
    silent: &'static str,
    seen_ids: Vec<u64>,
}

impl Agents {
    fn take(&mut self, now: f64, messages: Vec<(String, to_agent::Message)>) {
        for (robot, message) in messages {
            if let to_agent::Message::Subtask(s) = message {
                assert!(
                    !self.seen_ids.contains(&s.id)
                        || self.queues.values().flatten().any(|q| q.0 == s.id),
                    "subtask {} dispatched twice",
                    s.id
                );
                if !self.seen_ids.contains(&s.id) {
                    self.seen_ids.push(s.id);
                    self.queues
                        .entry(robot)
                        .or_default()
                        .push((s.id, s.call, now + 20.0));
                }
            }
        }
    }

    /// Messages the agents send at `now`.
    fn tick(&mut self, now: f64) -> Vec<to_basestation::Message> {
        let mut out = Vec::new();
        for (robot, queue) in &mut self.queues {
            if robot == self.silent {
                continue;
            }
            out.push(common::queue_heartbeat(robot, now, queue));
            let Some(&(id, ref call, due)) = queue.first() else {
                continue;
            };
            if now < due {
                continue;
            }
            // The jackal discovers a person on its way; the UAV a road region.
            let mut add = |ops: Vec<DeltaOp>| {
                let seq = self.delta_seq.entry(robot.clone()).or_default();
                *seq += 1;
                let mut batch = DeltaBatch::new(robot.clone(), *seq, now);
                batch.ops = ops;
                out.push(to_basestation::Message::Deltas(DeltaEnvelope {
                    batch,
                    created_unix_ns: 0,
                    subtask: Some(id),
                }));
            };
            if robot == "jackal_1" && call.starts_with("ugv_navigate") {
                add(vec![
                    DeltaOp::AddNodes(vec![Node::object("discovered_person_0", -3.2, 24.2)]),
                    DeltaOp::AddConnections(vec![Connection::new(
                        "discovered_person_0",
                        "ground_2",
                    )]),
                    DeltaOp::UpdateRobotLocation {
                        robot: None,
                        region: Some("ground_3".into()),
                    },
                ]);
            }
            if robot == "uav_1" {
                let mut road = Node::region("road_1_from_uav", 35.4, 54.4);
                road.description = Some("from_uav".into());
                add(vec![DeltaOp::AddNodes(vec![road])]);
            }
            let mut outcome = Outcome::success(id, robot, call);
            if call.starts_with("ugv_inspect") {
                outcome.answer = Some("a person is lying on the ground, conscious".into());
            }
            let seq = self.outcome_seq.entry(robot.clone()).or_default();
            *seq += 1;
            out.push(to_basestation::Message::Outcome(OutcomeReport::new(
                *seq, now, outcome,
            )));
            queue.remove(0);
        }
        out
    }
}

#[test]
fn triage_mission_with_silence_restart_and_answer() {
    let dir = std::env::temp_dir().join(format!("mission-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let log_path = dir.join("mission.jsonl");
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let mut config = MissionConfig::new(MISSION);
    config.silence_s = 30.0;
    let mut mission =
        event_log::resume(config.clone(), team.clone(), prior.clone(), &log_path).unwrap();
    let mut agents = Agents {
        queues: BTreeMap::new(),
        outcome_seq: BTreeMap::new(),
        delta_seq: BTreeMap::new(),
        silent: "husky_1",
        seen_ids: Vec::new(),
    };
    let mut planner = OfflinePlanner::default();
    let mut now = 0.0;
    let mut restarted = false;
    while mission.answer().is_none() && now < 2000.0 {
        let sent = mission.step(now, &mut planner).unwrap();
        agents.take(now, sent);
        for message in agents.tick(now) {
            let replies = mission.receive(now, message).unwrap();
            agents.take(now, replies);
        }
        now += 5.0;
        if now >= 60.0 && !restarted {
            // Kill the basestation and start it again from its log.
            drop(mission);
            mission =
                event_log::resume(config.clone(), team.clone(), prior.clone(), &log_path).unwrap();
            restarted = true;
        }
    }
    let answer = mission
        .answer()
        .expect("the mission ends with an answer")
        .to_string();
    eprintln!("answer after {now} s: {answer}");
    for line in mission.outcome_lines() {
        eprintln!("  {line}");
    }
    let husky = mission
        .subtasks()
        .iter()
        .find(|s| s.call.to_string().contains("husky"))
        .unwrap();
    match &husky.state {
        SubtaskState::Done(o) => {
            assert!(!o.success);
            assert!(
                o.reason
                    .as_ref()
                    .unwrap()
                    .to_string()
                    .contains("no heartbeat or outcome"),
                "{o:?}"
            );
        }
        other => panic!("husky subtask not failed: {other:?}"),
    }
    assert!(mission.subtasks().iter().any(|s| {
        s.call
            .to_string()
            .starts_with("ugv_inspect(object_node='discovered_person_0'")
    }));
    assert!(mission.subtasks().iter().any(|s| s.call.to_string()
        == "ugv_explore_to_node(region_node='road_1_from_uav', ugv_type='spot')"));
    assert!(
        answer.contains("a person is lying on the ground"),
        "{answer}"
    );
    let mut ids = agents.seen_ids.clone();
    ids.sort();
    ids.dedup();
    assert_eq!(
        ids.len(),
        agents.seen_ids.len(),
        "no subtask dispatched twice"
    );
    assert!(mission.map().contains("discovered_person_0"));
}

/// A log that fails its appends while `failing` is set (a full disk), writing through to a
/// real event log otherwise.
struct FlakyLog {
    log: EventLog,
    failing: Arc<AtomicBool>,
}

impl EventSink for FlakyLog {
    fn append(&mut self, event: &Event) -> std::io::Result<()> {
        if self.failing.load(Ordering::SeqCst) {
            return Err(std::io::Error::other("no space left on device"));
        }
        EventSink::append(&mut self.log, event)
    }
}

#[test]
fn an_event_the_log_refuses_is_not_applied() {
    let dir = std::env::temp_dir().join(format!("mission-flaky-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mission.jsonl");
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let config = MissionConfig::new(MISSION);
    let failing = Arc::new(AtomicBool::new(false));
    let (log, _) = EventLog::open(&path).unwrap();
    let sink = FlakyLog {
        log,
        failing: failing.clone(),
    };
    let mut mission = Mission::new(
        config.clone(),
        team.clone(),
        prior.clone(),
        Some(Box::new(sink)),
    );
    let mut planner = OfflinePlanner::default();
    // The first round is planned and dispatched while the log works.
    let sent = mission.step(0.0, &mut planner).unwrap();
    let (robot, first) = sent
        .iter()
        .find_map(|(r, m)| match m {
            to_agent::Message::Subtask(s) => Some((r.clone(), s.clone())),
            _ => None,
        })
        .expect("round 1 dispatches a subtask");
    // The disk fills: an outcome and a planning step cannot be recorded.
    failing.store(true, Ordering::SeqCst);
    let outcome = Outcome::success(first.id, &robot, &first.call);
    let error = mission
        .receive(
            10.0,
            to_basestation::Message::Outcome(OutcomeReport::new(1, 10.0, outcome)),
        )
        .expect_err("the caller learns that the outcome was not recorded");
    assert!(
        error.to_string().contains("inbound event not recorded")
            && error.to_string().contains("no space left"),
        "{error}"
    );
    let state = |m: &Mission| {
        m.subtasks()
            .iter()
            .find(|s| s.id == first.id)
            .map(|s| s.state.clone())
    };
    assert!(
        matches!(state(&mission), Some(SubtaskState::Dispatched { .. })),
        "an unrecorded outcome must not finish the subtask: {:?}",
        state(&mission)
    );
    // Nor does a step dispatch what it cannot record.
    let dispatched = |m: &Mission| {
        m.subtasks()
            .iter()
            .filter(|s| matches!(s.state, SubtaskState::Dispatched { .. }))
            .count()
    };
    let before = dispatched(&mission);
    assert!(mission.step(10.0, &mut planner).is_err() || dispatched(&mission) == before);
    assert_eq!(dispatched(&mission), before);
    // What the mission holds is exactly what the log replays to.
    failing.store(false, Ordering::SeqCst);
    drop(mission);
    let resumed = event_log::resume(config, team, prior, &path).unwrap();
    assert!(matches!(
        state(&resumed),
        Some(SubtaskState::Dispatched { .. })
    ));
    assert_eq!(dispatched(&resumed), before);
}
