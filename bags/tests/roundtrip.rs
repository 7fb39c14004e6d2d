//! Round trips: every supported type written to MCAP, `.db3` and rosbag2 directories and read
//! back identically; and read by the Python `mcap` + `mcap-ros2-support` packages.

mod common;

use std::path::Path;
use std::process::Command;

use bags::cdr::CdrWriter;
use bags::*;
use common::*;

const T0: u64 = 1_700_000_000_000_000_000;

macro_rules! write_all {
    ($w:expr) => {{
        let w = $w;
        for k in 0..3u64 {
            let t = T0 + k * 100_000_000;
            w.write("/points", t, &cloud(t)).unwrap();
            w.write("/scan", t + 1, &scan(t)).unwrap();
            w.write("/image", t + 2, &image(t)).unwrap();
            w.write("/depth", t + 3, &depth(t)).unwrap();
            w.write("/image/compressed", t + 4, &png(t)).unwrap();
            w.write("/camera_info", t + 5, &camera_info(t)).unwrap();
            w.write("/odom", t + 6, &odometry(t)).unwrap();
            w.write("/tf", t + 7, &tf(t)).unwrap();
            w.write("/fix", t + 8, &navsat(t)).unwrap();
            w.write("/imu", t + 9, &imu(t)).unwrap();
            w.write("/goal", t + 10, &pose_stamped(t)).unwrap();
            w.write("/markers", t + 11, &markers(t)).unwrap();
        }
    }};
}

fn check_all(bag: &Bag) {
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    assert_eq!(bag.topics().len(), 12);
    assert_eq!(bag.message_count(), 36);
    fn eq<T: RosMessage + PartialEq + std::fmt::Debug>(bag: &Bag, topic: &str, f: fn(u64) -> T) {
        let got = bag.read_all::<T>(topic).unwrap();
        assert_eq!(got.len(), 3, "{topic}");
        for (k, (_, m)) in got.iter().enumerate() {
            let want = f(T0 + k as u64 * 100_000_000);
            // NaN != NaN: compare bytes for the cloud, values for the rest.
            assert_eq!(format!("{m:?}"), format!("{want:?}"), "{topic}");
        }
    }
    eq(bag, "/points", cloud);
    eq(bag, "/scan", scan);
    eq(bag, "/image", image);
    eq(bag, "/depth", depth);
    eq(bag, "/image/compressed", png);
    eq(bag, "/camera_info", camera_info);
    eq(bag, "/odom", odometry);
    eq(bag, "/tf", tf);
    eq(bag, "/fix", navsat);
    eq(bag, "/imu", imu);
    eq(bag, "/goal", pose_stamped);
    eq(bag, "/markers", markers);
    // payload decoding
    let c = &bag.read_all::<PointCloud2>("/points").unwrap()[0].1;
    let pts = c.points().unwrap();
    assert_eq!(pts.len(), 6);
    assert_eq!(pts.names, ["x", "y", "z", "intensity", "ring"]);
    assert!(pts.get(3, "x").unwrap().is_nan());
    assert_eq!(pts.get(5, "intensity"), Some(105.0));
    assert_eq!(pts.get(4, "ring"), Some(4.0));
    assert_eq!(pts.xyz_finite().len(), 5);
    let img = bag.read_all::<Image>("/image").unwrap()[0]
        .1
        .decode()
        .unwrap();
    assert_eq!(
        img.pixels,
        Pixels::Rgb8(vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10])
    );
    let d = bag.read_all::<Image>("/depth").unwrap()[0]
        .1
        .decode()
        .unwrap();
    assert_eq!(d.pixels, Pixels::DepthM(vec![1.0, 2.0]));
    let p = bag
        .read_all::<CompressedImage>("/image/compressed")
        .unwrap()[0]
        .1
        .decode()
        .unwrap();
    assert_eq!((p.width(), p.height()), (4, 3));
    // log-time order across topics
    let times: Vec<u64> = bag
        .messages(&MessageFilter::all())
        .map(|m| m.log_time)
        .collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
}

#[test]
fn mcap_round_trip_every_type() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("all.mcap");
    let mut w = McapWriter::create(&p).unwrap();
    write_all!(&mut w);
    w.finish().unwrap();
    check_all(&Bag::open(&p).unwrap());
    // zstd chunks too
    let pz = dir.path().join("all_zstd.mcap");
    let mut w = McapWriter::create_with(&pz, true).unwrap();
    write_all!(&mut w);
    w.finish().unwrap();
    check_all(&Bag::open(&pz).unwrap());
}

