//! Writing bags: MCAP files with ROS 2 schemas (`ros2` profile, `ros2msg` schemas, `cdr`
//! messages), rosbag2 sqlite3 files, and rosbag2 directories with `metadata.yaml`.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::BagError;
use crate::msgs::RosMessage;
use crate::schema::canonical_type;

/// An MCAP writer for ROS 2 messages.
pub struct McapWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    path: PathBuf,
    channels: HashMap<String, (u16, String)>,
    sequence: u32,
}

fn mcap_err(path: &Path, e: mcap::McapError) -> BagError {
    BagError::Mcap {
        path: path.into(),
        detail: e.to_string(),
    }
}

impl McapWriter<BufWriter<File>> {
    /// Creates (truncates) `path`. Chunks are zstd-compressed when `compress` is set.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::create_with(path, false)
    }

    /// Like [`McapWriter::create`], choosing chunk compression.
    pub fn create_with(path: impl AsRef<Path>, compress: bool) -> Result<Self, BagError> {
        Self::create_chunked(path, compress, None)
    }

    /// Like [`McapWriter::create_with`], also choosing the chunk size in bytes (`None`: the
    /// library default).
    pub fn create_chunked(
        path: impl AsRef<Path>,
        compress: bool,
        chunk_size: Option<u64>,
    ) -> Result<Self, BagError> {
        let path = path.as_ref();
        let f = File::create(path).map_err(|source| BagError::Io {
            path: path.into(),
            source,
        })?;
        Self::with_options(BufWriter::new(f), path, compress, chunk_size)
    }
}

impl<W: Write + Seek> McapWriter<W> {
    /// Wraps any seekable writer (`label` names it in errors).
    pub fn new(w: W, label: impl AsRef<Path>, compress: bool) -> Result<Self, BagError> {
        Self::with_options(w, label, compress, None)
    }

    /// Wraps any seekable writer with a chunk size (`None`: the library default).
    pub fn with_options(
        w: W,
        label: impl AsRef<Path>,
        compress: bool,
        chunk_size: Option<u64>,
    ) -> Result<Self, BagError> {
        let path = label.as_ref().to_path_buf();
        let mut opts = mcap::WriteOptions::new();
        if let Some(n) = chunk_size {
            opts = opts.chunk_size(Some(n));
        }
        let inner = opts
            .profile("ros2")
            .library(concat!("spine-ht bags ", env!("CARGO_PKG_VERSION")))
            .compression(if compress {
                Some(mcap::Compression::Zstd)
            } else {
                None
            })
            .create(w)
            .map_err(|e| mcap_err(&path, e))?;
        Ok(McapWriter {
            inner,
            path,
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    /// Adds `topic` of a built-in type (`sensor_msgs/msg/LaserScan`, …) with its Humble schema.
    pub fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<(), BagError> {
        let text = crate::defs::schema_text(type_name).ok_or_else(|| BagError::Type {
            type_name: type_name.into(),
            problem: "no built-in definition; use add_topic_with_schema".into(),
        })?;
        self.add_topic_with_schema(topic, type_name, &text)
    }

    /// Adds `topic` with explicit `ros2msg` schema text.
    pub fn add_topic_with_schema(
        &mut self,
        topic: &str,
        type_name: &str,
        schema_text: &str,
    ) -> Result<(), BagError> {
        let type_name = canonical_type(type_name, "");
        if let Some((_, t)) = self.channels.get(topic) {
            if *t == type_name {
                return Ok(());
            }
            return Err(BagError::Topic {
                topic: topic.into(),
                problem: format!("already added as {t}, not {type_name}"),
            });
        }
        let path = self.path.clone();
        let schema = self
            .inner
            .add_schema(&type_name, "ros2msg", schema_text.as_bytes())
            .map_err(|e| mcap_err(&path, e))?;
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), String::new());
        let id = self
            .inner
            .add_channel(schema, topic, "cdr", &meta)
            .map_err(|e| mcap_err(&path, e))?;
        self.channels.insert(topic.to_string(), (id, type_name));
        Ok(())
    }

    /// Writes a typed message at `log_time_ns` (also its publish time), adding the topic if new.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        if !self.channels.contains_key(topic) {
            self.add_topic(topic, M::TYPE_NAME)?;
        }
        if self.channels[topic].1 != M::TYPE_NAME {
            return Err(BagError::Topic {
                topic: topic.into(),
                problem: format!("carries {}, not {}", self.channels[topic].1, M::TYPE_NAME),
            });
        }
        self.write_raw(topic, log_time_ns, log_time_ns, &msg.to_cdr())
    }

    /// Writes already-serialised CDR bytes on an added topic.
    pub fn write_raw(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        let (id, _) = self.channels.get(topic).ok_or_else(|| BagError::Topic {
            topic: topic.into(),
            problem: "not added".into(),
        })?;
        let header = mcap::records::MessageHeader {
            channel_id: *id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let path = self.path.clone();
        self.inner
            .write_to_known_channel(&header, cdr)
            .map_err(|e| mcap_err(&path, e))
    }

    /// Writes the summary and footer, and flushes.
    pub fn finish(mut self) -> Result<(), BagError> {
        let path = self.path.clone();
        self.inner.finish().map_err(|e| mcap_err(&path, e))?;
        let mut w = self.inner.into_inner();
        w.flush().map_err(|source| BagError::Io { path, source })
    }
}

