//! The agent core's handling of the basestation's messages, in process: acknowledgements
//! empty the outbox, a restart resends what was not acknowledged, snapshot requests, resend
//! requests, a replacement map keeps the agent's own unacknowledged batches, bad bytes.

use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use protocol::to_agent::{self, Ack, Mode, Subtask};
use protocol::to_basestation;
use protocol::{Stream, Topic};

fn setup(dir: &std::path::Path) -> (Agent, SimRobot) {
    setup_robot(dir, "spot_1")
}

/// The agent of `profiles/agents/<name>.json` on the outpost world, its state in `dir`.
fn setup_robot(dir: &std::path::Path, name: &str) -> (Agent, SimRobot) {
    let root = env!("CARGO_MANIFEST_DIR");
    let spec = sim::WorldSpec::load(&format!("{root}/worlds/outpost.json")).unwrap();
    let prior = sim::truth_map(&spec).unwrap();
    let p = AgentProfile::load(std::path::Path::new(&format!(
        "{root}/../profiles/agents/{name}.json"
    )))
    .unwrap();
    let robot = SimRobot::new(sim::World::new(spec, 1), &p, p.sim_start.unwrap()).unwrap();
    let agent = Agent::new(p, prior, dir, Timing::default()).unwrap();
    (agent, robot)
}

fn decoded(agent: &mut Agent) -> Vec<to_basestation::Message> {
    agent
        .take_outgoing()
        .into_iter()
        .map(|(key, bytes)| {
            let m = to_basestation::decode(&bytes).unwrap();
            assert_eq!(m.key().unwrap(), key);
            m
        })
        .collect()
}

/// Drives the spot a while so it creates batches.
fn drive(agent: &mut Agent, robot: &mut SimRobot, seconds: f64) {
    let target = agent
        .map()
        .nearest_region(10.0, 0.0)
        .unwrap()
        .0
        .name
        .clone();
    let m = to_agent::Message::Subtask(Subtask {
        id: 1,
        call: format!("ugv_navigate(region_node='{target}')"),
        deadline_s: None,
        mode: Mode::Queue,
    });
    agent.handle(m, robot).unwrap();
    let end = robot.time() + seconds;
    while robot.time() < end {
        robot.advance(0.05);
        agent.tick(robot).unwrap();
    }
}

#[test]
fn acks_restart_resend_snapshot_and_map() {
    let dir = tempfile::tempdir().unwrap();
    let created;
    {
        let (mut agent, mut robot) = setup(dir.path());
        assert_eq!(agent.boot(), 1);
        drive(&mut agent, &mut robot, 10.0);
        created = agent.outbox().next_seq(Stream::Deltas) - 1;
        assert!(created >= 2, "created {created}");
        // Acknowledge the first one only.
        agent
            .handle(
                to_agent::Message::Ack(Ack {
                    stream: Stream::Deltas,
                    up_to: 1,
                }),
                &mut robot,
            )
            .unwrap();
        assert_eq!(agent.outbox().len(Stream::Deltas) as u64, created - 1);
        // A resend request answers with exactly that range.
        decoded(&mut agent);
        agent
            .handle(
                to_agent::Message::Resend {
                    stream: Stream::Deltas,
                    from: 2,
                    to: 2,
                },
                &mut robot,
            )
            .unwrap();
        let out = decoded(&mut agent);
        assert_eq!(out.len(), 1);
        assert!(matches!(&out[0], to_basestation::Message::Deltas(d) if d.batch.seq == 2));
        // Snapshot.
        agent
            .handle(
                to_agent::Message::SnapshotRequest { request: 9 },
                &mut robot,
            )
            .unwrap();
        let out = decoded(&mut agent);
        let to_basestation::Message::Snapshot(s) = &out[0] else {
            panic!("{out:?}")
        };
        assert_eq!(s.request, 9);
        assert_eq!(s.snapshot.seqs["spot_1"], created);
        // Dropped without a clean shutdown.
    }
    let (mut agent, mut robot) = setup(dir.path());
    assert_eq!(agent.boot(), 2);
    assert_eq!(agent.recovery().restored, [(created - 1) as usize, 0]);
    // The first tick resends everything not acknowledged, and numbering continues.
    robot.advance(0.05);
    agent.tick(&mut robot).unwrap();
    let seqs: Vec<u64> = decoded(&mut agent)
        .into_iter()
        .filter_map(|m| match m {
            to_basestation::Message::Deltas(d) => Some(d.batch.seq),
            _ => None,
        })
        .collect();
    assert_eq!(seqs, (2..=created).collect::<Vec<_>>());
    assert_eq!(agent.outbox().next_seq(Stream::Deltas), created + 1);
    // A replacement map from the basestation that has only batch 1: own batches 2.. stay.
    let snapshot = semantic_map::MapSnapshot {
        seqs: [("spot_1".to_string(), 1)].into(),
        map: sim::truth_map(robot.world().spec()).unwrap(),
    };
    agent
        .handle(to_agent::Message::Map(Box::new(snapshot)), &mut robot)
        .unwrap();
    assert!(
        agent.map().robot_location("spot_1").is_some(),
        "own batches re-applied"
    );
    // Garbage is an error naming the key, not a panic.
    let key = Topic::Subtasks.key("spot_1").unwrap();
    let e = agent
        .handle_bytes(&key, b"\x01Anonsense", &mut robot)
        .unwrap_err();
    assert!(e.to_string().contains("spine/spot_1/subtasks"), "{e}");
    assert_eq!(agent.stats().bad_messages, 1);
}