#[test]
fn db3_round_trip_every_type() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("all.db3");
    let mut w = Db3Writer::create(&p).unwrap();
    write_all!(&mut w);
    w.finish().unwrap();
    let bag = Bag::open(&p).unwrap();
    assert_eq!(bag.format(), BagFormat::Sqlite3);
    check_all(&bag);
    // The layout is rosbag2's: topics and messages tables with its columns.
    let Some(conn) = python_sqlite_tables(&p) else {
        return;
    };
    assert!(
        conn.contains(&"topics".to_string()) && conn.contains(&"messages".to_string()),
        "{conn:?}"
    );
}

/// The file's table names as Python's sqlite3 (an SQLite independent of the bundled one) lists
/// them; `None` (a loud SKIP, a failure under `SPINE_REQUIRE_DATA=1`) without Python.
fn python_sqlite_tables(p: &Path) -> Option<Vec<String>> {
    let out = Command::new("python3").args(["-c", "import sqlite3,sys; print(' '.join(r[0] for r in sqlite3.connect(sys.argv[1]).execute(\"select name from sqlite_master where type='table'\")))"]).arg(p).output();
    match out {
        Ok(o) if o.status.success() => Some(
            String::from_utf8_lossy(&o.stdout)
                .split_whitespace()
                .map(String::from)
                .collect(),
        ),
        _ => {
            eprintln!("SKIP: python3 sqlite3 not available to list tables");
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            None
        }
    }
}

#[test]
fn rosbag2_directories_with_splits() {
    for storage in [Storage::Sqlite3, Storage::Mcap] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("rec");
        let mut w = Rosbag2Writer::create(&dir, storage, 10).unwrap();
        write_all!(&mut w);
        w.finish().unwrap();
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(bag.format(), BagFormat::Directory);
        assert_eq!(
            bag.files().len(),
            4,
            "{storage:?}: 36 messages in splits of 10"
        );
        check_all(&bag);
        let meta = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(meta.contains("relative_file_paths") && meta.contains("topics_with_message_count"));
        // a missing split: the rest still reads, the loss is reported
        let victim = bag.files()[1].clone();
        std::fs::remove_file(&victim).unwrap();
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(bag.message_count(), 26);
        assert!(
            bag.errors().iter().any(|e| e.contains("missing")
                && e.contains(&*victim.file_name().unwrap().to_string_lossy())),
            "{:?}",
            bag.errors()
        );
        assert!(
            bag.errors()
                .iter()
                .any(|e| e.contains("metadata.yaml lists")),
            "{:?}",
            bag.errors()
        );
    }
}

#[test]
fn big_endian_cdr_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("be.mcap");
    let mut w = McapWriter::create(&p).unwrap();
    w.add_topic("/scan", "sensor_msgs/msg/LaserScan").unwrap();
    w.add_topic("/odom", "nav_msgs/msg/Odometry").unwrap();
    let mut be = CdrWriter::new(false);
    RosMessage::encode(&scan(5), &mut be);
    w.write_raw("/scan", 5, 5, &be.into_bytes()).unwrap();
    let mut be = CdrWriter::new(false);
    RosMessage::encode(&odometry(6), &mut be);
    w.write_raw("/odom", 6, 6, &be.into_bytes()).unwrap();
    w.finish().unwrap();
    let bag = Bag::open(&p).unwrap();
    assert_eq!(
        format!("{:?}", bag.read_all::<LaserScan>("/scan").unwrap()[0].1),
        format!("{:?}", scan(5))
    );
    assert_eq!(bag.read_all::<Odometry>("/odom").unwrap()[0].1, odometry(6));
}

#[test]
fn schema_variants_decode() {
    // A LaserScan variant with an extra field and float64 ranges still converts.
    let text = "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat64[] ranges\nfloat32[] intensities\nuint32 extra\n================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("variant.mcap");
    let mut w = McapWriter::create(&p).unwrap();
    w.add_topic_with_schema("/scan", "sensor_msgs/msg/LaserScan", text)
        .unwrap();
    let mut c = CdrWriter::new(true);
    bags::msgs::Sub::encode(&common::header(1, "laser"), &mut c);
    for v in [0.0f32, 1.0, 0.5, 0.0, 0.1, 0.1, 10.0] {
        c.f32(v);
    }
    c.f64s(&[1.5, 2.5], false);
    c.f32s(&[]);
    c.u32(42);
    w.write_raw("/scan", 1, 1, &c.into_bytes()).unwrap();
    w.finish().unwrap();
    let bag = Bag::open(&p).unwrap();
    let s = bag.read_all::<LaserScan>("/scan").unwrap();
    assert_eq!(s[0].1.ranges, [1.5, 2.5]);
    let dynamic = bag
        .messages(&MessageFilter::all())
        .next()
        .unwrap()
        .decode()
        .unwrap();
    assert_eq!(dynamic.get("extra"), Some(&Value::U32(42)));
}

