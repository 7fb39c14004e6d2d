//! Opening bags (`.mcap`, `.db3`, rosbag2 directories) and iterating their messages in log-time
//! order. Damage never aborts a read: what could be read is kept and every problem is listed in
//! [`Bag::errors`] with the file and byte offset (or table) where it was found.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use mcap::records::Record;

use crate::cdr::{self, Struct};
use crate::error::BagError;
use crate::msgs::RosMessage;
use crate::schema::{Schema, canonical_type};

/// The storage a bag was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagFormat {
    /// One MCAP file.
    Mcap,
    /// One rosbag2 sqlite3 file.
    Sqlite3,
    /// A rosbag2 directory with `metadata.yaml` and split files.
    Directory,
}

/// One topic of a bag.
#[derive(Debug, Clone)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message type as stored (`sensor_msgs/msg/LaserScan`).
    pub type_name: String,
    /// Message encoding (`cdr`).
    pub encoding: String,
    /// Schema encoding (`ros2msg`), empty when the bag stores none.
    pub schema_encoding: String,
    /// Schema text stored in the bag (or the built-in one for `.db3`).
    pub schema_text: Option<String>,
    /// Messages read.
    pub count: usize,
    /// First log time (ns).
    pub first_time: Option<u64>,
    /// Last log time (ns).
    pub last_time: Option<u64>,
    schema: Option<Arc<Schema>>,
    schema_error: Option<String>,
}

