//! The durable store-and-forward outbox: every reliable message (delta batch, outcome) is
//! written ahead to an append-only log and fsynced before it is sent, and stays there until
//! the basestation acknowledges it; after a link drop or a restart (even `kill -9`) the
//! unacknowledged entries are sent again. Sequence numbers continue across restarts.
//!
//! Log format (`outbox.log`): records `[len: u32 LE][crc32: u32 LE][postcard body]`. A record
//! cut off at the end of the file (a write torn by a crash, never reported as accepted) is
//! truncated on open; a bad record followed by more data is corruption and refused with its
//! offset. When acknowledged entries make up most of the log it is compacted: live entries
//! are written to a new file, fsynced, and renamed over the old one.

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use protocol::Stream;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Most bytes one entry may have.
pub const MAX_ENTRY_BYTES: usize = 64 << 20;
/// Compaction starts once this many bytes of the log are dead (acknowledged).
pub const COMPACT_DEAD_BYTES: u64 = 1 << 20;

/// Outbox failures; each names the file.
#[derive(Debug, Error)]
pub enum OutboxError {
    /// A file system operation failed.
    #[error("outbox {path}: {action}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// The log holds a damaged record that is not a torn tail.
    #[error("outbox {path}: corrupt record at byte {offset}: {problem}")]
    Corrupt {
        /// The log.
        path: PathBuf,
        /// Where.
        offset: u64,
        /// What is wrong.
        problem: String,
    },
    /// A push out of sequence or too large.
    #[error("outbox {path}: {problem}")]
    Refused {
        /// The log.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

#[derive(Debug, Serialize, Deserialize)]
enum Record {
    /// First record of a compacted log: the counters of everything dropped.
    Header { next: [u64; 2], acked: [u64; 2] },
    /// A new entry.
    Put {
        stream: Stream,
        seq: u64,
        bytes: Vec<u8>,
    },
    /// Cumulative acknowledgement.
    Ack { stream: Stream, up_to: u64 },
}

fn index(stream: Stream) -> usize {
    match stream {
        Stream::Deltas => 0,
        Stream::Outcomes => 1,
    }
}

/// What [`Outbox::open`] found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Records read.
    pub records: usize,
    /// Unacknowledged entries restored, per stream (`[deltas, outcomes]`).
    pub restored: [usize; 2],
    /// Bytes of a torn last record that were cut off.
    pub truncated_bytes: u64,
}

/// The durable outbox of one agent.
#[derive(Debug)]
pub struct Outbox {
    path: PathBuf,
    file: File,
    entries: [BTreeMap<u64, Vec<u8>>; 2],
    next: [u64; 2],
    acked: [u64; 2],
    log_bytes: u64,
    live_bytes: u64,
    fsync: bool,
}

fn frame(record: &Record) -> Vec<u8> {
    let body = postcard::to_allocvec(record).expect("serialising to a Vec cannot fail");
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

fn io(path: &Path, action: &'static str) -> impl FnOnce(std::io::Error) -> OutboxError {
    let path = path.to_path_buf();
    move |source| OutboxError::Io {
        path,
        action,
        source,
    }
}

fn sync_dir(dir: &Path) -> Result<(), OutboxError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir, "fsync folder"))
}

