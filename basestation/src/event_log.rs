//! The mission's durable event log: an append-only, fsync'd JSON-lines file
//! (`STATE/mission.jsonl`) that the live basestation passes to its
//! [`Mission`](crate::mission::Mission) as the [`EventSink`], and replays on a restart.

use std::io::{BufRead, Seek, Write};
use std::path::{Path, PathBuf};

use semantic_map::SemanticMap;
use thiserror::Error;

use crate::mission::{Event, EventSink, Mission, MissionConfig};
use crate::team::TeamMember;

/// Why the mission log could not be used.
#[derive(Debug, Error)]
pub enum LogError {
    /// Reading or writing the log failed.
    #[error("mission log {path}: {source}")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A log line is not an event (other than a torn last line, which is dropped).
    #[error("mission log {path}: line {line}: {message}")]
    Corrupt {
        /// The log file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// An append-only, fsync'd JSON-lines event log.
pub struct EventLog {
    path: PathBuf,
    file: std::fs::File,
}

impl EventLog {
    /// Opens (creating) the log and reads the events already in it. A torn last line (a
    /// crash mid-write) is dropped and truncated away.
    pub fn open(path: &Path) -> Result<(EventLog, Vec<Event>), LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let (events, good_len) = if path.exists() {
            read_events(path)?
        } else {
            (Vec::new(), 0)
        };
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .read(true)
            .write(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        file.set_len(good_len).map_err(io)?;
        file.seek(std::io::SeekFrom::End(0)).map_err(io)?;
        Ok((
            EventLog {
                path: path.to_path_buf(),
                file,
            },
            events,
        ))
    }

    /// Appends one event durably.
    pub fn append(&mut self, event: &Event) -> Result<(), LogError> {
        let mut line = serde_json::to_string(event).expect("events serialise");
        line.push('\n');
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// The events of an existing log and the length of its good part (without a torn last line).
fn read_events(path: &Path) -> Result<(Vec<Event>, u64), LogError> {
    let io = |source| LogError::Io {
        path: path.to_path_buf(),
        source,
    };
    let reader = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let lines: Vec<String> = reader.lines().collect::<Result<_, _>>().map_err(io)?;
    let text_len = std::fs::metadata(path).map_err(io)?.len();
    let ends_with_newline = text_len == 0 || {
        let bytes = std::fs::read(path).map_err(io)?;
        bytes.last() == Some(&b'\n')
    };
    let mut events = Vec::new();
    let mut good_len = 0u64;
    for (i, line) in lines.iter().enumerate() {
        let last = i + 1 == lines.len();
        match serde_json::from_str::<Event>(line) {
            Ok(event) => {
                events.push(event);
                good_len += line.len() as u64 + 1;
            }
            Err(_) if last && !ends_with_newline => break,
            Err(e) => {
                return Err(LogError::Corrupt {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: e.to_string(),
                });
            }
        }
    }
    Ok((events, good_len))
}

impl EventSink for EventLog {
    fn append(&mut self, event: &Event) -> std::io::Result<()> {
        EventLog::append(self, event).map_err(std::io::Error::other)
    }
}

/// The mission of the log at `path`: its events replayed (none for a new log), recording to
/// it from now on.
pub fn resume(
    config: MissionConfig,
    team: Vec<TeamMember>,
    prior: SemanticMap,
    path: &Path,
) -> Result<Mission, LogError> {
    let (log, events) = EventLog::open(path)?;
    Ok(Mission::resume(config, team, prior, &events, Box::new(log)))
}
