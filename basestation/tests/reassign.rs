//! Failed and lost work against scripted agents (no network):
//!
//! - the paper's triage team, whose only rugged robot (the Husky) goes silent on terrain_1:
//!   the offline planner gives the rough-terrain work to nobody else and the answer lists it
//!   as not done;
//! - a ready subtask that only a presumed-failed robot could take fails (instead of
//!   waiting forever) and the planner gets it back as a failure;
//! - a subtask lost when its agent restarts is replaced by a new subtask with a new id,
//!   while one whose outcome survives the restart (durable outbox) is not, and one the agent
//!   never got (same boot) is sent again with the same id. No id ever starts twice;
//! - a subtask no robot can reach (its region has no path) fails after `unreachable_s` and
//!   the planner gets it back as a failure.

use std::collections::{BTreeMap, BTreeSet};

use basestation::event_log;
use basestation::mission::{Mission, MissionConfig, PlanRequest, Planner, SubtaskState};
use basestation::offline::OfflinePlanner;
use basestation::plan::PlannerOutput;
use basestation::team::parse_team;
use behaviors::Outcome;
use protocol::Stream;
use protocol::to_agent;
use protocol::to_basestation::{self, AgentState, Heartbeat, OutcomeReport, Pose2};
use semantic_map::parse_prior_map;

const PRIOR: &str = include_str!("../../maps/triage_prior.json");
const MISSION: &str = "I got reports of a chemical barrel near people around (45, 100) and terrain 1. Establish comms in a central northern location, map the area, and report findings. Use the Spot to map UAV-discovered regions.";
const TEAM: &str = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";

/// One scripted agent: runs its queue, 20 s a subtask; outcomes stay in its "outbox" until
/// acknowledged (they survive a restart, the queue and the seen ids do not).
#[derive(Default)]
struct Bot {
    boot: u64,
    queue: Vec<(u64, String, f64)>,
    seen: BTreeSet<u64>,
    outcome_seq: u64,
    unacked: Vec<OutcomeReport>,
    /// Never speaks again once it got a subtask.
    stalls: bool,
    stalled: bool,
    /// Drops the next subtask message (a lost publication).
    drop_next: bool,
    /// Its outcome publications are lost until it restarts (they stay in its outbox).
    mute_outcomes: bool,
    /// Subtasks whose call contains this fail (blocked).
    fails_on: Option<&'static str>,
}

struct Team {
    bots: BTreeMap<String, Bot>,
    /// Every (robot, boot, subtask id) that started to run.
    started: Vec<(String, u64, u64)>,
}

impl Team {
    fn new() -> Team {
        let bots = ["spot_1", "husky_1", "jackal_1", "uav_1"]
            .into_iter()
            .map(|n| {
                (
                    n.to_string(),
                    Bot {
                        boot: 1,
                        ..Bot::default()
                    },
                )
            })
            .collect();
        Team {
            bots,
            started: Vec::new(),
        }
    }

    fn take(&mut self, now: f64, messages: Vec<(String, to_agent::Message)>) {
        for (robot, message) in messages {
            let bot = self.bots.get_mut(&robot).unwrap();
            if bot.stalled {
                continue;
            }
            match message {
                to_agent::Message::Subtask(s) => {
                    if bot.drop_next {
                        bot.drop_next = false;
                        continue;
                    }
                    if bot.seen.insert(s.id) {
                        self.started.push((robot.clone(), bot.boot, s.id));
                        bot.queue.push((s.id, s.call, now + 20.0));
                        if bot.stalls {
                            bot.stalled = true;
                        }
                    }
                }
                to_agent::Message::Ack(a) if a.stream == Stream::Outcomes => {
                    bot.unacked.retain(|r| r.seq > a.up_to);
                }
                _ => {}
            }
        }
    }

    /// A restart: the queue and the seen ids are gone, the outbox stays.
    fn restart(&mut self, robot: &str) {
        let bot = self.bots.get_mut(robot).unwrap();
        bot.boot += 1;
        bot.queue.clear();
        bot.seen.clear();
        bot.mute_outcomes = false;
    }