impl Outbox {
    /// Opens (or creates) the outbox in `dir`, restoring unacknowledged entries.
    pub fn open(dir: &Path) -> Result<(Outbox, Recovery), OutboxError> {
        fs::create_dir_all(dir).map_err(io(dir, "create folder"))?;
        let path = dir.join("outbox.log");
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(io(&path, "open"))?;
        let mut data = Vec::new();
        file.read_to_end(&mut data).map_err(io(&path, "read"))?;
        let mut outbox = Outbox {
            path: path.clone(),
            file,
            entries: [BTreeMap::new(), BTreeMap::new()],
            next: [1, 1],
            acked: [0, 0],
            log_bytes: 0,
            live_bytes: 0,
            fsync: true,
        };
        let mut recovery = Recovery::default();
        let mut at = 0usize;
        while at < data.len() {
            let rest = &data[at..];
            let corrupt = |problem: String| OutboxError::Corrupt {
                path: path.clone(),
                offset: at as u64,
                problem,
            };
            if rest.len() < 8 {
                break; // torn header
            }
            let len = u32::from_le_bytes(rest[0..4].try_into().expect("4 bytes")) as usize;
            let crc = u32::from_le_bytes(rest[4..8].try_into().expect("4 bytes"));
            if len > MAX_ENTRY_BYTES + 64 {
                if at + 8 + len >= data.len() {
                    break;
                }
                return Err(corrupt(format!("length {len} exceeds the limit")));
            }
            if rest.len() < 8 + len {
                break; // torn body
            }
            let body = &rest[8..8 + len];
            if crc32fast::hash(body) != crc {
                if 8 + len == rest.len() {
                    break; // a torn last record whose length made it in
                }
                return Err(corrupt("checksum mismatch".into()));
            }
            let record: Record = postcard::from_bytes(body)
                .map_err(|e| corrupt(format!("undecodable record: {e}")))?;
            outbox.replay(record);
            recovery.records += 1;
            at += 8 + len;
        }
        if at < data.len() {
            recovery.truncated_bytes = (data.len() - at) as u64;
            outbox
                .file
                .set_len(at as u64)
                .map_err(io(&path, "truncate torn tail"))?;
            outbox.file.sync_all().map_err(io(&path, "fsync"))?;
        }
        outbox
            .file
            .seek(SeekFrom::End(0))
            .map_err(io(&path, "seek"))?;
        outbox.log_bytes = at as u64;
        recovery.restored = [outbox.entries[0].len(), outbox.entries[1].len()];
        Ok((outbox, recovery))
    }

    /// Turns fsync off (benchmarks of the cost only; never in an agent).
    pub fn set_fsync(&mut self, on: bool) {
        self.fsync = on;
    }

    fn replay(&mut self, record: Record) {
        match record {
            Record::Header { next, acked } => {
                self.next = next;
                self.acked = acked;
            }
            Record::Put { stream, seq, bytes } => {
                let i = index(stream);
                self.next[i] = self.next[i].max(seq + 1);
                if seq > self.acked[i] {
                    self.live_bytes += bytes.len() as u64 + 16;
                    self.entries[i].insert(seq, bytes);
                }
            }
            Record::Ack { stream, up_to } => {
                self.apply_ack(index(stream), up_to);
            }
        }
    }

    fn apply_ack(&mut self, i: usize, up_to: u64) -> usize {
        if up_to <= self.acked[i] {
            return 0;
        }
        self.acked[i] = up_to;
        let keep = self.entries[i].split_off(&(up_to + 1));
        let gone = std::mem::replace(&mut self.entries[i], keep);
        for bytes in gone.values() {
            self.live_bytes = self.live_bytes.saturating_sub(bytes.len() as u64 + 16);
        }
        gone.len()
    }

    fn append(&mut self, record: &Record) -> Result<(), OutboxError> {
        let bytes = frame(record);
        self.file
            .write_all(&bytes)
            .map_err(io(&self.path, "append"))?;
        if self.fsync {
            self.file.sync_data().map_err(io(&self.path, "fsync"))?;
        }
        self.log_bytes += bytes.len() as u64;
        Ok(())
    }

    /// The sequence number the next entry of `stream` must have.
    pub fn next_seq(&self, stream: Stream) -> u64 {
        self.next[index(stream)]
    }

    /// Highest acknowledged sequence number of `stream`.
    pub fn acked(&self, stream: Stream) -> u64 {
        self.acked[index(stream)]
    }

    /// Stores an entry durably (returns once it is on disk). `seq` must be
    /// [`Outbox::next_seq`].
    pub fn push(&mut self, stream: Stream, seq: u64, bytes: Vec<u8>) -> Result<(), OutboxError> {
        let i = index(stream);
        if seq != self.next[i] {
            return Err(OutboxError::Refused {
                path: self.path.clone(),
                problem: format!(
                    "{stream} entry {seq} is out of sequence (next is {})",
                    self.next[i]
                ),
            });
        }
        if bytes.len() > MAX_ENTRY_BYTES {
            return Err(OutboxError::Refused {
                path: self.path.clone(),
                problem: format!(
                    "{stream} entry {seq} has {} bytes (limit {MAX_ENTRY_BYTES})",
                    bytes.len()
                ),
            });
        }
        let record = Record::Put { stream, seq, bytes };
        self.append(&record)?;
        let Record::Put { bytes, .. } = record else {
            unreachable!()
        };
        self.next[i] = seq + 1;
        self.live_bytes += bytes.len() as u64 + 16;
        self.entries[i].insert(seq, bytes);
        Ok(())
    }