impl TopicInfo {
    /// The compiled schema, when the bag has a usable one.
    pub fn schema(&self) -> Option<&Arc<Schema>> {
        self.schema.as_ref()
    }
    /// Why the topic cannot be decoded, if it cannot.
    pub fn schema_error(&self) -> Option<&str> {
        self.schema_error.as_deref()
    }
    /// Mean message rate (Hz) over the topic's span; `None` with fewer than two messages.
    pub fn frequency_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_time?, self.last_time?);
        (self.count > 1 && b > a).then(|| (self.count - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

struct RawMessage {
    topic: u32,
    log_time: u64,
    publish_time: u64,
    loc: Loc,
}

/// Where a message's payload lives.
enum Loc {
    /// A slice of the mapped file (or of a `.db3` blob).
    Bytes(Bytes),
    /// A span of a compressed chunk's payload arena, rebuilt on demand.
    Chunk { chunk: u32, start: u32, len: u32 },
}

impl RawMessage {
    fn len(&self) -> usize {
        match &self.loc {
            Loc::Bytes(b) => b.len(),
            Loc::Chunk { len, .. } => *len as usize,
        }
    }
}

/// A compressed chunk, kept compressed; its payloads are decompressed when iterated.
struct LazyChunk {
    header: mcap::records::ChunkHeader,
    data: Bytes,
    /// Total length of its message payloads, counted when the chunk was indexed.
    arena_len: usize,
}

/// How many decompressed chunks [`Bag`] keeps while iterating.
const CHUNK_CACHE: usize = 4;

/// The most bytes one compressed chunk may decompress to. Recorders write chunks of a few
/// MiB (one large image or cloud makes a chunk as big as that message); a header claiming
/// more is taken as corrupt rather than allocated, so iterating holds at most
/// `CHUNK_CACHE` such chunks.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The most output bytes one input byte of `compression` can produce: a zstd RLE block
/// turns 4 bytes into 128 KiB, an LZ4 match-length byte adds 255 bytes.
fn max_expansion(compression: &str) -> Option<u64> {
    match compression {
        "zstd" => Some(32 * 1024),
        "lz4" => Some(256),
        _ => None,
    }
}

/// Checks what a compressed chunk's header claims against what its `compressed_len` bytes
/// can hold and against [`MAX_CHUNK_BYTES`], before anything is allocated for it.
fn check_chunk_size(
    header: &mcap::records::ChunkHeader,
    compressed_len: usize,
) -> Result<(), String> {
    let claim = header.uncompressed_size;
    let codec = header.compression.as_str();
    let ratio = max_expansion(codec)
        .ok_or_else(|| format!("compression {codec:?} is not supported (zstd, lz4)"))?;
    let can_hold = (compressed_len as u64).saturating_mul(ratio);
    if claim > can_hold {
        return Err(format!(
            "header claims {claim} uncompressed bytes, but its {compressed_len} {codec} bytes expand to at most {can_hold} (corrupt header)"
        ));
    }
    if claim > MAX_CHUNK_BYTES {
        return Err(format!(
            "header claims {claim} uncompressed bytes, more than the {MAX_CHUNK_BYTES} a chunk may hold"
        ));
    }
    Ok(())
}

/// Decompresses `chunk` and concatenates its message payloads in record order (the layout
/// recorded at open time).
fn chunk_arena(chunk: &LazyChunk) -> Bytes {
    let mut arena = Vec::with_capacity(chunk.arena_len);
    if let Ok(reader) = mcap::read::ChunkReader::new(chunk.header.clone(), &chunk.data) {
        for r in reader {
            match r {
                Ok(Record::Message { data, .. }) => arena.extend_from_slice(&data),
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    Bytes::from(arena)
}

/// Which messages to iterate: topic names and a log-time range `[start_ns, end_ns)`.
#[derive(Debug, Clone, Default)]
pub struct MessageFilter {
    topics: Option<Vec<String>>,
    start_ns: Option<u64>,
    end_ns: Option<u64>,
}

impl MessageFilter {
    /// Every message.
    pub fn all() -> Self {
        Self::default()
    }
    /// Only these topics.
    pub fn topics<I: IntoIterator<Item = S>, S: Into<String>>(mut self, topics: I) -> Self {
        self.topics = Some(topics.into_iter().map(Into::into).collect());
        self
    }
    /// Only log times in `[start_ns, end_ns)`.
    pub fn time_range(mut self, start_ns: u64, end_ns: u64) -> Self {
        self.start_ns = Some(start_ns);
        self.end_ns = Some(end_ns);
        self
    }
}

/// One message of the bag (its payload shares the bag's storage).
#[derive(Debug, Clone)]
pub struct MessageRef<'a> {
    /// Its topic.
    pub topic: &'a TopicInfo,
    /// Log (receive) time, ns.
    pub log_time: u64,
    /// Publish time, ns (equal to the log time in `.db3`).
    pub publish_time: u64,
    /// The serialised (CDR) bytes.
    pub data: Bytes,
}

impl<'a> MessageRef<'a> {
    /// Decodes with the topic's schema into a dynamic [`Struct`].
    pub fn decode(&self) -> Result<Struct, BagError> {
        let schema = self.topic.schema.as_ref().ok_or_else(|| BagError::Type {
            type_name: self.topic.type_name.clone(),
            problem: format!(
                "topic {} cannot be decoded: {}",
                self.topic.name,
                self.topic.schema_error.as_deref().unwrap_or("no schema")
            ),
        })?;
        cdr::decode_shared(schema, &self.data).map_err(|source| BagError::Message {
            topic: self.topic.name.clone(),
            log_time: self.log_time,
            source,
        })
    }

    /// Decodes into a typed message, checking that the topic carries that type.
    pub fn decode_as<T: RosMessage>(&self) -> Result<T, BagError> {
        if self.topic.type_name != T::TYPE_NAME
            && canonical_type(&self.topic.type_name, "") != T::TYPE_NAME
        {
            return Err(BagError::Type {
                type_name: self.topic.type_name.clone(),
                problem: format!("topic {} is not {}", self.topic.name, T::TYPE_NAME),
            });
        }
        let s = self.decode()?;
        T::from_owned(s).map_err(|source| BagError::Message {
            topic: self.topic.name.clone(),
            log_time: self.log_time,
            source,
        })
    }
}

/// Options for [`Bag::open_with`].
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenOptions {
    /// Draw an indicatif progress bar on stderr (hidden when stderr is not a terminal).
    pub progress: bool,
}

/// An opened bag: topics, messages sorted by log time, and the problems met while reading.
pub struct Bag {
    path: PathBuf,
    format: BagFormat,
    topics: Vec<TopicInfo>,
    messages: Vec<RawMessage>,
    errors: Vec<String>,
    files: Vec<PathBuf>,
    chunks: Vec<LazyChunk>,
    cache: std::sync::Mutex<std::collections::VecDeque<(u32, Bytes)>>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("format", &self.format)
            .field("topics", &self.topics.len())
            .field("messages", &self.messages.len())
            .field("errors", &self.errors)
            .finish()
    }
}

const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

#[derive(Default)]
struct Collector {
    topics: Vec<TopicInfo>,
    by_name: HashMap<String, u32>,
    messages: Vec<RawMessage>,
    errors: Vec<String>,
    chunks: Vec<LazyChunk>,
}

impl Collector {
    fn topic(
        &mut self,
        name: &str,
        type_name: &str,
        encoding: &str,
        schema_encoding: &str,
        schema_text: Option<String>,
    ) -> u32 {
        if let Some(&i) = self.by_name.get(name) {
            let t = &mut self.topics[i as usize];
            if t.schema_text.is_none() && schema_text.is_some() {
                t.schema_text = schema_text;
                t.schema_encoding = schema_encoding.to_string();
            }
            if t.type_name != type_name && !type_name.is_empty() {
                self.errors.push(format!(
                    "topic {name}: recorded with two types, {} and {type_name}; decoding uses {}",
                    t.type_name, t.type_name
                ));
            }
            return i;
        }
        let i = self.topics.len() as u32;
        self.topics.push(TopicInfo {
            name: name.to_string(),
            type_name: type_name.to_string(),
            encoding: encoding.to_string(),
            schema_encoding: schema_encoding.to_string(),
            schema_text,
            count: 0,
            first_time: None,
            last_time: None,
            schema: None,
            schema_error: None,
        });
        self.by_name.insert(name.to_string(), i);
        i
    }

    fn push(&mut self, topic: u32, log_time: u64, publish_time: u64, data: Bytes) {
        self.push_at(topic, log_time, publish_time, Loc::Bytes(data));
    }

    fn push_at(&mut self, topic: u32, log_time: u64, publish_time: u64, loc: Loc) {
        self.messages.push(RawMessage {
            topic,
            log_time,
            publish_time,
            loc,
        });
    }

    fn finish(mut self, path: PathBuf, format: BagFormat, files: Vec<PathBuf>) -> Bag {
        self.messages.sort_by_key(|m| m.log_time);
        for m in &self.messages {
            let t = &mut self.topics[m.topic as usize];
            t.count += 1;
            t.first_time = Some(t.first_time.map_or(m.log_time, |f| f.min(m.log_time)));
            t.last_time = Some(t.last_time.map_or(m.log_time, |l| l.max(m.log_time)));
        }
        for t in &mut self.topics {
            let problem = if t.encoding != "cdr" {
                Some(format!("message encoding {:?} is not cdr", t.encoding))
            } else {
                match (&t.schema_text, t.schema_encoding.as_str()) {
                    (None, _) => Some(
                        "the bag stores no message definition and the type is not built in"
                            .to_string(),
                    ),
                    (Some(_), enc) if enc != "ros2msg" => Some(format!(
                        "schema encoding {enc:?} is not supported (only ros2msg)"
                    )),
                    (Some(text), _) => match Schema::parse(&t.type_name, text) {
                        Ok(s) => {
                            t.schema = Some(Arc::new(s));
                            None
                        }
                        Err(e) => Some(format!("schema does not parse: {e}")),
                    },
                }
            };
            if let Some(p) = problem {
                self.errors.push(format!(
                    "topic {} ({}): {p}; its {} messages are listed but not decoded",
                    t.name, t.type_name, t.count
                ));
                t.schema_error = Some(p);
            }
        }
        Bag {
            path,
            format,
            topics: self.topics,
            messages: self.messages,
            errors: self.errors,
            files,
            chunks: self.chunks,
            cache: Default::default(),
        }
    }
}

fn progress_bar(enabled: bool, len: u64, what: &str) -> indicatif::ProgressBar {
    if !enabled {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} ({eta})")
    {
        pb.set_style(style);
    }
    pb.set_message(what.to_string());
    pb
}

impl Bag {
    /// Opens a `.mcap` file, a `.db3` file, or a rosbag2 directory.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        Self::open_with(path, &OpenOptions::default())
    }

    /// Like [`Bag::open`], with options.
    pub fn open_with(path: impl AsRef<Path>, options: &OpenOptions) -> Result<Bag, BagError> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|source| BagError::Io {
            path: path.into(),
            source,
        })?;
        if meta.is_dir() {
            return open_dir(path, options);
        }
        let mut c = Collector::default();
        let format = read_file_into(path, &mut c, options)?;
        Ok(c.finish(path.into(), format, vec![path.into()]))
    }

    /// Reads an MCAP file already in memory (`label` names it in errors).
    pub fn from_mcap_bytes(bytes: &[u8], label: &str) -> Bag {
        let mut c = Collector::default();
        read_mcap(
            &Bytes::copy_from_slice(bytes),
            label,
            &mut c,
            &indicatif::ProgressBar::hidden(),
        );
        c.finish(label.into(), BagFormat::Mcap, vec![label.into()])
    }

    /// The payload of `m`, decompressing its chunk if it is not among the last few used.
    fn payload(&self, m: &RawMessage) -> Bytes {
        match &m.loc {
            Loc::Bytes(b) => b.clone(),
            &Loc::Chunk { chunk, start, len } => {
                let (start, len) = (start as usize, len as usize);
                let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
                let arena = match cache.iter().find(|(c, _)| *c == chunk) {
                    Some((_, a)) => a.clone(),
                    None => {
                        let a = chunk_arena(&self.chunks[chunk as usize]);
                        if cache.len() >= CHUNK_CACHE {
                            cache.pop_front();
                        }
                        cache.push_back((chunk, a.clone()));
                        a
                    }
                };
                if start + len <= arena.len() {
                    arena.slice(start..start + len)
                } else {
                    Bytes::new()
                }
            }
        }
    }

    /// The path opened.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The storage format.
    pub fn format(&self) -> BagFormat {
        self.format
    }
    /// The storage files read (one, or the splits of a directory).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
    /// Topics in the order first seen.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }
    /// The topic called `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }
    /// Problems found while reading (empty for a clean bag).
    pub fn errors(&self) -> &[String] {
        &self.errors
    }
    /// Number of messages read.
    pub fn message_count(&self) -> usize {
        self.messages.len()
    }
    /// Total bytes of serialised message data.
    pub fn data_bytes(&self) -> usize {
        self.messages.iter().map(RawMessage::len).sum()
    }
    /// First log time (ns).
    pub fn start_time(&self) -> Option<u64> {
        self.messages.first().map(|m| m.log_time)
    }
    /// Last log time (ns).
    pub fn end_time(&self) -> Option<u64> {
        self.messages.last().map(|m| m.log_time)
    }
    /// Span of the log times, in seconds (0 for fewer than two messages).
    pub fn duration_s(&self) -> f64 {
        match (self.start_time(), self.end_time()) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Messages in log-time order (ties in file order) that pass `filter`.
    pub fn messages<'a>(
        &'a self,
        filter: &MessageFilter,
    ) -> impl Iterator<Item = MessageRef<'a>> + 'a {
        let wanted: Option<Vec<bool>> = filter.topics.as_ref().map(|names| {
            self.topics
                .iter()
                .map(|t| names.contains(&t.name))
                .collect()
        });
        let start = filter
            .start_ns
            .map_or(0, |s| self.messages.partition_point(|m| m.log_time < s));
        let end_ns = filter.end_ns;
        self.messages[start..]
            .iter()
            .take_while(move |m| end_ns.is_none_or(|e| m.log_time < e))
            .filter(move |m| wanted.as_ref().is_none_or(|w| w[m.topic as usize]))
            .map(move |m| MessageRef {
                topic: &self.topics[m.topic as usize],
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: self.payload(m),
            })
    }

    /// Decodes every message of `topic` as `T`, with its log time.
    pub fn read_all<T: RosMessage>(&self, topic: &str) -> Result<Vec<(u64, T)>, BagError> {
        if self.topic(topic).is_none() {
            return Err(BagError::Topic {
                topic: topic.into(),
                problem: format!("not in bag {}", self.path.display()),
            });
        }
        self.messages(&MessageFilter::all().topics([topic]))
            .map(|m| Ok((m.log_time, m.decode_as::<T>()?)))
            .collect()
    }
}