    fn tick(&mut self, now: f64) -> Vec<to_basestation::Message> {
        let mut out = Vec::new();
        for (robot, bot) in &mut self.bots {
            if bot.stalled {
                continue;
            }
            if let Some(&(id, ref call, due)) = bot.queue.first()
                && now >= due
            {
                let mut outcome = match bot.fails_on {
                    Some(f) if call.contains(f) => Outcome::failure(
                        id,
                        robot,
                        call,
                        behaviors::FailureReason::Blocked {
                            from: "ground_1".into(),
                            to: f.into(),
                        },
                    ),
                    _ => Outcome::success(id, robot, call),
                };
                if call.starts_with("ugv_inspect") || call.starts_with("ugv_map_region") {
                    outcome.answer = Some(format!("{call} looked fine"));
                }
                bot.outcome_seq += 1;
                bot.unacked
                    .push(OutcomeReport::new(bot.outcome_seq, now, outcome));
                bot.queue.remove(0);
            }
            for r in bot.unacked.iter().filter(|_| !bot.mute_outcomes) {
                out.push(to_basestation::Message::Outcome(r.clone()));
            }
            out.push(to_basestation::Message::Heartbeat(Heartbeat {
                robot: robot.clone(),
                boot: bot.boot,
                stamp: now,
                pose: Pose2::default(),
                region: None,
                state: if bot.queue.is_empty() {
                    AgentState::Idle
                } else {
                    AgentState::Busy
                },
                subtask: bot.queue.first().map(|q| q.0),
                call: None,
                progress: 0.5,
                queued: bot.queue.len().saturating_sub(1) as u32,
                last_delta_seq: 0,
                unacked: [0, bot.unacked.len() as u64],
            }));
        }
        out
    }

    fn assert_no_id_started_twice(&self) {
        let mut ids: Vec<u64> = self.started.iter().map(|s| s.2).collect();
        ids.sort();
        let n = ids.len();
        ids.dedup();
        assert_eq!(
            ids.len(),
            n,
            "a subtask id started twice: {:?}",
            self.started
        );
    }
}

/// Runs the mission until it answers (or `until` s), calling `hook` before each step.
fn run(
    mission: &mut Mission,
    planner: &mut dyn Planner,
    team: &mut Team,
    until: f64,
    mut hook: impl FnMut(f64, &mut Team, &Mission),
) -> f64 {
    let mut now = 0.0;
    while mission.answer().is_none() && now < until {
        // The agents report in first (as `basestation run` waits for the team).
        hook(now, team, mission);
        for message in team.tick(now) {
            let replies = mission.receive(now, message).unwrap();
            team.take(now, replies);
        }
        let sent = mission.step(now, planner).unwrap();
        team.take(now, sent);
        now += 5.0;
    }
    now
}

fn config() -> MissionConfig {
    let mut config = MissionConfig::new(MISSION);
    config.silence_s = 30.0;
    config
}