/// An acknowledgement can overtake an older replacement map on the link: the map the
/// basestation sent before it had applied the robot's batches arrives after their
/// acknowledgement. The agent's own nodes stay, and its next batches (which update them)
/// still apply.
#[test]
fn a_replacement_map_older_than_an_acknowledgement_keeps_the_own_batches() {
    let dir = tempfile::tempdir().unwrap();
    let (mut agent, mut robot) = setup_robot(dir.path(), "jackal_1");
    agent
        .enable_free_space_mapper(robot.lidar_height())
        .unwrap();
    drive(&mut agent, &mut robot, 10.0);
    let created = agent.outbox().next_seq(Stream::Deltas) - 1;
    assert!(created >= 2, "created {created}");
    agent
        .handle(
            to_agent::Message::Ack(Ack {
                stream: Stream::Deltas,
                up_to: created,
            }),
            &mut robot,
        )
        .unwrap();
    assert_eq!(agent.outbox().len(Stream::Deltas), 0);
    let own: Vec<String> = agent
        .map()
        .nodes()
        .filter(|n| n.robot.as_deref() == Some("jackal_1"))
        .map(|n| n.name.clone())
        .collect();
    assert!(
        !own.is_empty(),
        "the drive added no node of the robot's own"
    );
    let stale = semantic_map::MapSnapshot {
        seqs: [("jackal_1".to_string(), 0)].into(),
        map: sim::truth_map(robot.world().spec()).unwrap(),
    };
    agent
        .handle(to_agent::Message::Map(Box::new(stale)), &mut robot)
        .unwrap();
    for name in &own {
        assert!(agent.map().contains(name), "{name} lost with the older map");
    }
    let _ = agent.take_log();
    drive(&mut agent, &mut robot, 10.0);
    let rejected: Vec<String> = agent
        .take_log()
        .into_iter()
        .filter(|l| l.contains("rejected"))
        .collect();
    assert!(rejected.is_empty(), "{rejected:?}");
    assert_eq!(agent.stats().rejected_batches, 0);
}

/// A subtask's end is reported with the pose it ended at: the tick that sends a
/// navigation's outcome sends a heartbeat just before it, at the goal region and still
/// naming the subtask, so that a basestation closing the mission on that outcome does not
/// report the robot where it stood up to a heartbeat period earlier.
#[test]
fn a_finished_navigation_reports_its_end_pose_before_its_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let (mut agent, mut robot) = setup(dir.path());
    let (target, goal) = {
        let (n, _) = agent.map().nearest_region(10.0, 0.0).unwrap();
        (n.name.clone(), [n.position.x, n.position.y])
    };
    let m = to_agent::Message::Subtask(Subtask {
        id: 1,
        call: format!("ugv_navigate(region_node='{target}')"),
        deadline_s: None,
        mode: Mode::Queue,
    });
    agent.handle(m, &mut robot).unwrap();
    let mut ending = None;
    while ending.is_none() && robot.time() < 120.0 {
        robot.advance(0.05);
        agent.tick(&mut robot).unwrap();
        let out = decoded(&mut agent);
        if let Some(i) = out
            .iter()
            .position(|m| matches!(m, to_basestation::Message::Outcome(_)))
        {
            ending = Some((out, i));
        }
    }
    let (out, i) = ending.expect("the navigation ended within 120 s");
    let to_basestation::Message::Outcome(o) = &out[i] else {
        unreachable!()
    };
    assert!(o.outcome().success, "{o:?}");
    let before = out[..i]
        .iter()
        .rev()
        .find_map(|m| match m {
            to_basestation::Message::Heartbeat(h) => Some(h),
            _ => None,
        })
        .expect("a heartbeat in the outcome's tick, before it");
    assert_eq!(before.region.as_deref(), Some(target.as_str()));
    assert_eq!(before.subtask, Some(1));
    let d = (before.pose.x - goal[0]).hypot(before.pose.y - goal[1]);
    assert!(d <= agent::exec::ARRIVED_WITHIN_M, "{d} m from {target}");
    let now = robot.pose().unwrap();
    assert_eq!([before.pose.x, before.pose.y], [now.x, now.y]);
}