fn read_file_into(
    path: &Path,
    c: &mut Collector,
    options: &OpenOptions,
) -> Result<BagFormat, BagError> {
    let io = |source| BagError::Io {
        path: path.into(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    if len == 0 {
        return Err(BagError::Empty { path: path.into() });
    }
    // SAFETY: the map is read-only and private to this process; like every mmap reader we
    // assume the bag is not truncated or rewritten by another process while it is open. If the
    // map cannot be made (pipes, some network file systems) the file is read into memory.
    let bytes = match unsafe { memmap2::Mmap::map(&file) } {
        Ok(map) => Bytes::from_owner(map),
        Err(_) => Bytes::from(std::fs::read(path).map_err(io)?),
    };
    if bytes.starts_with(SQLITE_MAGIC) {
        drop(bytes);
        read_db3(path, c)?;
        return Ok(BagFormat::Sqlite3);
    }
    if bytes.starts_with(&MCAP_MAGIC[..5])
        || (bytes.len() < 8 && MCAP_MAGIC.starts_with(&bytes))
        || path.extension().is_some_and(|e| e == "mcap")
    {
        let pb = progress_bar(
            options.progress && bytes.len() > 64 << 20,
            bytes.len() as u64,
            "reading",
        );
        read_mcap(&bytes, &path.display().to_string(), c, &pb);
        pb.finish_and_clear();
        return Ok(BagFormat::Mcap);
    }
    let head: Vec<u8> = bytes.iter().take(8).copied().collect();
    Err(BagError::UnknownFormat {
        path: path.into(),
        detail: format!("first bytes {head:02x?}"),
    })
}

/// What one MCAP file's records have defined so far.
struct McapState<'a> {
    file: &'a Bytes,
    label: &'a str,
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, u32>,
    orphan: BTreeMap<u16, usize>,
}

/// Reads top-level MCAP records with our own framing so that every problem has an offset;
/// message payloads stay slices of `file` (no copy) unless their chunk is compressed.
fn read_mcap(file: &Bytes, label: &str, c: &mut Collector, pb: &indicatif::ProgressBar) {
    let buf: &[u8] = file;
    if buf.len() < 8 || &buf[..8] != MCAP_MAGIC {
        c.errors.push(format!(
            "{label}: offset 0: no MCAP magic (file is {} bytes)",
            buf.len()
        ));
        if buf.len() < 8 {
            return;
        }
    }
    let mut st = McapState {
        file,
        label,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        orphan: BTreeMap::new(),
    };
    let mut pos = 8usize;
    let mut seen_chunks: Vec<usize> = Vec::new();
    let mut clean_end = false;
    let mut damage_at: Option<usize> = None;
    while pos < buf.len() {
        if seen_chunks.len().is_multiple_of(64) {
            pb.set_position(pos as u64);
        }
        match frame(buf, pos) {
            Err(problem) => {
                c.errors.push(format!(
                    "{label}: offset {pos}: {problem}; {} messages read before it",
                    c.messages.len()
                ));
                let salvaged = st.salvage_chunk(pos, c);
                if salvaged > 0 {
                    c.errors.push(format!("{label}: offset {pos}: salvaged {salvaged} complete messages from the cut-off chunk"));
                }
                damage_at = Some(pos);
                break;
            }
            Ok((op, body_start, next)) => {
                if op == 0x06 {
                    seen_chunks.push(pos);
                }
                let done = st.record(op, body_start, next, pos, c);
                pos = next;
                if done {
                    clean_end = true;
                    break;
                }
            }
        }
    }
    if clean_end && (buf.len() < pos + 8 || &buf[pos..pos + 8] != MCAP_MAGIC) {
        c.errors.push(format!(
            "{label}: offset {pos}: no end magic after the footer (truncated?)"
        ));
    }
    if !clean_end && damage_at.is_none() {
        c.errors.push(format!(
            "{label}: offset {pos}: file ends without a footer record (truncated?)"
        ));
        damage_at = Some(pos);
    }
    if let Some(at) = damage_at {
        st.recover_from_summary(at, &seen_chunks, c);
    }
    for (id, n) in std::mem::take(&mut st.orphan) {
        c.errors.push(format!(
            "{label}: {n} messages on channel id {id}, which has no Channel record; skipped"
        ));
    }
}

/// Frames one record at `pos`: (opcode, offset of its body, offset of the next record).
fn frame(buf: &[u8], pos: usize) -> Result<(u8, usize, usize), String> {
    if buf.len() - pos < 9 {
        return Err(format!(
            "record header needs 9 bytes, only {} left (truncated)",
            buf.len() - pos
        ));
    }
    let op = buf[pos];
    let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap_or([0xff; 8]));
    let avail = (buf.len() - pos - 9) as u64;
    if len > avail {
        return Err(format!(
            "record opcode 0x{op:02x} claims {len} bytes, only {avail} left (truncated or corrupt length)"
        ));
    }
    Ok((op, pos + 9, pos + 9 + len as usize))
}