fn temp_log(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("reassign-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("mission.jsonl")
}

#[test]
fn the_only_rugged_robot_stalls_and_its_rough_terrain_work_is_reported_not_done() {
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let mut mission = Mission::new(config(), team, prior, None);
    let mut bots = Team::new();
    bots.bots.get_mut("husky_1").unwrap().stalls = true;
    let mut planner = OfflinePlanner::default();
    let end = run(&mut mission, &mut planner, &mut bots, 2000.0, |_, _, _| {});
    let answer = mission.answer().expect("the mission ends").to_string();
    eprintln!("answer after {end} s: {answer}");
    let terrain: Vec<_> = mission
        .subtasks()
        .iter()
        .filter(|s| s.call.target_node() == Some("terrain_1"))
        .collect();
    assert_eq!(terrain.len(), 1, "terrain_1 work re-planned: {terrain:?}");
    match &terrain[0].state {
        SubtaskState::Done(o) => assert!(
            !o.success
                && o.reason
                    .as_ref()
                    .unwrap()
                    .to_string()
                    .contains("no heartbeat"),
            "{o:?}"
        ),
        other => panic!("{other:?}"),
    }
    assert!(
        answer.contains("Not done (cannot be reassigned)")
            && answer.contains("no responsive robot can traverse the rough terrain of terrain_1")
            && answer.contains("husky_1 presumed failed"),
        "{answer}"
    );
    // No work went to the presumed-failed Husky after its silence.
    assert_eq!(
        bots.started.iter().filter(|s| s.0 == "husky_1").count(),
        1,
        "{:?}",
        bots.started
    );
    bots.assert_no_id_started_twice();
}

/// An LLM-like planner that names the Husky again after it went silent.
struct Stubborn {
    requests: Vec<(usize, Vec<String>, Vec<String>)>,
}

impl Planner for Stubborn {
    fn plan(&mut self, r: &PlanRequest) -> PlannerOutput {
        self.requests
            .push((r.round, r.failed.clone(), r.unavailable.clone()));
        let tasks: Vec<&str> = match r.round {
            0 => vec!["ugv_navigate(region_node='ground_2', ugv_type='husky')"],
            1 => vec!["ugv_map_region(region_node='terrain_1', ugv_type='husky')"],
            _ => vec![],
        };
        PlannerOutput {
            tasks: tasks.into_iter().map(String::from).collect(),
            mission_answer: if r.round >= 2 && r.running == 0 {
                format!("ended; failed: {}", r.failed.join("; "))
            } else {
                String::new()
            },
            is_extended: r.round > 0,
            ..PlannerOutput::default()
        }
    }
}

#[test]
fn a_ready_subtask_only_a_presumed_failed_robot_can_take_fails_and_is_replanned() {
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let log = temp_log("unassignable");
    let mut mission = event_log::resume(config(), team.clone(), prior.clone(), &log).unwrap();
    let mut bots = Team::new();
    bots.bots.get_mut("husky_1").unwrap().stalls = true;
    let mut planner = Stubborn {
        requests: Vec::new(),
    };
    let end = run(&mut mission, &mut planner, &mut bots, 1000.0, |_, _, _| {});
    let answer = mission.answer().expect("the mission ends").to_string();
    eprintln!("answer after {end} s: {answer}");
    let map_region = mission
        .subtasks()
        .iter()
        .find(|s| s.call.to_string().starts_with("ugv_map_region"))
        .unwrap();
    let reason = match &map_region.state {
        SubtaskState::Done(o) if !o.success => o.reason.as_ref().unwrap().to_string(),
        other => panic!("not failed: {other:?}"),
    };
    assert!(
        reason.contains("no responsive robot can run it")
            && reason.contains("presumed failed: husky_1"),
        "{reason}"
    );
    // Round 3 saw it among the failures, with the Husky presumed failed.
    let (_, failed, unavailable) = planner.requests.last().unwrap();
    assert!(
        failed.iter().any(|f| f.starts_with("ugv_map_region")),
        "{failed:?}"
    );
    assert_eq!(unavailable, &vec!["husky_1".to_string()]);
    assert!(answer.contains("ugv_map_region"), "{answer}");
    // It was never sent.
    let map_region_id = map_region.id;
    assert!(!bots.started.iter().any(|s| s.2 == map_region_id));
    // The failure is in the log: a resumed mission has the same state.
    drop(mission);
    let resumed = event_log::resume(config(), team, prior, &log).unwrap();
    let again = resumed
        .subtasks()
        .iter()
        .find(|s| s.id == map_region_id)
        .unwrap();
    assert!(matches!(&again.state, SubtaskState::Done(o) if !o.success));
}

/// The Jackal's first subtask at the moment of `restart_at`: running (lost) or just finished
/// with its outcome not yet acknowledged (kept).
fn jackal_restart(restart_at: f64, drop_first: bool, mute: bool) -> (Mission, Team, String) {
    let team = parse_team(TEAM).unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let log = temp_log(&format!("restart-{restart_at}-{drop_first}-{mute}"));
    let mut mission = event_log::resume(config(), team, prior, &log).unwrap();
    let mut bots = Team::new();
    bots.bots.get_mut("jackal_1").unwrap().drop_next = drop_first;
    bots.bots.get_mut("jackal_1").unwrap().mute_outcomes = mute;
    let mut planner = OfflinePlanner::default();
    let mut restarted = false;
    run(
        &mut mission,
        &mut planner,
        &mut bots,
        2000.0,
        |now, bots, _| {
            if now >= restart_at && !restarted {
                bots.restart("jackal_1");
                restarted = true;
            }
        },
    );
    assert!(mission.answer().is_some(), "the mission did not end");
    bots.assert_no_id_started_twice();
    (mission, bots, std::fs::read_to_string(&log).unwrap())
}

fn events<'a>(log: &'a str, kind: &'a str) -> impl Iterator<Item = serde_json::Value> + 'a {
    log.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(move |e| e["event"] == kind)
}

#[test]
fn a_subtask_lost_in_an_agent_restart_is_replaced_by_a_new_id() {
    // The Jackal's navigation is sent at t=0 and would finish at t=20; it restarts at t=10.
    let (mission, bots, log) = jackal_restart(10.0, false, false);
    let lost: Vec<_> = events(&log, "lost").collect();
    assert_eq!(lost.len(), 1, "{log}");
    let (old, new) = (
        lost[0]["subtask"].as_u64().unwrap(),
        lost[0]["replacement"].as_u64().unwrap(),
    );
    assert_ne!(old, new);
    let call = |id: u64| {
        mission
            .subtasks()
            .iter()
            .find(|s| s.id == id)
            .unwrap()
            .call
            .to_string()
    };
    assert_eq!(call(old), call(new));
    assert!(call(old).starts_with("ugv_navigate(region_node='ground_3'"));
    assert!(matches!(
        &mission.subtasks().iter().find(|s| s.id == new).unwrap().state,
        SubtaskState::Done(o) if o.success
    ));
    // The old id started in boot 1 only, the new one after the restart.
    assert!(bots.started.contains(&("jackal_1".into(), 1, old)));
    assert!(
        bots.started
            .iter()
            .any(|s| s.2 == new && !(s.0 == "jackal_1" && s.1 == 1))
    );
    // Each id dispatched once in the log, and the lost one is no failure to re-plan.
    let mut ids: Vec<u64> = events(&log, "dispatched")
        .map(|e| e["subtask"].as_u64().unwrap())
        .collect();
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n);
    assert!(
        !mission
            .subtasks()
            .iter()
            .any(|s| s.id != new && s.id != old && s.call.to_string().contains("ground_3"))
    );
}

