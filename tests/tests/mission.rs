//! Missions end to end without a basestation: a sim world, three agent processes (jackal, husky, spot)
//! and a test client standing in for the basestation, over zenoh on loopback.
//!
//! - navigate / explore / map_region / inspect subtasks run in the simulator;
//! - the jackal's path crosses an edge that the rubble blocks in the world but the map has:
//!   the outcome names it ("path between … was blocked");
//! - the husky's link is cut (a TCP proxy stops forwarding) for 60 s of sim time while it
//!   explores; the spot's link is cut and the spot killed with SIGKILL and restarted;
//! - the client ends with every delta batch and outcome exactly once (counted below);
//! - inspect is refused for the Husky (no camera), with the reason.
//!
//! Simulated time runs 20× faster than wall-clock time.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agent::link::{ZenohLink, default_config};
use behaviors::FailureReason;
use integration_tests::Proxy;
use protocol::to_agent::{self, Ack, Mode, Subtask};
use protocol::to_basestation::{self, Heartbeat, OutcomeReport};
use protocol::{Stream, Topic};
use semantic_map::{DeltaBatch, DeltaOp, MapReplica, Receipt, SemanticMap};
use zenoh::Wait;

const SPEED: f64 = 20.0;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

struct Agents {
    children: BTreeMap<String, Child>,
    dir: PathBuf,
    bin: PathBuf,
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn world_path() -> PathBuf {
    repo().join("agent/worlds/outpost.json")
}

/// The `agent` binary of this target folder, built first (a no-op when it is up to date).
fn agent_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let cargo = option_env!("CARGO").unwrap_or("cargo");
    let status = Command::new(cargo)
        .args(["build", "-p", "agent", "--bin", "agent"])
        .current_dir(repo())
        .status()
        .expect("running cargo build");
    assert!(status.success(), "building the agent failed");
    let bin = dir.join(format!("agent{}", std::env::consts::EXE_SUFFIX));
    assert!(bin.is_file(), "no agent binary at {}", bin.display());
    bin
}

impl Agents {
    fn spawn(&mut self, name: &str, port: u16, prior: &Path) {
        let root = repo();
        let log = File::options()
            .create(true)
            .append(true)
            .open(self.dir.join(format!("{name}.log")))
            .unwrap();
        let child = Command::new(&self.bin)
            .args(["--profile"])
            .arg(root.join(format!("profiles/agents/{name}.json")))
            .arg("--sim")
            .arg(world_path())
            .arg("--map")
            .arg(prior)
            .arg("--state")
            .arg(self.dir.join(name))
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
            .args(["--speed", &SPEED.to_string()])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        self.children.insert(name.to_string(), child);
    }

    fn kill(&mut self, name: &str) {
        let mut c = self.children.remove(name).unwrap();
        c.kill().unwrap(); // SIGKILL
        c.wait().unwrap();
    }

    fn logs(&self) -> String {
        ["jackal_1", "husky_1", "spot_1"]
            .iter()
            .map(|n| {
                let text =
                    std::fs::read_to_string(self.dir.join(format!("{n}.log"))).unwrap_or_default();
                format!("--- {n}\n{text}")
            })
            .collect()
    }
}