#[test]
fn python_mcap_ros2_reads_what_we_write() {
    let ok = Command::new("python3")
        .args(["-c", "import mcap_ros2.decoder, mcap.reader"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        eprintln!(
            "SKIP: python3 with the `mcap` and `mcap-ros2-support` packages is missing (scripts/setup.sh installs them)"
        );
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for compress in [false, true] {
        let p = dir.path().join(format!("py_{compress}.mcap"));
        let mut w = McapWriter::create_with(&p, compress).unwrap();
        write_all!(&mut w);
        w.finish().unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_with_python.py");
        let out = Command::new("python3")
            .arg(&script)
            .arg(&p)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "python failed: {}\n{stdout}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        assert_eq!(v["messages"], 36);
        assert_eq!(v["profile"], "ros2");
        assert_eq!(v["decoded"], 36, "{v}");
        assert_eq!(
            v["scan_ranges"],
            serde_json::json!([1.0, 2.0, "inf", 4.0, 5.0, 6.0, 7.0])
        );
        assert_eq!(
            v["cloud"],
            serde_json::json!({"width": 3, "height": 2, "point_step": 20, "fields": ["x", "y", "z", "intensity", "ring"], "bytes": 120})
        );
        // Compared within 1 µm: the written values are sums of f64 stamps, and JSON now
        // round-trips floats exactly (serde_json float_roundtrip).
        let odom_x: Vec<f64> = v["odom_x"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        let expected = [1_700_000_000.0, 1_700_000_000.1, 1_700_000_000.2];
        assert_eq!(odom_x.len(), expected.len(), "{v}");
        for (got, want) in odom_x.iter().zip(expected) {
            assert!((got - want).abs() < 1e-6, "odom_x {got} != {want}");
        }
        assert_eq!(v["camera_k0"], 525.0);
        assert_eq!(v["fix"], serde_json::json!([39.95, -75.19, 12.5, 0, 1]));
        assert_eq!(v["marker_text"], "kitchen");
        assert_eq!(v["tf_child"], "base_link");
        assert_eq!(v["imu_az"], 9.81);
        assert_eq!(v["goal_x"], 1.5);
        assert_eq!(v["image"], serde_json::json!(["bgr8", 8, 16]));
    }
}

#[test]
fn db3_message_definitions_table_drives_decoding() {
    // Jazzy-style .db3: a `message_definitions` table carries the definition of a custom type.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("jazzy.db3");
    let mut w = Db3Writer::create(&p).unwrap();
    w.write("/scan", 1, &scan(1)).unwrap();
    w.add_topic("/ping", "acme_msgs/msg/Ping").unwrap();
    let mut c = CdrWriter::new(true);
    c.u32(7);
    c.string("pong");
    w.write_raw("/ping", 2, &c.into_bytes()).unwrap();
    w.finish().unwrap();
    {
        let conn = rusqlite::Connection::open(&p).unwrap();
        conn.execute_batch(
            "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, type_description_hash TEXT NOT NULL);
             INSERT INTO message_definitions (topic_type, encoding, encoded_message_definition, type_description_hash) VALUES ('acme_msgs/msg/Ping', 'ros2msg', 'uint32 n\nstring reply\n', '');",
        )
        .unwrap();
    }
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    let m = bag
        .messages(&MessageFilter::all().topics(["/ping"]))
        .next()
        .unwrap()
        .decode()
        .unwrap();
    assert_eq!(m.get("n"), Some(&Value::U32(7)));
    assert_eq!(m.get("reply"), Some(&Value::String("pong".into())));
    assert_eq!(bag.read_all::<LaserScan>("/scan").unwrap().len(), 1);
}

#[test]
fn compressed_chunks_are_decompressed_lazily_and_identically() {
    // Many small zstd chunks, so iteration goes through the chunk cache and its eviction.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("many_chunks.mcap");
    let mut w = McapWriter::create_chunked(&p, true, Some(4096)).unwrap();
    for k in 0..600u64 {
        w.write("/scan", k * 10, &scan(k)).unwrap();
        w.write("/odom", k * 10 + 5, &odometry(k)).unwrap();
    }
    w.finish().unwrap();
    let bag = Bag::open(&p).unwrap();
    assert!(bag.errors().is_empty(), "{:?}", bag.errors());
    assert_eq!(bag.message_count(), 1200);
    let scans = bag.read_all::<LaserScan>("/scan").unwrap();
    for (k, (t, s)) in scans.iter().enumerate() {
        assert_eq!(*t, k as u64 * 10);
        assert_eq!(format!("{s:?}"), format!("{:?}", scan(k as u64)));
    }
    let odom = bag.read_all::<Odometry>("/odom").unwrap();
    assert!(
        odom.iter()
            .enumerate()
            .all(|(k, (_, o))| *o == odometry(k as u64))
    );
    // Random access in reverse order still gives the right payloads.
    let all: Vec<_> = bag.messages(&MessageFilter::all()).collect();
    for m in all.iter().rev().step_by(37) {
        assert!(m.decode().is_ok());
    }
}