/// Offset of a chunk's records, given the offset of its body.
fn rstart_of(body_start: usize, header: &mcap::records::ChunkHeader) -> usize {
    body_start + 8 + 8 + 8 + 4 + 4 + header.compression.len() + 8
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap_or([0; 8]))
}

impl McapState<'_> {
    /// Handles the record whose body is `file[start..end]`; true at the footer.
    fn record(&mut self, op: u8, start: usize, end: usize, pos: usize, c: &mut Collector) -> bool {
        let label = self.label;
        let body = &self.file[start..end];
        match op {
            0x02 => return true, // footer
            // header, message/chunk/attachment/metadata indexes, statistics, summary offsets, data end
            0x01 | 0x07 | 0x08 | 0x0A | 0x0B | 0x0D | 0x0E | 0x0F => return false,
            0x05 => {
                self.message(start, end, pos, c);
                return false;
            }
            _ => {}
        }
        let record = match mcap::parse_record(op, body) {
            Ok(r) => r,
            Err(e) => {
                c.errors.push(format!(
                    "{label}: offset {pos}: record opcode 0x{op:02x} does not parse: {e}"
                ));
                return false;
            }
        };
        match record {
            Record::Chunk { header, data } => {
                let before = c.messages.len();
                let (t0, t1) = (header.message_start_time, header.message_end_time);
                if header.compression.is_empty() {
                    // Records start after the fixed fields and the compression string.
                    let rstart = rstart_of(start, &header);
                    let rend = rstart + data.len();
                    if header.uncompressed_crc != 0 {
                        let crc = crc32fast::hash(&self.file[rstart..rend]);
                        if crc != header.uncompressed_crc {
                            c.errors.push(format!("{label}: chunk at offset {pos}: CRC mismatch (stored {:08x}, computed {crc:08x}): its messages may be corrupt", header.uncompressed_crc));
                        }
                    }
                    self.chunk_records(rstart, rend, pos, c);
                } else {
                    if let Err(problem) = check_chunk_size(&header, data.len()) {
                        c.errors.push(format!(
                            "{label}: chunk at offset {pos}: {problem}; its messages are skipped"
                        ));
                        return false;
                    }
                    let mut lazy = LazyChunk {
                        header: header.clone(),
                        data: self.file.slice(
                            rstart_of(start, &header)..rstart_of(start, &header) + data.len(),
                        ),
                        arena_len: 0,
                    };
                    let reader = match mcap::read::ChunkReader::new(header, &data) {
                        Ok(r) => r,
                        Err(e) => {
                            c.errors
                                .push(format!("{label}: chunk at offset {pos}: {e}"));
                            return false;
                        }
                    };
                    // Index the payloads by their place in the chunk's payload arena; the arena
                    // itself is dropped and rebuilt when the messages are iterated.
                    let mut arena_len = 0usize;
                    let mut spans: Vec<(u16, u64, u64, usize, usize)> = Vec::new();
                    for inner in reader {
                        match inner {
                            Ok(Record::Message { header, data }) => {
                                spans.push((
                                    header.channel_id,
                                    header.log_time,
                                    header.publish_time,
                                    arena_len,
                                    data.len(),
                                ));
                                arena_len += data.len();
                            }
                            Ok(r) => self.define(r, c),
                            Err(e) => {
                                c.errors.push(format!("{label}: chunk at offset {pos}: {e} ({} messages read from this chunk before it)", spans.len()));
                                break;
                            }
                        }
                    }
                    let ci = c.chunks.len() as u32;
                    lazy.arena_len = arena_len;
                    c.chunks.push(lazy);
                    for (ch, lt, pt, s, n) in spans {
                        match self.channels.get(&ch) {
                            Some(&t) => c.push_at(
                                t,
                                lt,
                                pt,
                                Loc::Chunk {
                                    chunk: ci,
                                    start: s as u32,
                                    len: n as u32,
                                },
                            ),
                            None => *self.orphan.entry(ch).or_default() += 1,
                        }
                    }
                }
                let outside = c.messages[before..]
                    .iter()
                    .filter(|m| m.log_time < t0 || m.log_time > t1)
                    .count();
                if outside > 0 && t1 >= t0 {
                    c.errors.push(format!("{label}: chunk at offset {pos}: {outside} messages have log times outside the chunk's range {t0}..{t1} ns (corrupt?)"));
                }
            }
            r => self.define(r, c),
        }
        false
    }

    /// Reads the records of an uncompressed chunk lying in `file[rstart..rend]`.
    fn chunk_records(
        &mut self,
        rstart: usize,
        rend: usize,
        pos: usize,
        c: &mut Collector,
    ) -> usize {
        let label = self.label;
        let before = c.messages.len();
        let mut p = rstart;
        while p < rend {
            match frame(&self.file[..rend], p) {
                Ok((iop, s, e)) => {
                    if iop == 0x05 {
                        self.message(s, e, p, c);
                    } else if matches!(iop, 0x03 | 0x04) {
                        match mcap::parse_record(iop, &self.file[s..e]) {
                            Ok(r) => self.define(r, c),
                            Err(err) => c.errors.push(format!("{label}: offset {p} (in chunk at {pos}): record opcode 0x{iop:02x} does not parse: {err}")),
                        }
                    }
                    p = e;
                }
                Err(problem) => {
                    c.errors.push(format!("{label}: offset {p} (in chunk at {pos}): {problem}; {} messages read from this chunk before it", c.messages.len() - before));
                    break;
                }
            }
        }
        c.messages.len() - before
    }

    /// A chunk cut short by the end of the file: if it is uncompressed, its complete records
    /// are still readable. Returns how many messages were salvaged.
    fn salvage_chunk(&mut self, pos: usize, c: &mut Collector) -> usize {
        let b: &[u8] = self.file;
        let s = pos + 9;
        if b.get(pos) != Some(&0x06) || b.len() < s + 40 {
            return 0;
        }
        let compression_len = u32::from_le_bytes([b[s + 28], b[s + 29], b[s + 30], b[s + 31]]);
        if compression_len != 0 {
            return 0; // a compressed stream cut short cannot be decoded
        }
        let rstart = s + 40;
        let rend = rstart
            .saturating_add(le_u64(b, s + 32) as usize)
            .min(b.len());
        self.chunk_records(rstart, rend, pos, c)
    }

    /// A message record whose body is `file[start..end]`.
    fn message(&mut self, start: usize, end: usize, pos: usize, c: &mut Collector) {
        if end - start < 22 {
            c.errors.push(format!(
                "{}: offset {pos}: message record of {} bytes is shorter than its 22-byte header",
                self.label,
                end - start
            ));
            return;
        }
        let b = &self.file[..];
        let channel = u16::from_le_bytes([b[start], b[start + 1]]);
        let (log_time, publish_time) = (le_u64(b, start + 6), le_u64(b, start + 14));
        self.push(
            channel,
            log_time,
            publish_time,
            self.file.slice(start + 22..end),
            c,
        );
    }

    fn push(
        &mut self,
        channel: u16,
        log_time: u64,
        publish_time: u64,
        data: Bytes,
        c: &mut Collector,
    ) {
        match self.channels.get(&channel) {
            Some(&t) => c.push(t, log_time, publish_time, data),
            None => *self.orphan.entry(channel).or_default() += 1,
        }
    }

    /// Schema and channel records.
    fn define(&mut self, r: Record<'_>, c: &mut Collector) {
        match r {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert((
                    header.name,
                    header.encoding,
                    data.into_owned(),
                ));
            }
            Record::Channel(ch) => {
                if self.channels.contains_key(&ch.id) {
                    return;
                }
                let (type_name, enc, text) = match self.schemas.get(&ch.schema_id) {
                    Some((n, e, d)) => (
                        n.clone(),
                        e.clone(),
                        Some(String::from_utf8_lossy(d).into_owned()),
                    ),
                    None => (String::new(), String::new(), None),
                };
                let i = c.topic(&ch.topic, &type_name, &ch.message_encoding, &enc, text);
                self.channels.insert(ch.id, i);
            }
            Record::Message { header, data } => self.push(
                header.channel_id,
                header.log_time,
                header.publish_time,
                Bytes::copy_from_slice(&data),
                c,
            ),
            _ => {}
        }
    }

    /// After damage at `damage_at`, reads the chunks past it that the summary's chunk index lists.
    fn recover_from_summary(&mut self, damage_at: usize, seen_chunks: &[usize], c: &mut Collector) {
        let buf: &[u8] = self.file;
        // Footer: opcode 0x02, length 20, then the end magic.
        let n = buf.len();
        if n < 8 + 29 + 8 || &buf[n - 8..] != MCAP_MAGIC {
            return;
        }
        let f = n - 8 - 29;
        if buf[f] != 0x02 {
            return;
        }
        let summary_start = le_u64(buf, f + 9) as usize;
        if summary_start == 0 || summary_start >= f {
            return;
        }
        let mut pos = summary_start;
        let mut chunk_offsets = Vec::new();
        while pos < f {
            let Ok((op, s, e)) = frame(buf, pos) else {
                break;
            };
            match mcap::parse_record(op, &buf[s..e]) {
                Ok(Record::ChunkIndex(ci)) => chunk_offsets.push(ci.chunk_start_offset as usize),
                Ok(r @ (Record::Schema { .. } | Record::Channel(_))) => self.define(r, c),
                _ => {}
            }
            pos = e;
        }
        let mut recovered = 0;
        for off in chunk_offsets
            .into_iter()
            .filter(|&o| o > damage_at && o < n && !seen_chunks.contains(&o))
        {
            if let Ok((0x06, s, e)) = frame(buf, off) {
                self.record(0x06, s, e, off, c);
                recovered += 1;
            }
        }
        if recovered > 0 {
            c.errors.push(format!("{}: recovered {recovered} chunks after the damage at offset {damage_at} through the summary's chunk index", self.label));
        }
    }
}

