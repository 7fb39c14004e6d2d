//! Bad input: every shared bag truncated at 50 random offsets and with bytes flipped at 50
//! random positions; zero-length files, wrong message encodings, unknown schemas, corrupt
//! `.db3`. Nothing may panic, problems must name where they are, and messages before the damage
//! must still come back.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

use bags::*;

const BAGS: [&str; 4] = [
    "aces.mcap",
    "fr079.mcap",
    "kitti_00_000000-000005.mcap",
    "nuscenes_one_sweep_six_cameras.mcap",
];

fn shared(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/bags")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIP: real bag {} is missing", p.display());
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

/// A small deterministic generator (xorshift64*), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Decodes every message (typed where the type is known); returns how many failed.
fn decode_everything(bag: &Bag) -> usize {
    BagReport::inspect(bag, false)
        .topics
        .iter()
        .map(|t| t.decode_failures)
        .sum()
}

#[test]
fn truncated_at_50_random_offsets() {
    for name in BAGS {
        let Some(p) = shared(name) else { continue };
        let full = std::fs::read(&p).unwrap();
        let clean = Bag::from_mcap_bytes(&full, name);
        let mut rng = Rng(0x5eed ^ full.len() as u64);
        let mut offsets: Vec<usize> = (0..50).map(|_| rng.below(full.len())).collect();
        offsets.sort();
        let mut last_count = 0;
        for (i, off) in offsets.into_iter().enumerate() {
            let bag = Bag::from_mcap_bytes(&full[..off], name);
            assert!(
                !bag.errors().is_empty(),
                "{name} truncated at {off}: no error reported"
            );
            assert!(
                bag.errors().iter().any(|e| e.contains("offset")),
                "{name}@{off}: {:?}",
                bag.errors()
            );
            assert!(
                bag.message_count() >= last_count,
                "{name}@{off}: fewer messages than a shorter prefix"
            );
            last_count = bag.message_count();
            // What comes back is exactly the clean bag's messages with those log times/topics.
            for m in bag.messages(&MessageFilter::all().topics([
                "/scan",
                "/velodyne_points",
                "/lidar_top",
            ])) {
                assert!(
                    clean
                        .messages(
                            &MessageFilter::all()
                                .topics([m.topic.name.as_str()])
                                .time_range(m.log_time, m.log_time + 1)
                        )
                        .any(|c| c.data == m.data)
                );
            }
            if i % 5 == 0 {
                // Complete messages are unchanged by a cut; decoding a fifth of the cuts is enough.
                decode_everything(&bag);
            }
        }
        // Cut inside the summary: every message is still there.
        let bag = Bag::from_mcap_bytes(&full[..full.len() - 20], name);
        assert_eq!(
            bag.message_count(),
            clean.message_count(),
            "{name}: {:?}",
            bag.errors()
        );
        assert!(!bag.errors().is_empty());
    }
}

#[test]
fn bytes_flipped_at_50_random_positions() {
    for name in BAGS {
        let Some(p) = shared(name) else { continue };
        let full = std::fs::read(&p).unwrap();
        let clean = Bag::from_mcap_bytes(&full, name).message_count();
        let mut rng = Rng(0xf11b ^ full.len() as u64);
        let mut noticed = 0;
        for _ in 0..50 {
            let mut bytes = full.clone();
            let at = rng.below(bytes.len());
            bytes[at] ^= 1 + (rng.next() % 255) as u8;
            let bag = Bag::from_mcap_bytes(&bytes, name);
            let failures = decode_everything(&bag);
            if !bag.errors().is_empty() || failures > 0 || bag.message_count() != clean {
                noticed += 1;
            }
            for e in bag.errors() {
                assert!(e.contains(name), "error does not name the file: {e}");
            }
        }
        eprintln!(
            "{name}: 50 single-byte corruptions, {noticed} detected (the rest hit payload bytes, which CDR cannot check)"
        );
    }
}

#[test]
fn damaged_files_on_disk_still_report() {
    let Some(p) = shared("aces.mcap") else { return };
    let full = std::fs::read(&p).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &full[..full.len() / 2]).unwrap();
    let r = BagReport::for_path(&cut, false);
    assert_eq!(r.exit_code(), 2);
    assert!(
        r.message_count > 5000,
        "half the bag still reads: {}",
        r.message_count
    );
    assert!(r.topics.iter().any(|t| t.name == "/scan" && t.count > 1000));
    assert!(
        r.errors
            .iter()
            .any(|e| e.contains("cut.mcap") && e.contains("offset")),
        "{:?}",
        r.errors
    );
    let j = r.to_json();
    assert!(
        j["topics"].is_array()
            && j["duration_s"].is_number()
            && !j["errors"].as_array().unwrap().is_empty()
    );
}