#[test]
fn an_outcome_kept_across_a_restart_is_not_lost_work() {
    // The navigation finishes at t=20, but its outcome does not get through; the agent
    // restarts at t=40 and its outbox sends the outcome again. Its heartbeats said an outcome
    // was unacknowledged, so the subtask was not taken for lost meanwhile.
    let (mission, _, log) = jackal_restart(40.0, false, true);
    assert_eq!(events(&log, "lost").count(), 0, "{log}");
    let nav: Vec<_> = mission
        .subtasks()
        .iter()
        .filter(|s| s.call.to_string().contains("ground_3"))
        .collect();
    assert_eq!(nav.len(), 1);
    assert!(matches!(&nav[0].state, SubtaskState::Done(o) if o.success));
}

#[test]
fn a_subtask_the_agent_never_got_is_sent_again_with_the_same_id() {
    let (mission, bots, log) = jackal_restart(f64::INFINITY, true, false);
    assert_eq!(events(&log, "lost").count(), 0, "{log}");
    assert!(mission.redelivered() >= 1);
    let nav = mission
        .subtasks()
        .iter()
        .find(|s| s.call.to_string().contains("ground_3"))
        .unwrap();
    assert!(matches!(&nav.state, SubtaskState::Done(o) if o.success));
    assert!(bots.started.contains(&("jackal_1".into(), 1, nav.id)));
}

