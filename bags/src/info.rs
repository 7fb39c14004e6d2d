//! `bag-info`: a `ros2 bag info`-like report of a bag (topics, types, counts, duration,
//! frequency) plus every reading and decoding problem found.

use std::path::Path;

use serde_json::json;

use crate::bag::{Bag, MessageFilter, OpenOptions};
use crate::msgs::{self, RosMessage};
use crate::schema::canonical_type;

/// One topic's line of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicReport {
    /// Topic name.
    pub name: String,
    /// Message type.
    pub type_name: String,
    /// Messages read.
    pub count: usize,
    /// Mean rate over the topic's span (Hz).
    pub frequency_hz: Option<f64>,
    /// Messages that failed to decode.
    pub decode_failures: usize,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq)]
pub struct BagReport {
    /// The path inspected.
    pub path: String,
    /// Storage format (`mcap`, `sqlite3`, `directory`), empty if it could not be opened.
    pub format: String,
    /// Storage files read.
    pub files: Vec<String>,
    /// Per-topic lines.
    pub topics: Vec<TopicReport>,
    /// Messages read.
    pub message_count: usize,
    /// Bytes of message data.
    pub data_bytes: usize,
    /// First log time (ns).
    pub start_ns: Option<u64>,
    /// Last log time (ns).
    pub end_ns: Option<u64>,
    /// Span in seconds.
    pub duration_s: f64,
    /// Every problem found (empty for a clean bag).
    pub errors: Vec<String>,
}

fn typed_check<T: RosMessage>(s: crate::cdr::Struct) -> Result<(), String> {
    T::from_owned(s).map(|_| ()).map_err(|e| e.to_string())
}

fn check_typed(type_name: &str, s: crate::cdr::Struct) -> Result<(), String> {
    match type_name {
        msgs::PointCloud2::TYPE_NAME => msgs::PointCloud2::from_owned(s)
            .map_err(|e| e.to_string())
            .and_then(|c| c.points().map(|_| ()).map_err(|e| e.to_string())),
        msgs::LaserScan::TYPE_NAME => typed_check::<msgs::LaserScan>(s),
        msgs::Image::TYPE_NAME => typed_check::<msgs::Image>(s),
        msgs::CompressedImage::TYPE_NAME => typed_check::<msgs::CompressedImage>(s),
        msgs::CameraInfo::TYPE_NAME => typed_check::<msgs::CameraInfo>(s),
        msgs::Odometry::TYPE_NAME => typed_check::<msgs::Odometry>(s),
        msgs::TfMessage::TYPE_NAME => typed_check::<msgs::TfMessage>(s),
        msgs::NavSatFix::TYPE_NAME => typed_check::<msgs::NavSatFix>(s),
        msgs::Imu::TYPE_NAME => typed_check::<msgs::Imu>(s),
        msgs::PoseStamped::TYPE_NAME => typed_check::<msgs::PoseStamped>(s),
        msgs::MarkerArray::TYPE_NAME => typed_check::<msgs::MarkerArray>(s),
        _ => Ok(()),
    }
}

impl BagReport {
    /// Opens `path` and inspects it; an unopenable bag gives a report whose `errors` say why.
    pub fn for_path(path: &Path, progress: bool) -> BagReport {
        match Bag::open_with(path, &OpenOptions { progress }) {
            Ok(bag) => BagReport::inspect(&bag, progress),
            Err(e) => BagReport {
                path: path.display().to_string(),
                format: String::new(),
                files: Vec::new(),
                topics: Vec::new(),
                message_count: 0,
                data_bytes: 0,
                start_ns: None,
                end_ns: None,
                duration_s: 0.0,
                errors: vec![e.to_string()],
            },
        }
    }

