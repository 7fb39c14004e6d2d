//! Secure zenoh deployment and intruders, on loopback:
//! `security::Deployment` configs for a basestation router and two agents (spot, husky).
//!
//! - legitimate traffic gets through: each agent's deltas reach the basestation, the
//!   basestation's subtasks reach each agent;
//! - forgery is refused: spot cannot publish husky's deltas, nor subtasks/acks for anyone,
//!   nor read husky's subtasks; a node with husky's certificate and spot's password (identity
//!   mixed) connects but can publish nothing;
//! - intruders cannot connect: plain TCP, TLS without a client certificate or password, a
//!   valid certificate with a wrong or no password, and a certificate from a CA of their own
//!   with the right password. In client mode `zenoh::open` fails; in peer mode (which
//!   retries in the background) the session never gets a link and its puts never arrive.
//!
//! Negative checks are ordered, not timed: a forged put is followed on the same link by an
//! allowed marker, so once the marker arrived the forged put was already routed or dropped.

use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use protocol::to_agent::{self, Mode, Subtask};
use protocol::to_basestation::{self, DeltaEnvelope};
use security::{Deployment, DeploymentSpec, agent_config, new_ca};
use semantic_map::DeltaBatch;
use serde_json::{Value, json};
use zenoh::Wait;

/// What a subscriber collected: (key, payload).
type Inbox = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

/// Longest wait for something that should happen (a link, a delivery).
const PATIENCE: Duration = Duration::from_secs(30);

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn config(v: &Value) -> zenoh::Config {
    zenoh::Config::from_json5(&v.to_string()).unwrap()
}

struct Fixture {
    _dir: tempfile::TempDir,
    deployment: Deployment,
    basestation: zenoh::Session,
    /// Everything the basestation's session received on `spine/**`: (key, payload).
    seen: Inbox,
    _all: zenoh::pubsub::Subscriber<()>,
    endpoint: String,
}

fn fixture() -> Fixture {
    let port = free_port();
    let spec = DeploymentSpec {
        robots: vec!["spot".into(), "husky".into()],
        listen: vec![format!("tls/127.0.0.1:{port}")],
        connect: vec![format!("tls/127.0.0.1:{port}")],
        hosts: vec!["localhost".into()],
        days: 2,
    };
    let deployment = Deployment::generate(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let written = deployment.write(dir.path(), None).unwrap();
    // The basestation reads the file written for it (JSON5 with comments).
    let bs_config = zenoh::Config::from_file(&written.basestation_config).unwrap();
    let basestation = zenoh::open(bs_config).wait().unwrap();
    let seen: Inbox = Arc::default();
    let sink = seen.clone();
    let all = basestation
        .declare_subscriber("spine/**")
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().as_str().to_string(),
                s.payload().to_bytes().into_owned(),
            ));
        })
        .wait()
        .unwrap();
    Fixture {
        _dir: dir,
        deployment,
        basestation,
        seen,
        _all: all,
        endpoint: format!("tls/127.0.0.1:{port}"),
    }
}

fn agent_from_file(f: &Fixture, robot: &str) -> zenoh::Session {
    let path = f._dir.path().join("agents").join(robot).join("zenoh.json5");
    let s = zenoh::open(zenoh::Config::from_file(&path).unwrap())
        .wait()
        .unwrap();
    wait_linked(&s, robot);
    s
}