fn read_db3(path: &Path, c: &mut Collector) -> Result<(), BagError> {
    use rusqlite::{Connection, OpenFlags};
    let label = path.display().to_string();
    let sq = |e: rusqlite::Error| BagError::Sqlite {
        path: path.into(),
        detail: e.to_string(),
    };
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(sq)?;
    // Jazzy and later store definitions; older bags rely on the built-in ones.
    let mut defs: HashMap<String, (String, String)> = HashMap::new();
    if let Ok(mut st) = conn
        .prepare("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")
    {
        let rows = st.query_map([], |r| {
            Ok((
                r.get::<_, String>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
            ))
        });
        if let Ok(rows) = rows {
            for (t, e, d) in rows.flatten() {
                if !d.is_empty() {
                    defs.insert(t, (e, d));
                }
            }
        }
    }
    let mut ids: HashMap<i64, u32> = HashMap::new();
    {
        let mut st = conn
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(sq)?;
        let rows = st
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(sq)?;
        for row in rows {
            match row {
                Ok((id, name, ty, fmt)) => {
                    let (enc, text) = match defs.get(&ty) {
                        Some((e, d)) => (e.clone(), Some(d.clone())),
                        None => ("ros2msg".to_string(), crate::defs::schema_text(&ty)),
                    };
                    let i = c.topic(&name, &ty, &fmt, &enc, text);
                    ids.insert(id, i);
                }
                Err(e) => c.errors.push(format!("{label}: topics table: {e}")),
            }
        }
    }
    let mut st = conn
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(sq)?;
    let rows = st
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, Vec<u8>>(2)?,
            ))
        })
        .map_err(sq)?;
    let mut orphan: BTreeMap<i64, usize> = BTreeMap::new();
    let mut n = 0usize;
    for row in rows {
        match row {
            Ok((tid, ts, data)) => {
                n += 1;
                match ids.get(&tid) {
                    Some(&t) => c.push(t, ts.max(0) as u64, ts.max(0) as u64, Bytes::from(data)),
                    None => *orphan.entry(tid).or_default() += 1,
                }
            }
            Err(e) => {
                c.errors
                    .push(format!("{label}: messages table, after row {n}: {e}"));
                break;
            }
        }
    }
    for (id, k) in orphan {
        c.errors.push(format!(
            "{label}: {k} messages with topic_id {id}, which the topics table lacks; skipped"
        ));
    }
    Ok(())
}