    /// Reports on an open bag, decoding every message to find decoding problems.
    pub fn inspect(bag: &Bag, progress: bool) -> BagReport {
        let mut errors: Vec<String> = bag.errors().to_vec();
        let pb = if progress && bag.message_count() > 20_000 {
            let pb = indicatif::ProgressBar::new(bag.message_count() as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "decoding [{bar:40}] {pos}/{len} messages ({eta})",
            ) {
                pb.set_style(style);
            }
            pb
        } else {
            indicatif::ProgressBar::hidden()
        };
        let mut failures = vec![0usize; bag.topics().len()];
        let mut first: Vec<Option<String>> = vec![None; bag.topics().len()];
        let index = |name: &str| {
            bag.topics()
                .iter()
                .position(|t| t.name == name)
                .unwrap_or(0)
        };
        for (k, m) in bag.messages(&MessageFilter::all()).enumerate() {
            if k % 4096 == 0 {
                pb.set_position(k as u64);
            }
            if m.topic.schema().is_none() {
                continue; // already listed as undecodable
            }
            let r = m.decode().map_err(|e| e.to_string()).and_then(|s| {
                check_typed(&canonical_type(&m.topic.type_name, ""), s).map_err(|e| {
                    format!(
                        "topic {} message at log time {} ns: {e}",
                        m.topic.name, m.log_time
                    )
                })
            });
            if let Err(e) = r {
                let i = index(&m.topic.name);
                failures[i] += 1;
                first[i].get_or_insert(e);
            }
        }
        pb.finish_and_clear();
        for (i, t) in bag.topics().iter().enumerate() {
            if failures[i] > 0 {
                errors.push(format!(
                    "topic {}: {} of {} messages failed to decode; first: {}",
                    t.name,
                    failures[i],
                    t.count,
                    first[i].as_deref().unwrap_or("")
                ));
            }
        }
        BagReport {
            path: bag.path().display().to_string(),
            format: format!("{:?}", bag.format()).to_lowercase(),
            files: bag
                .files()
                .iter()
                .map(|f| f.display().to_string())
                .collect(),
            topics: bag
                .topics()
                .iter()
                .enumerate()
                .map(|(i, t)| TopicReport {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    count: t.count,
                    frequency_hz: t.frequency_hz(),
                    decode_failures: failures[i],
                })
                .collect(),
            message_count: bag.message_count(),
            data_bytes: bag.data_bytes(),
            start_ns: bag.start_time(),
            end_ns: bag.end_time(),
            duration_s: bag.duration_s(),
            errors,
        }
    }

    /// The `--json` form: `topics` (`{name, type, count}` plus extras), `duration_s`, `errors`.
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "path": self.path,
            "format": self.format,
            "files": self.files,
            "topics": self.topics.iter().map(|t| json!({"name": t.name, "type": t.type_name, "count": t.count, "frequency_hz": t.frequency_hz, "decode_failures": t.decode_failures})).collect::<Vec<_>>(),
            "message_count": self.message_count,
            "data_bytes": self.data_bytes,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "errors": self.errors,
        })
    }

    /// The human form, laid out like `ros2 bag info`.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s += &format!(
            "Files:             {}\n",
            if self.files.is_empty() {
                self.path.clone()
            } else {
                self.files.join("\n                   ")
            }
        );
        s += &format!(
            "Storage:           {}\n",
            if self.format.is_empty() {
                "(unreadable)"
            } else {
                &self.format
            }
        );
        s += &format!(
            "Bag size (data):   {:.1} MiB\n",
            self.data_bytes as f64 / (1 << 20) as f64
        );
        s += &format!("Duration:          {:.3} s\n", self.duration_s);
        s += &format!(
            "Start:             {}\n",
            self.start_ns
                .map_or("-".into(), |t| format!("{:.9} s", t as f64 * 1e-9))
        );
        s += &format!(
            "End:               {}\n",
            self.end_ns
                .map_or("-".into(), |t| format!("{:.9} s", t as f64 * 1e-9))
        );
        s += &format!("Messages:          {}\n", self.message_count);
        s += "Topic information: ";
        let w = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        let tw = self
            .topics
            .iter()
            .map(|t| t.type_name.len())
            .max()
            .unwrap_or(0);
        for (i, t) in self.topics.iter().enumerate() {
            if i > 0 {
                s += "                   ";
            }
            let hz = t
                .frequency_hz
                .map_or("-".to_string(), |f| format!("{f:.2} Hz"));
            s += &format!(
                "Topic: {:<w$} | Type: {:<tw$} | Count: {:>7} | {hz}\n",
                t.name, t.type_name, t.count
            );
        }
        if self.topics.is_empty() {
            s += "(none)\n";
        }
        if self.errors.is_empty() {
            s += "Problems:          none\n";
        } else {
            s += &format!("Problems:          {}\n", self.errors.len());
            for e in &self.errors {
                s += &format!("  - {e}\n");
            }
        }
        s
    }

    /// 0 for a clean bag, 2 when anything is listed in `errors`.
    pub fn exit_code(&self) -> u8 {
        if self.errors.is_empty() { 0 } else { 2 }
    }
}