fn wait_linked(s: &zenoh::Session, who: &str) {
    let t0 = Instant::now();
    while s.info().routers_zid().wait().next().is_none() {
        assert!(t0.elapsed() < PATIENCE, "{who}: no link to the basestation");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn deltas(robot: &str, seq: u64) -> Vec<u8> {
    to_basestation::encode(&to_basestation::Message::Deltas(DeltaEnvelope {
        batch: DeltaBatch::new(robot, seq, 1.0),
        created_unix_ns: unix_ns(),
        subtask: None,
    }))
}

fn subtask(id: u64) -> Vec<u8> {
    to_agent::encode(&to_agent::Message::Subtask(Subtask {
        id,
        call: "ugv_navigate(region_node='road_3')".into(),
        deadline_s: None,
        mode: Mode::Queue,
    }))
}

fn has(seen: &Mutex<Vec<(String, Vec<u8>)>>, key: &str, payload: &[u8]) -> bool {
    seen.lock()
        .unwrap()
        .iter()
        .any(|(k, p)| k == key && p == payload)
}

/// Puts `payload` on `key` from `from` every 50 ms until `arrived()`; returns the puts made.
fn put_until(from: &zenoh::Session, key: &str, payload: &[u8], arrived: impl Fn() -> bool) -> u32 {
    let t0 = Instant::now();
    let mut puts = 0;
    while !arrived() {
        assert!(t0.elapsed() < PATIENCE, "{key}: never arrived");
        from.put(key, payload.to_vec()).wait().unwrap();
        puts += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    puts
}

fn collector(s: &zenoh::Session, key: &str) -> (Inbox, zenoh::pubsub::Subscriber<()>) {
    let got: Inbox = Arc::default();
    let sink = got.clone();
    let sub = s
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().as_str().to_string(),
                s.payload().to_bytes().into_owned(),
            ));
        })
        .wait()
        .unwrap();
    (got, sub)
}