/// A rosbag2 sqlite3 (`.db3`) writer: the `topics` and `messages` tables (and `schema`), as
/// rosbag2's sqlite3 storage plugin lays them out.
pub struct Db3Writer {
    conn: rusqlite::Connection,
    path: PathBuf,
    topics: HashMap<String, (i64, String)>,
    count: u64,
}

impl Db3Writer {
    /// Creates `path` (which must not exist).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref().to_path_buf();
        let sq = |e: rusqlite::Error| BagError::Sqlite {
            path: path.clone(),
            detail: e.to_string(),
        };
        let conn = rusqlite::Connection::open(&path).map_err(sq)?;
        conn.execute_batch(
            "PRAGMA journal_mode=MEMORY; PRAGMA synchronous=OFF;
             CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);
             INSERT INTO schema VALUES (3, 'humble');
             CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,metadata TEXT NOT NULL);
             CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,timestamp INTEGER NOT NULL, data BLOB NOT NULL);
             CREATE INDEX timestamp_idx ON messages (timestamp ASC);
             BEGIN;",
        )
        .map_err(sq)?;
        Ok(Db3Writer {
            conn,
            path,
            topics: HashMap::new(),
            count: 0,
        })
    }

    fn sq(&self, e: rusqlite::Error) -> BagError {
        BagError::Sqlite {
            path: self.path.clone(),
            detail: e.to_string(),
        }
    }

    /// Adds a topic row.
    pub fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<(), BagError> {
        if self.topics.contains_key(topic) {
            return Ok(());
        }
        let id = self.topics.len() as i64 + 1;
        self.conn
            .execute("INSERT INTO topics (id, name, type, serialization_format, offered_qos_profiles) VALUES (?1, ?2, ?3, 'cdr', '')", rusqlite::params![id, topic, canonical_type(type_name, "")])
            .map_err(|e| self.sq(e))?;
        self.topics
            .insert(topic.to_string(), (id, canonical_type(type_name, "")));
        Ok(())
    }

    /// Writes a typed message.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        time_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        self.add_topic(topic, M::TYPE_NAME)?;
        self.write_raw(topic, time_ns, &msg.to_cdr())
    }

    /// Writes CDR bytes on an added topic.
    pub fn write_raw(&mut self, topic: &str, time_ns: u64, cdr: &[u8]) -> Result<(), BagError> {
        let (id, _) = self.topics.get(topic).ok_or_else(|| BagError::Topic {
            topic: topic.into(),
            problem: "not added".into(),
        })?;
        let id = *id;
        self.conn
            .execute(
                "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                rusqlite::params![id, time_ns as i64, cdr],
            )
            .map_err(|e| self.sq(e))?;
        self.count += 1;
        Ok(())
    }

    /// Commits and closes.
    pub fn finish(self) -> Result<(), BagError> {
        self.conn.execute_batch("COMMIT;").map_err(|e| self.sq(e))?;
        self.conn.close().map_err(|(_, e)| BagError::Sqlite {
            path: self.path.clone(),
            detail: e.to_string(),
        })
    }
}

/// The storage of a rosbag2 directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// `.db3` splits (`storage_identifier: sqlite3`).
    Sqlite3,
    /// `.mcap` splits (`storage_identifier: mcap`).
    Mcap,
}

enum Split {
    Db3(Db3Writer),
    Mcap(Box<McapWriter<BufWriter<File>>>),
}