impl Drop for Agents {
    fn drop(&mut self) {
        for c in self.children.values_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[derive(Default)]
struct Counts {
    delta_messages: u64,
    delta_duplicates: u64,
    delta_applied: BTreeMap<String, BTreeSet<u64>>,
    outcome_messages: u64,
    outcome_duplicates: u64,
    outcomes: BTreeMap<(String, u64), OutcomeReport>,
    latencies_ms: Vec<f64>,
}

/// The test client: a replica of the map fed by the agents' batches, acknowledgements back.
struct Client {
    link: ZenohLink,
    replica: MapReplica,
    counts: Counts,
    heartbeats: BTreeMap<String, Heartbeat>,
    stamps: BTreeMap<String, Vec<f64>>,
    clock: BTreeMap<String, Vec<(Instant, f64)>>,
    busy_seen: BTreeSet<(String, u64)>,
    boots: BTreeMap<String, u64>,
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

impl Client {
    fn send(&self, robot: &str, message: &to_agent::Message) {
        let key = message.topic().key(robot).unwrap();
        self.link
            .session()
            .put(key, to_agent::encode(message))
            .wait()
            .unwrap();
    }

    fn subtask(&self, robot: &str, id: u64, call: &str) {
        self.send(
            robot,
            &to_agent::Message::Subtask(Subtask {
                id,
                call: call.into(),
                deadline_s: Some(600.0),
                mode: Mode::Queue,
            }),
        );
    }

    fn pump(&mut self, wait: Duration) {
        for (key, bytes) in self.link.receive(wait) {
            let message = match to_basestation::decode(&bytes) {
                Ok(m) => m,
                Err(e) => panic!("bad message on {key}: {e}"),
            };
            match message {
                to_basestation::Message::Deltas(d) => {
                    self.counts.delta_messages += 1;
                    let robot = d.batch.robot.clone();
                    let seq = d.batch.seq;
                    match self.replica.receive(d.batch) {
                        Ok(Receipt::Duplicate) => self.counts.delta_duplicates += 1,
                        Ok(Receipt::Applied { unblocked, .. }) => {
                            self.counts
                                .latencies_ms
                                .push((unix_ns().saturating_sub(d.created_unix_ns)) as f64 / 1e6);
                            let set = self.counts.delta_applied.entry(robot.clone()).or_default();
                            assert!(set.insert(seq), "{robot} batch {seq} applied twice");
                            for (r, s) in unblocked {
                                assert!(self.counts.delta_applied.entry(r).or_default().insert(s));
                            }
                        }
                        Ok(Receipt::Gap { .. }) | Ok(Receipt::Deferred(_)) => {}
                        Err(e) => panic!("batch {robot}/{seq} rejected: {e}"),
                    }
                    let up_to = self.replica.applied_seq(&robot);
                    self.send(
                        &robot,
                        &to_agent::Message::Ack(Ack {
                            stream: Stream::Deltas,
                            up_to,
                        }),
                    );
                }
                to_basestation::Message::Outcome(o) => {
                    self.counts.outcome_messages += 1;
                    let robot = o.robot.clone();
                    match self.counts.outcomes.entry((robot.clone(), o.seq)) {
                        std::collections::btree_map::Entry::Occupied(_) => {
                            self.counts.outcome_duplicates += 1
                        }
                        std::collections::btree_map::Entry::Vacant(slot) => {
                            println!("outcome {robot}#{}: {}", o.seq, o.outcome().render());
                            slot.insert(o);
                        }
                    }
                    let up_to = (1..)
                        .take_while(|s| self.counts.outcomes.contains_key(&(robot.clone(), *s)))
                        .last()
                        .unwrap_or(0);
                    self.send(
                        &robot,
                        &to_agent::Message::Ack(Ack {
                            stream: Stream::Outcomes,
                            up_to,
                        }),
                    );
                }
                to_basestation::Message::Heartbeat(h) => {
                    self.stamps
                        .entry(h.robot.clone())
                        .or_default()
                        .push(h.stamp);
                    self.clock
                        .entry(h.robot.clone())
                        .or_default()
                        .push((Instant::now(), h.stamp));
                    if let Some(id) = h.subtask {
                        self.busy_seen.insert((h.robot.clone(), id));
                    }
                    self.heartbeats.insert(h.robot.clone(), h);
                }
                to_basestation::Message::Announce(a) => {
                    self.boots.insert(a.robot.clone(), a.boot);
                }
                to_basestation::Message::Snapshot(_) => {}
            }
        }
    }

    /// Wall-clock time that `sim_s` of `robot`'s sim time takes, from its recent heartbeats
    /// (agents may run slower than [`SPEED`] on a loaded machine).
    fn wall_for(&self, robot: &str, sim_s: f64) -> Duration {
        let c = &self.clock[robot];
        let (a, b) = (c[c.len().saturating_sub(20)], c[c.len() - 1]);
        let wall = (b.0 - a.0).as_secs_f64();
        let speed = if wall > 0.1 {
            (b.1 - a.1) / wall
        } else {
            SPEED
        };
        Duration::from_secs_f64(sim_s / speed.clamp(0.5, SPEED) * 1.1)
    }

    fn outcome_of(&self, robot: &str, subtask: u64) -> Option<&OutcomeReport> {
        self.counts
            .outcomes
            .values()
            .find(|o| o.robot == robot && o.subtask == subtask)
    }

    /// Pumps until `done` holds or `limit` passes (panics with the agents' logs).
    fn wait_for(
        &mut self,
        agents: &Agents,
        what: &str,
        limit: Duration,
        done: impl Fn(&Client) -> bool,
    ) {
        let t0 = Instant::now();
        while !done(self) {
            if t0.elapsed() > limit {
                let clock: Vec<(&String, usize)> =
                    self.clock.iter().map(|(r, v)| (r, v.len())).collect();
                panic!(
                    "timed out waiting for {what} (boots {:?}, heartbeats {clock:?})\n{}",
                    self.boots,
                    agents.logs()
                );
            }
            self.pump(Duration::from_millis(20));
        }
    }

    /// Pumps for `d` of wall-clock time.
    fn pump_for(&mut self, d: Duration) {
        let t0 = Instant::now();
        while t0.elapsed() < d {
            self.pump(Duration::from_millis(20));
        }
    }
}

fn partial_prior(spec: &sim::WorldSpec) -> SemanticMap {
    let mut map = sim::truth_map(spec).unwrap();
    let west: Vec<String> = map
        .regions()
        .filter(|n| n.position.x < -20.0)
        .map(|n| n.name.clone())
        .collect();
    map.apply(&DeltaBatch::new("basestation", 1, 0.0).with(DeltaOp::RemoveNodes(west)))
        .unwrap();
    map
}

#[test]
fn three_agents_over_zenoh_with_link_cuts_and_a_restart() {
    let bin = agent_binary();
    let t_start = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let spec = sim::WorldSpec::load(&world_path().display().to_string()).unwrap();
    let prior = partial_prior(&spec);
    let prior_path = dir.path().join("prior.json");
    std::fs::write(&prior_path, semantic_map::write_prior_map(&prior)).unwrap();
    let prior = semantic_map::read_prior_map_file(&prior_path).unwrap();
    let near = |x: f64, y: f64| prior.nearest_region(x, y).unwrap().0.name.clone();

    let port = free_port();
    let config = default_config(&[], &[format!("tcp/127.0.0.1:{port}")]).unwrap();
    let keys: Vec<String> = [Topic::Deltas, Topic::Outcomes, Topic::Heartbeat]
        .iter()
        .map(|t| t.all_robots())
        .collect();
    let link = ZenohLink::open(config, &keys).unwrap();
    let mut client = Client {
        link,
        replica: MapReplica::new(prior.clone()),
        counts: Counts::default(),
        heartbeats: BTreeMap::new(),
        stamps: BTreeMap::new(),
        clock: BTreeMap::new(),
        busy_seen: BTreeSet::new(),
        boots: BTreeMap::new(),
    };
    let husky_proxy = Proxy::start(port);
    let spot_proxy = Proxy::start(port);
    let mut agents = Agents {
        children: BTreeMap::new(),
        dir: dir.path().to_path_buf(),
        bin,
    };
    agents.spawn("jackal_1", port, &prior_path);
    agents.spawn("husky_1", husky_proxy.port, &prior_path);
    agents.spawn("spot_1", spot_proxy.port, &prior_path);
    client.wait_for(
        &agents,
        "three announcements",
        Duration::from_secs(60),
        |c| c.boots.len() == 3 && c.clock.len() == 3 && c.clock.values().all(|v| v.len() >= 3),
    );

    // Subtasks.
    let east = near(38.0, 2.0);
    let viewpoint = near(10.0, 4.0);
    client.subtask(
        "jackal_1",
        1,
        &format!("ugv_navigate(region_node='{east}')"),
    );
    client.subtask(
        "husky_1",
        2,
        "ugv_inspect(object_node='barrel_1', query='is it leaking?')",
    );
    client.subtask("husky_1", 3, "ugv_explore_to_coord(x=-34.0, y=0.0)");
    client.subtask(
        "spot_1",
        4,
        &format!("ugv_navigate(region_node='{}')", near(28.0, -2.0)),
    );

    // The husky's link goes down for 60 s of sim time once it is exploring.
    client.wait_for(&agents, "husky exploring", Duration::from_secs(120), |c| {
        c.heartbeats
            .get("husky_1")
            .is_some_and(|h| h.subtask == Some(3) && h.progress > 0.05)
    });
    let cut_for = client.wall_for("husky_1", 60.0);
    husky_proxy.cut();
    let cut_at = Instant::now();
    // What the proxy forwarded before the cut may still be on its way through this
    // process's receive queue: it counts as before the cut.
    client.pump_for(Duration::from_millis(300));
    let husky_seq_at_cut = client.replica.applied_seq("husky_1");
    // Meanwhile the spot's link is cut and the spot killed (SIGKILL) while it drives.
    client.wait_for(&agents, "spot driving", Duration::from_secs(120), |c| {
        c.busy_seen.contains(&("spot_1".to_string(), 4))
    });
    spot_proxy.cut();
    let spot_cut = client.wall_for("spot_1", 10.0);
    client.pump_for(spot_cut);
    let spot_seq_heard = client.replica.applied_seq("spot_1");
    agents.kill("spot_1");
    spot_proxy.restore();
    agents.spawn("spot_1", spot_proxy.port, &prior_path);
    client.wait_for(
        &agents,
        "spot's second boot",
        Duration::from_secs(60),
        |c| c.boots.get("spot_1") == Some(&2),
    );
    // Its subtask died with it: the client sends a new one, then an inspection.
    client.subtask(
        "spot_1",
        5,
        &format!("ugv_map_region(region_node='{viewpoint}')"),
    );
    client.subtask(
        "spot_1",
        6,
        "ugv_inspect(object_node='barrel_1', query='is it leaking?')",
    );
    client.pump_for(cut_for.saturating_sub(cut_at.elapsed()));
    let husky_seq_during_cut = client.replica.applied_seq("husky_1");
    husky_proxy.restore();

    // Everything finishes and every outbox drains.
    let expected = [
        ("jackal_1", 1),
        ("husky_1", 2),
        ("husky_1", 3),
        ("spot_1", 5),
        ("spot_1", 6),
    ];
    client.wait_for(&agents, "all outcomes", Duration::from_secs(300), |c| {
        expected
            .iter()
            .all(|(r, id)| c.outcome_of(r, *id).is_some())
    });
    client.wait_for(&agents, "outboxes drained", Duration::from_secs(60), |c| {
        ["jackal_1", "husky_1", "spot_1"].iter().all(|r| {
            c.heartbeats.get(*r).is_some_and(|h| {
                h.unacked == [0, 0] && c.replica.applied_seq(r) == h.last_delta_seq
            })
        })
    });

    // Outcomes.
    let jackal = client.outcome_of("jackal_1", 1).unwrap().outcome();
    let Some(FailureReason::Blocked { from, to }) = &jackal.reason else {
        panic!("jackal: {}", jackal.render());
    };
    assert!(
        jackal
            .render()
            .contains(&format!("path between {from} and {to} was blocked"))
    );
    assert!(
        client.replica.map().edge(from, to).is_none(),
        "blocked edge removed at the receiver"
    );
    let husky = client.outcome_of("husky_1", 2).unwrap().outcome();
    assert_eq!(
        husky.reason,
        Some(FailureReason::Capability {
            missing: "camera".into()
        })
    );
    assert!(client.outcome_of("husky_1", 3).unwrap().success);
    assert!(client.outcome_of("spot_1", 5).unwrap().success);
    let inspect = client.outcome_of("spot_1", 6).unwrap().outcome();
    assert!(
        inspect.success && inspect.answer.as_deref().unwrap_or("").contains("leaking"),
        "{}",
        inspect.render()
    );
    let explored = client
        .replica
        .map()
        .regions()
        .filter(|n| n.name.starts_with("husky_1_b1_"))
        .count();
    assert!(explored >= 2, "husky added {explored} regions");

    // Exactly once.
    println!(
        "\nstore-and-forward ({:.1} s wall):",
        t_start.elapsed().as_secs_f64()
    );
    for robot in ["jackal_1", "husky_1", "spot_1"] {
        let last = client.heartbeats[robot].last_delta_seq;
        let applied = client
            .counts
            .delta_applied
            .get(robot)
            .cloned()
            .unwrap_or_default();
        let expect: BTreeSet<u64> = (1..=last).collect();
        assert_eq!(applied, expect, "{robot}: every batch exactly once");
        println!(
            "  {robot}: {last} batches created, {} applied exactly once",
            applied.len()
        );
    }
    println!(
        "  husky link cut for 60 s sim: {} batches applied before the cut, still {} during it, {} after",
        husky_seq_at_cut,
        husky_seq_during_cut,
        client.counts.delta_applied["husky_1"].len()
    );
    println!(
        "  spot killed (SIGKILL) with {} batches heard; boot 2 resent the rest from its outbox",
        spot_seq_heard
    );
    let total_applied: usize = client
        .counts
        .delta_applied
        .values()
        .map(BTreeSet::len)
        .sum();
    println!(
        "  deltas: {} messages received, {} duplicates dropped, {} batches applied (= created)",
        client.counts.delta_messages, client.counts.delta_duplicates, total_applied
    );
    println!(
        "  outcomes: {} messages received, {} duplicates dropped, {} distinct",
        client.counts.outcome_messages,
        client.counts.outcome_duplicates,
        client.counts.outcomes.len()
    );
    assert_eq!(
        husky_seq_during_cut, husky_seq_at_cut,
        "nothing got through the cut"
    );
    let stamps = &client.stamps["husky_1"];
    let silence = stamps.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    println!("  husky heartbeats: longest silence {silence:.1} s of sim time (the cut)");
    assert!(silence >= 60.0, "the cut lasted {silence} s of sim time");
    let spot_log = std::fs::read_to_string(dir.path().join("spot_1.log")).unwrap();
    let restored = spot_log
        .lines()
        .find(|l| l.contains("boot 2"))
        .unwrap_or("");
    println!("  spot after SIGKILL: {}", restored.trim());
    assert!(
        !restored.contains("restored 0 delta"),
        "the outbox kept the unsent batches: {restored}"
    );
    assert!(client.counts.delta_applied["husky_1"].len() as u64 > husky_seq_at_cut);
    let mut lat = client.counts.latencies_ms.clone();
    lat.sort_by(f64::total_cmp);
    println!(
        "  delta latency creation→receipt (first copies, includes outage backlog): median {:.1} ms, p95 {:.1} ms",
        lat[lat.len() / 2],
        lat[lat.len() * 95 / 100]
    );
}
