//! Agent benchmarks, printed as a table:
//!
//! 1. CPU and memory of one `agent` process (release build, simulated Jackal at real-time
//!    speed, LiDAR free-space mapper on), idle and while mapping (exploring + map_region);
//!    measured from /proc: CPU = Δ(utime + stime) / Δwall, RSS now and peak (VmHWM).
//! 2. Delta latency from creation (stamp in the batch envelope, before the outbox fsync) to
//!    receipt by a zenoh subscriber in this process, over TCP on loopback.
//!
//! Run with `bench/agent_bench.sh` (builds `target/release/agent` first). Set
//! `AGENT_BENCH_SECONDS` to change the length of each phase (default 20).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agent::link::{ZenohLink, default_config};
use protocol::to_agent::{self, Ack, Mode, Subtask};
use protocol::{Stream, Topic, to_basestation};
use zenoh::Wait;

fn proc_cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

fn proc_mem_kib(pid: u32, field: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

struct Phase {
    cpu_percent: f64,
    rss_mib: f64,
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    // `cargo test --all-targets` runs bench targets without `--bench`: skip the timed phases.
    if !std::env::args().any(|a| a == "--bench") {
        eprintln!("agent bench: skipped outside `cargo bench` (run bench/agent_bench.sh)");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bin: PathBuf = root.join("../target/release/agent");
    if !bin.exists() {
        eprintln!("build it first: cargo build --release -p agent (or run bench/agent_bench.sh)");
        return;
    }
    let secs: f64 = std::env::var("AGENT_BENCH_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20.0);
    let dir = tempfile::tempdir().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let keys: Vec<String> = [Topic::Deltas, Topic::Outcomes, Topic::Heartbeat]
        .iter()
        .map(|t| t.all_robots())
        .collect();
    let link = ZenohLink::open(
        default_config(&[], &[format!("tcp/127.0.0.1:{port}")]).unwrap(),
        &keys,
    )
    .unwrap();
    let mut child = Command::new(&bin)
        .arg("--profile")
        .arg(root.join("../profiles/agents/jackal_1.json"))
        .arg("--sim")
        .arg(root.join("worlds/outpost.json"))
        .arg("--state")
        .arg(dir.path().join("jackal_1"))
        .args([
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
            "--speed",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut latencies: Vec<f64> = Vec::new();
    let mut batches = 0u64;
    let mut outcomes = 0u64;
    let session = link.session().clone();
    let mut pump = |link: &ZenohLink, until: Instant, latencies: &mut Vec<f64>| {
        while Instant::now() < until {
            for (_, bytes) in link.receive(Duration::from_millis(5)) {
                let now = unix_ns();
                match to_basestation::decode(&bytes) {
                    Ok(to_basestation::Message::Deltas(d)) => {
                        latencies.push(now.saturating_sub(d.created_unix_ns) as f64 / 1e6);
                        batches += 1;
                        let ack = to_agent::Message::Ack(Ack {
                            stream: Stream::Deltas,
                            up_to: d.batch.seq,
                        });
                        let _ = session
                            .put(Topic::Acks.key("jackal_1").unwrap(), to_agent::encode(&ack))
                            .wait();
                    }
                    Ok(to_basestation::Message::Outcome(o)) => {
                        outcomes += 1;
                        let ack = to_agent::Message::Ack(Ack {
                            stream: Stream::Outcomes,
                            up_to: o.seq,
                        });
                        let _ = session
                            .put(Topic::Acks.key("jackal_1").unwrap(), to_agent::encode(&ack))
                            .wait();
                    }
                    _ => {}
                }
            }
        }
    };
    // Warm-up: connect and first messages.
    pump(
        &link,
        Instant::now() + Duration::from_secs(3),
        &mut latencies,
    );
    let measure = |pump: &mut dyn FnMut(Instant), secs: f64| -> Phase {
        let (c0, t0) = (proc_cpu_seconds(pid), Instant::now());
        pump(t0 + Duration::from_secs_f64(secs));
        let (c1, t1) = (proc_cpu_seconds(pid), Instant::now());
        Phase {
            cpu_percent: 100.0 * (c1 - c0) / (t1 - t0).as_secs_f64(),
            rss_mib: proc_mem_kib(pid, "VmRSS:") as f64 / 1024.0,
        }
    };
    let mut idle_lat = Vec::new();
    let idle = measure(&mut |until| pump(&link, until, &mut idle_lat), secs);
    let send = |id: u64, call: &str| {
        let m = to_agent::Message::Subtask(Subtask {
            id,
            call: call.into(),
            deadline_s: None,
            mode: Mode::Queue,
        });
        link.session()
            .put(
                Topic::Subtasks.key("jackal_1").unwrap(),
                to_agent::encode(&m),
            )
            .wait()
            .unwrap();
    };
    send(1, "ugv_explore_to_coord(x=-34.0, y=-20.0)");
    send(2, "ugv_explore_to_coord(x=20.0, y=15.0)");
    let mut busy_lat = Vec::new();
    let busy = measure(&mut |until| pump(&link, until, &mut busy_lat), secs);
    let peak = proc_mem_kib(pid, "VmHWM:") as f64 / 1024.0;
    let _ = child.kill();
    let _ = child.wait();
    latencies.extend(idle_lat);
    latencies.extend(busy_lat);
    latencies.sort_by(f64::total_cmp);
    let q = |p: f64| {
        latencies
            .get(((latencies.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    println!("agent bench (release agent, simulated jackal_1 at real time, {secs} s per phase)");
    println!("| phase | CPU (% of one core) | RSS (MiB) |");
    println!("|---|---|---|");
    println!(
        "| idle (heartbeats only) | {:.1} | {:.1} |",
        idle.cpu_percent, idle.rss_mib
    );
    println!(
        "| mapping (explore, LiDAR mapper) | {:.1} | {:.1} |",
        busy.cpu_percent, busy.rss_mib
    );
    println!("peak RSS (VmHWM): {peak:.1} MiB; batches received: {batches}, outcomes: {outcomes}");
    println!(
        "delta latency creation→receipt over zenoh/TCP loopback (incl. outbox fsync), n = {}: median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        latencies.len(),
        q(0.5),
        q(0.95),
        latencies.last().copied().unwrap_or(f64::NAN)
    );
}