#[test]
fn a_reassigned_subtask_that_fails_too_is_reported_not_done() {
    // The Spot is rugged here, so the stalled Husky's terrain_1 work goes to it; it fails.
    let team = parse_team(&format!(
        "{TEAM} The Spot is legged and can traverse rough terrain."
    ))
    .unwrap();
    let prior = parse_prior_map(PRIOR).unwrap();
    let mut mission = Mission::new(config(), team, prior, None);
    let mut bots = Team::new();
    bots.bots.get_mut("husky_1").unwrap().stalls = true;
    bots.bots.get_mut("spot_1").unwrap().fails_on = Some("terrain_1");
    let mut planner = OfflinePlanner::default();
    run(&mut mission, &mut planner, &mut bots, 2000.0, |_, _, _| {});
    let answer = mission.answer().expect("the mission ends").to_string();
    eprintln!("answer: {answer}");
    let on_terrain: Vec<String> = mission
        .subtasks()
        .iter()
        .filter(|s| s.call.target_node() == Some("terrain_1"))
        .map(|s| s.call.to_string())
        .collect();
    assert_eq!(
        on_terrain,
        [
            "ugv_map_region(region_node='terrain_1', ugv_type='husky')",
            "ugv_map_region(region_node='terrain_1', ugv_type='spot')"
        ]
    );
    assert!(
        answer.contains(
            "`ugv_map_region(region_node='terrain_1', ugv_type='husky')`: its retry `ugv_map_region(region_node='terrain_1', ugv_type='spot')` failed as well"
        ),
        "{answer}"
    );
    bots.assert_no_id_started_twice();
}

/// A planner that sends a robot to a region no path leads to, then ends with what failed.
struct ToTheIsland {
    requests: Vec<(usize, Vec<String>)>,
}

impl Planner for ToTheIsland {
    fn plan(&mut self, r: &PlanRequest) -> PlannerOutput {
        self.requests.push((r.round, r.failed.clone()));
        let tasks = match r.round {
            0 => vec!["ugv_navigate(region_node='island_1')".to_string()],
            _ => vec![],
        };
        PlannerOutput {
            tasks,
            mission_answer: if r.round >= 1 && r.running == 0 {
                format!("ended; failed: {}", r.failed.join("; "))
            } else {
                String::new()
            },
            is_extended: r.round > 0,
            ..PlannerOutput::default()
        }
    }
}

#[test]
fn a_subtask_no_robot_can_reach_fails_after_the_bound_and_reaches_the_planner() {
    assert_eq!(
        MissionConfig::new(MISSION).unreachable_s,
        300.0,
        "the documented default"
    );
    let team = parse_team(TEAM).unwrap();
    let mut prior: serde_json::Value = serde_json::from_str(PRIOR).unwrap();
    prior["regions"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"name": "island_1", "coords": [200, -200]}));
    let prior = parse_prior_map(&prior.to_string()).unwrap();
    let mut config = config();
    config.unreachable_s = 60.0;
    let mut mission = Mission::new(config, team, prior, None);
    let mut bots = Team::new();
    let mut planner = ToTheIsland {
        requests: Vec::new(),
    };
    let end = run(&mut mission, &mut planner, &mut bots, 1000.0, |_, _, _| {});
    let answer = mission.answer().expect("the mission ends").to_string();
    let island = mission
        .subtasks()
        .iter()
        .find(|s| s.call.target_node() == Some("island_1"))
        .unwrap();
    let reason = match &island.state {
        SubtaskState::Done(o) if !o.success => o.reason.as_ref().unwrap().to_string(),
        other => panic!("not failed: {other:?}"),
    };
    assert!(
        reason.contains("no robot could reach it for 60 s"),
        "{reason}"
    );
    assert!(reason.contains("island_1 is unreachable"), "{reason}");
    // Never sent; failed within the bound plus one step of the loop (5 s), then re-planned.
    assert!(!bots.started.iter().any(|s| s.2 == island.id));
    assert!(end <= 60.0 + 3.0 * 5.0, "the mission ended at {end} s");
    let (_, failed) = planner.requests.last().unwrap();
    assert!(failed.iter().any(|f| f.contains("island_1")), "{failed:?}");
    assert!(answer.contains("island_1"), "{answer}");
}