    /// Records a cumulative acknowledgement; returns how many entries left. Acks beyond what
    /// was created are clamped (a confused peer cannot make entries vanish before they exist).
    pub fn ack(&mut self, stream: Stream, up_to: u64) -> Result<usize, OutboxError> {
        let i = index(stream);
        let up_to = up_to.min(self.next[i] - 1);
        if up_to <= self.acked[i] {
            return Ok(0);
        }
        self.append(&Record::Ack { stream, up_to })?;
        let removed = self.apply_ack(i, up_to);
        if self.log_bytes.saturating_sub(self.live_bytes) > COMPACT_DEAD_BYTES
            && self.live_bytes * 2 < self.log_bytes
        {
            self.compact()?;
        }
        Ok(removed)
    }

    /// The unacknowledged entries of `stream`, oldest first.
    pub fn unacked(&self, stream: Stream) -> impl Iterator<Item = (u64, &[u8])> {
        self.entries[index(stream)]
            .iter()
            .map(|(s, b)| (*s, b.as_slice()))
    }

    /// One unacknowledged entry.
    pub fn get(&self, stream: Stream, seq: u64) -> Option<&[u8]> {
        self.entries[index(stream)].get(&seq).map(Vec::as_slice)
    }

    /// Number of unacknowledged entries of `stream`.
    pub fn len(&self, stream: Stream) -> usize {
        self.entries[index(stream)].len()
    }

    /// `true` when nothing waits for an acknowledgement.
    pub fn is_empty(&self) -> bool {
        self.entries.iter().all(BTreeMap::is_empty)
    }

    /// Size of the log file, bytes.
    pub fn log_bytes(&self) -> u64 {
        self.log_bytes
    }

    /// Rewrites the log with only the live entries (atomic: write, fsync, rename, fsync).
    pub fn compact(&mut self) -> Result<(), OutboxError> {
        let tmp = self.path.with_extension("log.tmp");
        let mut out = Vec::new();
        out.extend(frame(&Record::Header {
            next: self.next,
            acked: self.acked,
        }));
        for stream in Stream::ALL {
            for (seq, bytes) in &self.entries[index(stream)] {
                out.extend(frame(&Record::Put {
                    stream,
                    seq: *seq,
                    bytes: bytes.clone(),
                }));
            }
        }
        {
            let mut f = File::create(&tmp).map_err(io(&tmp, "create"))?;
            f.write_all(&out).map_err(io(&tmp, "write"))?;
            f.sync_all().map_err(io(&tmp, "fsync"))?;
        }
        fs::rename(&tmp, &self.path).map_err(io(&self.path, "rename compacted log"))?;
        if let Some(dir) = self.path.parent() {
            sync_dir(dir)?;
        }
        self.file = OpenOptions::new()
            .read(true)
            .append(true)
            .open(&self.path)
            .map_err(io(&self.path, "reopen"))?;
        self.log_bytes = out.len() as u64;
        Ok(())
    }
}