#[test]
fn zero_length_and_garbage_files() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = Bag::open(&empty).unwrap_err();
    assert!(e.to_string().contains("empty"), "{e}");
    let r = BagReport::for_path(&empty, false);
    assert_eq!(r.exit_code(), 2);
    assert!(r.errors[0].contains("empty.mcap"));
    let junk = dir.path().join("junk.bin");
    std::fs::write(&junk, b"hello world, not a bag").unwrap();
    assert!(matches!(
        Bag::open(&junk),
        Err(BagError::UnknownFormat { .. })
    ));
    let missing = dir.path().join("nope.mcap");
    assert!(matches!(Bag::open(&missing), Err(BagError::Io { .. })));
    // MCAP magic only
    let magic = dir.path().join("magic.mcap");
    std::fs::write(&magic, b"\x89MCAP0\r\n").unwrap();
    let b = Bag::open(&magic).unwrap();
    assert_eq!(b.message_count(), 0);
    assert!(!b.errors().is_empty());
    // a corrupt .db3
    let db = dir.path().join("bad.db3");
    let mut bytes = b"SQLite format 3\0".to_vec();
    bytes.extend(std::iter::repeat_n(0xAB, 4000));
    std::fs::write(&db, bytes).unwrap();
    let r = BagReport::for_path(&db, false);
    assert_eq!(r.exit_code(), 2);
    assert!(r.errors[0].contains("bad.db3"), "{:?}", r.errors);
}

#[test]
fn wrong_encoding_and_unknown_schema_are_listed() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("odd.mcap");
    let mut w = McapWriter::create(&p).unwrap();
    w.write("/scan", 1, &common::scan(1)).unwrap();
    // An unknown type whose schema references a type it does not define.
    w.add_topic_with_schema("/mystery", "acme_msgs/msg/Widget", "acme_msgs/Gear gear\n")
        .unwrap();
    w.write_raw("/mystery", 2, 2, &[0, 1, 0, 0, 1, 2, 3, 4])
        .unwrap();
    // Garbage on a known type: decode failure with topic and log time.
    w.write_raw("/scan", 3, 3, &[0, 1, 0, 0, 9]).unwrap();
    w.finish().unwrap();
    let r = BagReport::for_path(&p, false);
    assert_eq!(r.exit_code(), 2);
    assert!(
        r.errors
            .iter()
            .any(|e| e.contains("/mystery") && e.contains("acme_msgs/msg/Gear")),
        "{:?}",
        r.errors
    );
    assert!(
        r.errors
            .iter()
            .any(|e| e.contains("/scan") && e.contains("log time 3")),
        "{:?}",
        r.errors
    );
    assert_eq!(
        r.topics
            .iter()
            .find(|t| t.name == "/scan")
            .unwrap()
            .decode_failures,
        1
    );

    // A wrong message encoding (json instead of cdr), written with the raw mcap writer.
    let p2 = dir.path().join("json.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&p2).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let s = w
            .add_schema(
                "sensor_msgs/msg/LaserScan",
                "ros2msg",
                bags::defs::schema_text("sensor_msgs/msg/LaserScan")
                    .unwrap()
                    .as_bytes(),
            )
            .unwrap();
        let c = w
            .add_channel(s, "/scan", "json", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: 0,
                log_time: 1,
                publish_time: 1,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let r = BagReport::for_path(&p2, false);
    assert_eq!(r.exit_code(), 2);
    assert_eq!(r.topics[0].count, 1);
    assert!(
        r.errors.iter().any(|e| e.contains("\"json\" is not cdr")),
        "{:?}",
        r.errors
    );
    let bag = Bag::open(&p2).unwrap();
    let err = bag
        .messages(&MessageFilter::all())
        .next()
        .unwrap()
        .decode_as::<LaserScan>()
        .unwrap_err();
    assert!(err.to_string().contains("/scan"), "{err}");
}

#[test]
fn crc_mismatch_in_our_own_bags_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("crc.mcap");
    let mut w = McapWriter::create(&p).unwrap();
    for k in 0..20u64 {
        w.write("/scan", k, &common::scan(k)).unwrap();
    }
    w.finish().unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    // Flip a byte inside the first range value of the first scan (a payload byte).
    let needle = 1.0f32.to_le_bytes();
    let at = bytes.windows(4).position(|w| w == needle).unwrap();
    bytes[at] ^= 0x55;
    let bag = Bag::from_mcap_bytes(&bytes, "crc.mcap");
    assert_eq!(bag.message_count(), 20, "the messages are still returned");
    assert!(
        bag.errors()
            .iter()
            .any(|e| e.contains("CRC mismatch") && e.contains("offset")),
        "{:?}",
        bag.errors()
    );
}