/// What a rosbag2 `metadata.yaml` says that reading needs; other keys are ignored.
#[derive(serde::Deserialize)]
struct Metadata {
    rosbag2_bagfile_information: BagfileInformation,
}

#[derive(serde::Deserialize, Default)]
#[serde(default)]
struct BagfileInformation {
    compression_format: String,
    compression_mode: String,
    relative_file_paths: Vec<String>,
    topics_with_message_count: Vec<TopicMessageCount>,
}

#[derive(serde::Deserialize, Default)]
#[serde(default)]
struct TopicMessageCount {
    topic_metadata: TopicMetadata,
    message_count: u64,
}

#[derive(serde::Deserialize, Default)]
#[serde(default)]
struct TopicMetadata {
    name: String,
}

fn open_dir(dir: &Path, options: &OpenOptions) -> Result<Bag, BagError> {
    let meta_path = dir.join("metadata.yaml");
    let mut c = Collector::default();
    let mut files = Vec::new();
    let mut expected: Vec<(String, u64)> = Vec::new();
    let listed: Vec<PathBuf> = match std::fs::read_to_string(&meta_path) {
        Ok(text) => {
            let info = serde_saphyr::from_str::<Metadata>(&text)
                .map_err(|e| BagError::Metadata {
                    path: meta_path.clone(),
                    detail: e.to_string(),
                })?
                .rosbag2_bagfile_information;
            if !info.compression_mode.is_empty() {
                c.errors.push(format!(
                    "{}: compression_mode {:?} ({}) is not supported; compressed splits will not read",
                    meta_path.display(),
                    info.compression_mode,
                    info.compression_format
                ));
            }
            expected.extend(
                info.topics_with_message_count
                    .into_iter()
                    .map(|t| (t.topic_metadata.name, t.message_count)),
            );
            info.relative_file_paths
                .iter()
                .map(|p| dir.join(p))
                .collect()
        }
        Err(e) => {
            let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
                .map_err(|source| BagError::Io {
                    path: dir.into(),
                    source,
                })?
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "mcap" || x == "db3"))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(BagError::UnknownFormat {
                    path: dir.into(),
                    detail: format!(
                        "directory without metadata.yaml ({e}) and without .mcap/.db3 files"
                    ),
                });
            }
            c.errors.push(format!(
                "{}: {e}; reading the {} bag files found in the directory",
                meta_path.display(),
                found.len()
            ));
            found
        }
    };
    for f in listed {
        if !f.exists() {
            c.errors.push(format!(
                "{}: split file {} listed in metadata.yaml is missing",
                dir.display(),
                f.display()
            ));
            continue;
        }
        match read_file_into(&f, &mut c, options) {
            Ok(_) => files.push(f),
            Err(e) => c.errors.push(e.to_string()),
        }
    }
    let mut bag = c.finish(dir.into(), BagFormat::Directory, files);
    for (name, n) in expected {
        let got = bag.topic(&name).map_or(0, |t| t.count) as u64;
        if got != n {
            bag.errors.push(format!(
                "{}: metadata.yaml lists {n} messages on {name}, the files hold {got}",
                dir.display()
            ));
        }
    }
    Ok(bag)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `metadata.yaml` as `ros2 bag record` writes it (Jazzy, version 8): nested QoS lists,
    /// QoS as an embedded YAML string (older versions), a null `custom_data`, keys not read.
    const RECORDED: &str = r#"rosbag2_bagfile_information:
  version: 8
  storage_identifier: mcap
  duration:
    nanoseconds: 5012345678
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 120
  topics_with_message_count:
    - topic_metadata:
        name: /scan
        type: sensor_msgs/msg/LaserScan
        serialization_format: cdr
        offered_qos_profiles:
          - history: 3
            depth: 0
            reliability: 1
            durability: 2
            deadline:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_5f0a
      message_count: 100
    - topic_metadata:
        name: /tf
        type: tf2_msgs/msg/TFMessage
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n  reliability: 1\n"
        type_description_hash: RIHS01_9e1c
      message_count: 20
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - rec_0.mcap
    - rec_1.mcap
  files:
    - path: rec_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 5012345678
      message_count: 120
  custom_data: ~
  ros_distro: jazzy
"#;

    #[test]
    fn recorded_metadata_yaml_reads() {
        let info = serde_saphyr::from_str::<Metadata>(RECORDED)
            .unwrap()
            .rosbag2_bagfile_information;
        assert_eq!(info.relative_file_paths, ["rec_0.mcap", "rec_1.mcap"]);
        let counts: Vec<(&str, u64)> = info
            .topics_with_message_count
            .iter()
            .map(|t| (t.topic_metadata.name.as_str(), t.message_count))
            .collect();
        assert_eq!(counts, [("/scan", 100), ("/tf", 20)]);
        assert!(info.compression_mode.is_empty() && info.compression_format.is_empty());
    }

    #[test]
    fn metadata_yaml_without_the_bag_key_is_an_error() {
        assert!(serde_saphyr::from_str::<Metadata>("version: 8\n").is_err());
    }
}