#[derive(Default)]
struct SplitStats {
    path: String,
    start: Option<u64>,
    end: Option<u64>,
    count: u64,
}

/// A rosbag2 directory writer: split files of at most `max_messages` each and `metadata.yaml`.
pub struct Rosbag2Writer {
    dir: PathBuf,
    storage: Storage,
    max_messages: u64,
    current: Option<Split>,
    splits: Vec<SplitStats>,
    topics: Vec<(String, String, u64)>,
}

impl Rosbag2Writer {
    /// Creates directory `dir` (which must not exist yet, as with `ros2 bag record -o`).
    pub fn create(
        dir: impl AsRef<Path>,
        storage: Storage,
        max_messages_per_split: u64,
    ) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        std::fs::create_dir(&dir).map_err(|source| BagError::Io {
            path: dir.clone(),
            source,
        })?;
        Ok(Rosbag2Writer {
            dir,
            storage,
            max_messages: max_messages_per_split.max(1),
            current: None,
            splits: Vec::new(),
            topics: Vec::new(),
        })
    }

    fn close_split(&mut self) -> Result<(), BagError> {
        match self.current.take() {
            Some(Split::Db3(w)) => w.finish(),
            Some(Split::Mcap(w)) => w.finish(),
            None => Ok(()),
        }
    }

    /// Writes a typed message, starting a new split when the current one is full.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        time_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        if self.current.is_none()
            || self
                .splits
                .last()
                .is_some_and(|s| s.count >= self.max_messages)
        {
            self.close_split()?;
            let stem = self
                .dir
                .file_name()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "bag".into());
            let ext = if self.storage == Storage::Sqlite3 {
                "db3"
            } else {
                "mcap"
            };
            let name = format!("{stem}_{}.{ext}", self.splits.len());
            let p = self.dir.join(&name);
            self.current = Some(match self.storage {
                Storage::Sqlite3 => Split::Db3(Db3Writer::create(&p)?),
                Storage::Mcap => Split::Mcap(Box::new(McapWriter::create(&p)?)),
            });
            self.splits.push(SplitStats {
                path: name,
                ..Default::default()
            });
        }
        match self.current.as_mut() {
            Some(Split::Db3(w)) => w.write(topic, time_ns, msg)?,
            Some(Split::Mcap(w)) => w.write(topic, time_ns, msg)?,
            None => unreachable!("a split was opened above"),
        }
        let s = self.splits.last_mut().expect("a split was opened above");
        s.count += 1;
        s.start = Some(s.start.map_or(time_ns, |a| a.min(time_ns)));
        s.end = Some(s.end.map_or(time_ns, |a| a.max(time_ns)));
        match self.topics.iter_mut().find(|t| t.0 == topic) {
            Some(t) => t.2 += 1,
            None => self
                .topics
                .push((topic.to_string(), M::TYPE_NAME.to_string(), 1)),
        }
        Ok(())
    }

    /// Closes the last split and writes `metadata.yaml` (rosbag2 metadata version 5).
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.close_split()?;
        let start = self
            .splits
            .iter()
            .filter_map(|s| s.start)
            .min()
            .unwrap_or(0);
        let end = self.splits.iter().filter_map(|s| s.end).max().unwrap_or(0);
        let total: u64 = self.splits.iter().map(|s| s.count).sum();
        let mut y = String::from("rosbag2_bagfile_information:\n  version: 5\n");
        y += &format!(
            "  storage_identifier: {}\n",
            if self.storage == Storage::Sqlite3 {
                "sqlite3"
            } else {
                "mcap"
            }
        );
        y += &format!(
            "  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {total}\n",
            end - start
        );
        y += "  topics_with_message_count:\n";
        for (name, ty, n) in &self.topics {
            y += &format!(
                "    - topic_metadata:\n        name: {name}\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: {n}\n"
            );
        }
        y += "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n";
        for s in &self.splits {
            y += &format!("    - {}\n", s.path);
        }
        y += "  files:\n";
        for s in &self.splits {
            let (a, b) = (s.start.unwrap_or(0), s.end.unwrap_or(0));
            y += &format!(
                "    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {a}\n      duration:\n        nanoseconds: {}\n      message_count: {}\n",
                s.path,
                b - a,
                s.count
            );
        }
        let p = self.dir.join("metadata.yaml");
        std::fs::write(&p, y).map_err(|source| BagError::Io {
            path: p.clone(),
            source,
        })?;
        Ok(self.dir)
    }
}