#[test]
fn legitimate_traffic_passes_and_forgery_is_dropped() {
    let f = fixture();
    let spot = agent_from_file(&f, "spot");
    let husky = agent_from_file(&f, "husky");
    let (spot_inbox, _s1) = collector(&spot, "spine/spot/subtasks");
    let (husky_inbox, _s2) = collector(&husky, "spine/husky/subtasks");
    // spot also tries to listen in on husky's subtasks.
    let (eavesdrop, _s3) = collector(&spot, "spine/husky/subtasks");
    let mut delivered = 0;

    // Legitimate: each agent's deltas reach the basestation...
    for (n, (robot, s)) in [("spot", &spot), ("husky", &husky)].into_iter().enumerate() {
        let key = format!("spine/{robot}/deltas");
        let payload = deltas(robot, n as u64 + 1);
        put_until(s, &key, &payload, || has(&f.seen, &key, &payload));
        let (_, bytes) = f
            .seen
            .lock()
            .unwrap()
            .iter()
            .find(|(k, _)| *k == key)
            .cloned()
            .unwrap();
        let decoded = to_basestation::decode(&bytes).unwrap();
        assert!(matches!(decoded, to_basestation::Message::Deltas(d) if d.batch.robot == robot));
        delivered += 1;
    }
    // ... and the basestation's subtasks reach each agent.
    for (robot, inbox) in [("spot", &spot_inbox), ("husky", &husky_inbox)] {
        let key = format!("spine/{robot}/subtasks");
        let payload = subtask(7);
        put_until(&f.basestation, &key, &payload, || {
            has(inbox, &key, &payload)
        });
        delivered += 1;
    }

    // Forgery from spot's legitimate session: then an allowed marker on the same link.
    let forged: Vec<(String, Vec<u8>)> = vec![
        ("spine/husky/deltas".into(), deltas("husky", 99)),
        (
            "spine/spot/subtasks".into(),
            b"forged: spot gives itself a subtask".to_vec(),
        ),
        (
            "spine/husky/subtasks".into(),
            b"forged: spot commands husky".to_vec(),
        ),
        ("spine/husky/acks".into(), b"forged: ack for husky".to_vec()),
        ("spine/husky/requests".into(), b"forged: request".to_vec()),
        ("spine/husky/labels".into(), b"forged: labels".to_vec()),
        (
            "spine/husky/heartbeat".into(),
            b"forged: heartbeat".to_vec(),
        ),
        (
            "spine/other/deltas".into(),
            b"forged: unknown robot".to_vec(),
        ),
    ];
    for (k, p) in &forged {
        spot.put(k.as_str(), p.clone()).wait().unwrap();
    }
    let marker = b"spot marker after forgery".to_vec();
    put_until(&spot, "spine/spot/heartbeat", &marker, || {
        has(&f.seen, "spine/spot/heartbeat", &marker)
    });
    // Then a basestation marker to husky, so anything forged for husky was delivered first.
    let bs_marker = subtask(8);
    put_until(&f.basestation, "spine/husky/subtasks", &bs_marker, || {
        has(&husky_inbox, "spine/husky/subtasks", &bs_marker)
    });
    let mut blocked = 0;
    for (k, p) in &forged {
        assert!(!has(&f.seen, k, p), "forged {k} reached the basestation");
        assert!(!has(&husky_inbox, k, p), "forged {k} reached husky");
        // (spot's own subscribers do see its own puts: zenoh delivers within a session.)
        blocked += 1;
    }
    for p in [subtask(7), bs_marker.clone()] {
        assert!(
            !has(&eavesdrop, "spine/husky/subtasks", &p),
            "spot read husky's subtasks"
        );
    }
    assert!(!has(&spot_inbox, "spine/husky/subtasks", &bs_marker));

    // Mixed identity: husky's certificate with spot's username and password connects, but
    // matches no subject of the access control, so nothing it publishes is routed.
    let spot_creds = &f.deployment.robots[0];
    let husky_creds = &f.deployment.robots[1];
    assert_eq!(spot_creds.identity.name, "spot");
    let mixed = zenoh::open(config(&agent_config(
        &f.deployment.ca.cert_pem,
        Some(&husky_creds.identity),
        Some(("spot", &spot_creds.password)),
        std::slice::from_ref(&f.endpoint),
    )))
    .wait()
    .unwrap();
    wait_linked(&mixed, "mixed identity");
    let mixed_zid = mixed.zid();
    let mixed_puts: Vec<(String, Vec<u8>)> = ["spot", "husky"]
        .iter()
        .map(|r| {
            (
                format!("spine/{r}/deltas"),
                format!("mixed {r}").into_bytes(),
            )
        })
        .collect();
    for (k, p) in &mixed_puts {
        mixed.put(k.as_str(), p.clone()).wait().unwrap();
    }
    // Closing the session closes its link after what it queued; once the basestation has
    // dropped the peer, everything it sent has been through the router.
    mixed.close().wait().unwrap();
    let t0 = Instant::now();
    while f
        .basestation
        .info()
        .peers_zid()
        .wait()
        .any(|z| z == mixed_zid)
    {
        assert!(
            t0.elapsed() < PATIENCE,
            "the mixed-identity link never closed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for (k, p) in &mixed_puts {
        assert!(!has(&f.seen, k, p), "mixed identity published {k}");
        blocked += 1;
    }
    println!(
        "secure zenoh (TLS + mTLS + usrpwd + ACL): {delivered} legitimate deliveries passed \
         (2 agents' deltas, 2 subtasks), {blocked} forged puts dropped ({} by spot's own session, \
         {} by a mixed-identity session), 1 eavesdropping subscription got nothing",
        forged.len(),
        mixed_puts.len()
    );
}

/// One intruder: a name and its config.
fn intruders(f: &Fixture) -> Vec<(&'static str, Value)> {
    let d = &f.deployment;
    let spot = &d.robots[0];
    let ep = std::slice::from_ref(&f.endpoint);
    let (own_ca, own_key, own_params) = new_ca("intruder CA", 2).unwrap();
    let fake_spot = security::issue("spot", &[], false, 2, &own_key, &own_params).unwrap();
    let plain_tcp = json!({
        "mode": "peer",
        "connect": { "endpoints": [f.endpoint.replace("tls/", "tcp/")] },
        "listen": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
    });
    vec![
        ("plain TCP, no credentials", plain_tcp),
        (
            "TLS, no client certificate, no password",
            agent_config(&d.ca.cert_pem, None, None, ep),
        ),
        (
            "TLS, no client certificate, spot's password",
            agent_config(&d.ca.cert_pem, None, Some(("spot", &spot.password)), ep),
        ),
        (
            "spot's certificate, wrong password",
            agent_config(
                &d.ca.cert_pem,
                Some(&spot.identity),
                Some(("spot", "not-the-password")),
                ep,
            ),
        ),
        (
            "spot's certificate, no password",
            agent_config(&d.ca.cert_pem, Some(&spot.identity), None, ep),
        ),
        (
            "spot's certificate, unknown user",
            agent_config(
                &d.ca.cert_pem,
                Some(&spot.identity),
                Some(("mallory", "whatever")),
                ep,
            ),
        ),
        (
            "self-made CA's certificate for spot, spot's password",
            agent_config(
                &own_ca.cert_pem,
                Some(&fake_spot),
                Some(("spot", &spot.password)),
                ep,
            ),
        ),
        (
            "self-made CA's certificate, trusting the real CA, spot's password",
            agent_config(
                &d.ca.cert_pem,
                Some(&fake_spot),
                Some(("spot", &spot.password)),
                ep,
            ),
        ),
    ]
}

fn as_client(mut v: Value) -> Value {
    v["mode"] = json!("client");
    v
}

#[test]
fn intruders_cannot_connect_or_publish() {
    let f = fixture();
    // A legitimate agent first, so the path is shown to work in this same fixture.
    let spot = agent_from_file(&f, "spot");
    let ok = deltas("spot", 1);
    put_until(&spot, "spine/spot/deltas", &ok, || {
        has(&f.seen, "spine/spot/deltas", &ok)
    });
    let list = intruders(&f);
    let mut refused = 0;
    let mut peers = Vec::new();
    for (name, v) in &list {
        // Client mode: opening needs a link, and none is given.
        match zenoh::open(config(&as_client(v.clone()))).wait() {
            Ok(_) => panic!("intruder ({name}) opened a client session"),
            Err(e) => {
                println!("intruder ({name}), client mode: refused: {e}");
                refused += 1;
            }
        }
        // Peer mode: the session opens and keeps retrying in the background.
        let s = zenoh::open(config(v)).wait().unwrap();
        peers.push((name, s));
    }
    // Let the peers try for a while, publishing all along; then the real agent's marker.
    let forged = |name: &str, k: &str| format!("intruder ({name}) on {k}").into_bytes();
    let keys = [
        "spine/spot/deltas",
        "spine/spot/subtasks",
        "spine/husky/acks",
    ];
    let t0 = Instant::now();
    let mut puts = 0;
    while t0.elapsed() < Duration::from_secs(3) {
        for (name, s) in &peers {
            for k in keys {
                s.put(k, forged(name, k)).wait().unwrap();
                puts += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let marker = deltas("spot", 2);
    put_until(&spot, "spine/spot/deltas", &marker, || {
        has(&f.seen, "spine/spot/deltas", &marker)
    });
    let bs_peers: BTreeSet<String> = f
        .basestation
        .info()
        .peers_zid()
        .wait()
        .map(|z| z.to_string())
        .collect();
    for (name, s) in &peers {
        assert!(
            s.info().routers_zid().wait().next().is_none(),
            "intruder ({name}) has a link to the basestation"
        );
        assert!(
            !bs_peers.contains(&s.zid().to_string()),
            "the basestation lists intruder ({name})"
        );
        for k in keys {
            assert!(
                !has(&f.seen, k, &forged(name, k)),
                "intruder ({name}) published {k}"
            );
        }
    }
    println!(
        "intruders: {refused}/{} refused in client mode; {} peer-mode intruders never linked, \
         {puts} forged puts, 0 received; the legitimate agent's 2 batches received",
        list.len(),
        peers.len()
    );
}