/// Reads, increments and durably stores the boot counter in `dir/boot` (1 on first start).
pub fn next_boot(dir: &Path) -> Result<u64, OutboxError> {
    fs::create_dir_all(dir).map_err(io(dir, "create folder"))?;
    let path = dir.join("boot");
    let previous = match fs::read_to_string(&path) {
        Ok(text) => text
            .trim()
            .parse::<u64>()
            .map_err(|e| OutboxError::Corrupt {
                path: path.clone(),
                offset: 0,
                problem: format!("boot counter \"{}\": {e}", text.trim()),
            })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(io(&path, "read")(e)),
    };
    let boot = previous + 1;
    let tmp = dir.join("boot.tmp");
    {
        let mut f = File::create(&tmp).map_err(io(&tmp, "create"))?;
        f.write_all(boot.to_string().as_bytes())
            .map_err(io(&tmp, "write"))?;
        f.sync_all().map_err(io(&tmp, "fsync"))?;
    }
    fs::rename(&tmp, &path).map_err(io(&path, "rename"))?;
    sync_dir(dir)?;
    Ok(boot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_survive_reopen_and_acks_remove_them() {
        let dir = tempfile::tempdir().unwrap();
        {
            let (mut o, r) = Outbox::open(dir.path()).unwrap();
            assert_eq!(r, Recovery::default());
            for seq in 1..=5 {
                o.push(Stream::Deltas, seq, vec![seq as u8; 10]).unwrap();
            }
            o.push(Stream::Outcomes, 1, b"done".to_vec()).unwrap();
            assert_eq!(o.ack(Stream::Deltas, 3).unwrap(), 3);
        }
        let (mut o, r) = Outbox::open(dir.path()).unwrap();
        assert_eq!(r.restored, [2, 1]);
        assert_eq!(o.next_seq(Stream::Deltas), 6);
        assert_eq!(
            o.unacked(Stream::Deltas)
                .map(|(s, _)| s)
                .collect::<Vec<_>>(),
            vec![4, 5]
        );
        assert!(o.push(Stream::Deltas, 9, vec![]).is_err());
        assert_eq!(
            o.ack(Stream::Deltas, 100).unwrap(),
            2,
            "clamped to what exists"
        );
        assert_eq!(o.acked(Stream::Deltas), 5);
    }

    #[test]
    fn torn_tail_is_truncated_and_corruption_refused() {
        let dir = tempfile::tempdir().unwrap();
        {
            let (mut o, _) = Outbox::open(dir.path()).unwrap();
            o.push(Stream::Deltas, 1, vec![1; 100]).unwrap();
            o.push(Stream::Deltas, 2, vec![2; 100]).unwrap();
        }
        let log = dir.path().join("outbox.log");
        let len = fs::metadata(&log).unwrap().len();
        // Tear the last record.
        let f = OpenOptions::new().write(true).open(&log).unwrap();
        f.set_len(len - 30).unwrap();
        drop(f);
        let (o, r) = Outbox::open(dir.path()).unwrap();
        assert_eq!(r.restored, [1, 0]);
        assert!(r.truncated_bytes > 0);
        assert_eq!(o.next_seq(Stream::Deltas), 2);
        drop(o);
        // Flip a byte in the first record while a second follows: refused.
        let (mut o, _) = Outbox::open(dir.path()).unwrap();
        o.push(Stream::Deltas, 2, vec![2; 100]).unwrap();
        drop(o);
        let mut data = fs::read(&log).unwrap();
        data[20] ^= 0xff;
        fs::write(&log, &data).unwrap();
        let e = Outbox::open(dir.path()).unwrap_err();
        assert!(e.to_string().contains("corrupt record at byte 0"), "{e}");
    }

    #[test]
    fn compaction_keeps_counters_and_live_entries() {
        let dir = tempfile::tempdir().unwrap();
        let (mut o, _) = Outbox::open(dir.path()).unwrap();
        o.set_fsync(false);
        for seq in 1..=400 {
            o.push(Stream::Deltas, seq, vec![0; 4096]).unwrap();
        }
        o.ack(Stream::Deltas, 390).unwrap();
        assert!(o.log_bytes() < 100_000, "compacted: {}", o.log_bytes());
        drop(o);
        let (o, r) = Outbox::open(dir.path()).unwrap();
        assert_eq!(r.restored, [10, 0]);
        assert_eq!(o.next_seq(Stream::Deltas), 401);
        assert_eq!(o.acked(Stream::Deltas), 390);
    }

    #[test]
    fn boot_counter_counts() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(next_boot(dir.path()).unwrap(), 1);
        assert_eq!(next_boot(dir.path()).unwrap(), 2);
        fs::write(dir.path().join("boot"), "x").unwrap();
        assert!(
            next_boot(dir.path())
                .unwrap_err()
                .to_string()
                .contains("boot counter")
        );
    }
}