#[test]
fn corrupt_metadata_yaml_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    let mut w = Rosbag2Writer::create(&dir, Storage::Sqlite3, 100).unwrap();
    w.write("/scan", 1, &common::scan(1)).unwrap();
    w.finish().unwrap();
    std::fs::write(
        dir.join("metadata.yaml"),
        "rosbag2_bagfile_information: [unclosed",
    )
    .unwrap();
    let r = BagReport::for_path(&dir, false);
    assert_eq!(r.exit_code(), 2);
    assert!(r.errors[0].contains("metadata.yaml"), "{:?}", r.errors);
    // Without metadata.yaml the splits in the directory are still read, with a warning.
    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let bag = Bag::open(&dir).unwrap();
    assert_eq!(bag.message_count(), 1);
    assert!(bag.errors()[0].contains("metadata.yaml"));
}

/// Offsets of the top-level chunk records (opcode 0x06) of an MCAP file.
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == 0x06 {
            out.push(pos);
        }
        if bytes[pos] == 0x02 {
            break;
        }
        pos += 9 + len;
    }
    out
}

/// A zstd-chunked bag of 40 scans in several chunks, with the third chunk's header claiming
/// `claim` uncompressed bytes. Returns the bytes, the patched chunk's offset and how many
/// messages the chunks before it hold.
fn bag_with_lying_chunk(claim: u64) -> (Vec<u8>, usize, usize) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lying.mcap");
    let mut w = McapWriter::create_chunked(&p, true, Some(600)).unwrap();
    for k in 0..40u64 {
        w.write("/scan", k, &common::scan(k)).unwrap();
    }
    w.finish().unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    let chunks = chunk_offsets(&bytes);
    assert!(
        chunks.len() >= 4,
        "want several chunks, got {}",
        chunks.len()
    );
    let clean = Bag::from_mcap_bytes(&bytes, "lying.mcap");
    assert!(clean.errors().is_empty(), "{:?}", clean.errors());
    // Messages before the third chunk: what the file cut there holds.
    let at = chunks[2];
    let before = Bag::from_mcap_bytes(&bytes[..at], "cut").message_count();
    assert!(before > 0);
    // Chunk body: message_start_time, message_end_time, then uncompressed_size.
    bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&claim.to_le_bytes());
    (bytes, at, before)
}

/// The system allocator, recording the largest single allocation each thread asks for.
struct PeakAlloc;

thread_local! {
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = PEAK.try_with(|p| p.set(p.get().max(size)));
}

// SAFETY: every call forwards to `System` unchanged; `note` neither allocates nor unwinds.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

fn assert_lying_chunk_reported(claim: u64) {
    let (bytes, at, before) = bag_with_lying_chunk(claim);
    PEAK.with(|p| p.set(0));
    let bag = Bag::from_mcap_bytes(&bytes, "lying.mcap");
    let payloads: usize = bag
        .messages(&MessageFilter::all())
        .map(|m| m.data.len())
        .sum();
    let peak = PEAK.with(|p| p.get());
    assert!(
        peak < 1 << 20,
        "reading a {} byte file ({payloads} payload bytes) allocated {peak} bytes at once",
        bytes.len()
    );
    let hit = bag
        .errors()
        .iter()
        .find(|e| e.contains("lying.mcap") && e.contains(&format!("chunk at offset {at}")))
        .unwrap_or_else(|| panic!("no error names the chunk at {at}: {:?}", bag.errors()));
    assert!(hit.contains(&claim.to_string()), "{hit}");
    assert!(
        bag.message_count() >= before,
        "{} < {before}",
        bag.message_count()
    );
    assert!(
        bag.message_count() < 40,
        "the lying chunk's messages are skipped"
    );
    let times: Vec<u64> = bag
        .messages(&MessageFilter::all())
        .map(|m| {
            assert!(!m.data.is_empty());
            m.log_time
        })
        .collect();
    assert_eq!(times[..before], (0..before as u64).collect::<Vec<_>>()[..]);
}

#[test]
fn chunk_header_claiming_a_terabyte_is_refused_without_allocating_it() {
    assert_lying_chunk_reported(1 << 40);
}

#[test]
fn chunk_header_claiming_more_than_its_compressed_bytes_can_hold_is_refused() {
    // Under the size cap but far more than a few hundred zstd bytes can expand to.
    assert_lying_chunk_reported(200 << 20);
}
