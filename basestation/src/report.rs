//! What a live mission leaves behind: the end-of-mission report (answer, subtasks,
//! assignments, tokens), a PNG drawing of the common map with the robots' tracks, and a
//! Foxglove MCAP recording of the run (the common map as markers over time, the robots'
//! poses).

use std::collections::BTreeMap;
use std::path::Path;

use bags::msgs::{MARKER_ARROW, MARKER_DELETEALL, MARKER_TEXT_VIEW_FACING};
use bags::{
    BagError, ColorRgba, Header, Marker, MarkerArray, McapWriter, Point, Pose, PoseStamped,
    Quaternion, Time, Vector3,
};
use image::{Rgb, RgbImage};
use mapping::viz::{MAP_MARKERS_TOPIC, VizStyle, map_markers};
use semantic_map::{NodeKind, SemanticMap};
use serde::Serialize;

/// The frame every recorded message is in.
pub const FRAME: &str = "map";
/// The topic of the robots' pose markers.
pub const ROBOT_MARKERS_TOPIC: &str = "/robots/markers";

/// One subtask in the report.
#[derive(Debug, Clone, Serialize)]
pub struct SubtaskReport {
    /// Id.
    pub id: u64,
    /// Call string.
    pub call: String,
    /// The robot it went to (empty when never dispatched).
    pub robot: String,
    /// `pending`, `dispatched`, `succeeded` or `failed`.
    pub state: String,
    /// Why it failed.
    pub reason: Option<String>,
    /// The robot's answer.
    pub answer: Option<String>,
    /// Ids of its prerequisites.
    pub after: Vec<u64>,
}

/// One assignment decision.
#[derive(Debug, Clone, Serialize)]
pub struct AssignmentReport {
    /// Planning round it belonged to (1 = first).
    pub round: usize,
    /// Mission time, seconds.
    pub at_s: f64,
    /// Subtask id.
    pub subtask: u64,
    /// Robot.
    pub robot: String,
    /// Call string.
    pub call: String,
}

/// Planner tokens.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TokenReport {
    /// `offline` or `openai`.
    pub planner: String,
    /// Prompt tokens of each generation call (offline: what an LLM call would be sent).
    pub prompt_per_call: Vec<usize>,
    /// Sum of prompt tokens.
    pub prompt_total: usize,
    /// Completion tokens in all (0 offline).
    pub completion_total: usize,
}

/// A robot as last heard.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RobotReport {
    /// Platform (from its announcement).
    pub platform: String,
    /// Boot counter.
    pub boot: u64,
    /// Pose `[x, y, yaw]`.
    pub pose: [f64; 3],
    /// Region it is at, if any.
    pub region: Option<String>,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// Distance travelled along the heartbeat poses, metres.
    pub travelled_m: f64,
}

/// The end-of-mission report (`report.json`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct MissionReport {
    /// The mission text.
    pub mission: String,
    /// The team text.
    pub team: String,
    /// The final answer (`None` when the mission did not end).
    pub answer: Option<String>,
    /// Whether the mission ended with an answer.
    pub completed: bool,
    /// Planning rounds.
    pub rounds: usize,
    /// Subtasks in id order.
    pub subtasks: Vec<SubtaskReport>,
    /// Assignments in order.
    pub assignments: Vec<AssignmentReport>,
    /// Tokens.
    pub tokens: TokenReport,
    /// Robots.
    pub robots: BTreeMap<String, RobotReport>,
    /// Counts of the common map: regions, objects, region and object connections.
    pub map: BTreeMap<String, usize>,
    /// Mission time at the end, seconds.
    pub mission_s: f64,
    /// Wall-clock time, seconds.
    pub wall_s: f64,
    /// Files written, by kind (`png`, `mcap`, `map_json`, `report_json`, `event_log`).
    pub files: BTreeMap<String, String>,
    /// Problems seen on the way (bad messages, planner errors), counted by kind.
    pub warnings: BTreeMap<String, u64>,
}

impl MissionReport {
    /// The report as terminal text.
    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str("\n== mission report ==\n");
        out.push_str(&format!(
            "answer: {}\n",
            self.answer
                .as_deref()
                .unwrap_or("(none: the mission did not end)")
        ));
        out.push_str(&format!(
            "rounds: {}   mission time: {:.0} s   wall time: {:.1} s\n",
            self.rounds, self.mission_s, self.wall_s
        ));
        out.push_str("subtasks:\n");
        for s in &self.subtasks {
            let mut line = format!("  #{} {} [{}", s.id, s.call, s.state);
            if !s.robot.is_empty() {
                line.push_str(&format!(" by {}", s.robot));
            }
            line.push(']');
            if let Some(r) = &s.reason {
                line.push_str(&format!(" — {r}"));
            }
            if let Some(a) = &s.answer {
                line.push_str(&format!(" — {a}"));
            }
            out.push_str(&line);
            out.push('\n');
        }
        out.push_str("assignments:\n");
        for a in &self.assignments {
            out.push_str(&format!(
                "  round {} t={:.0}s #{} → {}\n",
                a.round, a.at_s, a.subtask, a.robot
            ));
        }
        let t = &self.tokens;
        out.push_str(&format!(
            "tokens ({}): {} generation calls, prompt {} in all (largest {}), completion {}\n",
            t.planner,
            t.prompt_per_call.len(),
            t.prompt_total,
            t.prompt_per_call.iter().max().copied().unwrap_or(0),
            t.completion_total
        ));
        out.push_str(&format!(
            "map: {} regions, {} objects, {} region and {} object connections\n",
            self.map.get("regions").unwrap_or(&0),
            self.map.get("objects").unwrap_or(&0),
            self.map.get("region_connections").unwrap_or(&0),
            self.map.get("object_connections").unwrap_or(&0)
        ));
        for (name, r) in &self.robots {
            out.push_str(&format!(
                "  {name} ({}, boot {}): at ({:.1}, {:.1}){}, travelled {:.0} m\n",
                r.platform,
                r.boot,
                r.pose[0],
                r.pose[1],
                r.region
                    .as_ref()
                    .map(|g| format!(" in {g}"))
                    .unwrap_or_default(),
                r.travelled_m
            ));
        }
        if !self.warnings.is_empty() {
            out.push_str(&format!("warnings: {:?}\n", self.warnings));
        }
        for (kind, path) in &self.files {
            out.push_str(&format!("{kind}: {path}\n"));
        }
        out
    }
}

/// Counts of a map for the report.
pub fn map_counts(map: &SemanticMap) -> BTreeMap<String, usize> {
    BTreeMap::from([
        ("regions".to_string(), map.regions().count()),
        ("objects".to_string(), map.objects().count()),
        (
            "region_connections".to_string(),
            map.region_connections().count(),
        ),
        (
            "object_connections".to_string(),
            map.object_connections().count(),
        ),
    ])
}

const ROBOT_COLORS: [[u8; 3]; 6] = [
    [220, 40, 40],
    [150, 60, 200],
    [20, 160, 160],
    [230, 180, 0],
    [90, 90, 90],
    [200, 90, 150],
];

fn robot_color(i: usize) -> [u8; 3] {
    ROBOT_COLORS[i % ROBOT_COLORS.len()]
}

struct Canvas {
    img: RgbImage,
    min: [f64; 2],
    scale: f64,
    height: u32,
}

impl Canvas {
    fn px(&self, p: [f64; 2]) -> (i64, i64) {
        let x = ((p[0] - self.min[0]) * self.scale).round() as i64 + 20;
        let y = self.height as i64 - 20 - ((p[1] - self.min[1]) * self.scale).round() as i64;
        (x, y)
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    fn line(&mut self, a: [f64; 2], b: [f64; 2], c: [u8; 3], width: i64) {
        let (x0, y0) = self.px(a);
        let (x1, y1) = self.px(b);
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).max(1);
        for i in 0..=steps {
            let x = x0 + (x1 - x0) * i / steps;
            let y = y0 + (y1 - y0) * i / steps;
            for dx in -(width / 2)..=(width / 2) {
                for dy in -(width / 2)..=(width / 2) {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    fn disc(&mut self, p: [f64; 2], r: i64, c: [u8; 3]) {
        let (x, y) = self.px(p);
        for dx in -r..=r {
            for dy in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    fn square(&mut self, p: [f64; 2], r: i64, c: [u8; 3]) {
        let (x, y) = self.px(p);
        for dx in -r..=r {
            for dy in -r..=r {
                self.put(x + dx, y + dy, c);
            }
        }
    }
}

/// Draws the common map (regions blue, objects orange, traversable edges green, visibility
/// edges grey, prior regions ringed black) with each robot's track in its own colour, north
/// up, about `size` pixels on the longer side.
pub fn render_png(
    map: &SemanticMap,
    prior: &SemanticMap,
    tracks: &BTreeMap<String, Vec<[f64; 2]>>,
    size: u32,
) -> RgbImage {
    let mut pts: Vec<[f64; 2]> = map.nodes().map(|n| [n.position.x, n.position.y]).collect();
    pts.extend(tracks.values().flatten().copied());
    if pts.is_empty() {
        pts.push([0.0, 0.0]);
    }
    let min = [
        pts.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min) - 2.0,
        pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min) - 2.0,
    ];
    let max = [
        pts.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max) + 2.0,
        pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max) + 2.0,
    ];
    let span = (max[0] - min[0]).max(max[1] - min[1]).max(1.0);
    let scale = f64::from(size.max(64)) / span;
    let width = ((max[0] - min[0]) * scale).ceil() as u32 + 40;
    let height = ((max[1] - min[1]) * scale).ceil() as u32 + 40;
    let mut c = Canvas {
        img: RgbImage::from_pixel(width, height, Rgb([250, 250, 245])),
        min,
        scale,
        height,
    };
    // A 10 m grid.
    let grid = [228, 228, 222];
    let mut gx = (min[0] / 10.0).floor() * 10.0;
    while gx <= max[0] {
        c.line([gx, min[1]], [gx, max[1]], grid, 1);
        gx += 10.0;
    }
    let mut gy = (min[1] / 10.0).floor() * 10.0;
    while gy <= max[1] {
        c.line([min[0], gy], [max[0], gy], grid, 1);
        gy += 10.0;
    }
    let pos = |name: &str| map.node(name).map(|n| [n.position.x, n.position.y]);
    for ((a, b), _) in map.object_connections() {
        if let (Some(a), Some(b)) = (pos(a), pos(b)) {
            c.line(a, b, [170, 170, 170], 1);
        }
    }
    for ((a, b), _) in map.region_connections() {
        if let (Some(a), Some(b)) = (pos(a), pos(b)) {
            c.line(a, b, [60, 170, 80], 3);
        }
    }
    for (i, track) in tracks.values().enumerate() {
        for w in track.windows(2) {
            c.line(w[0], w[1], robot_color(i), 1);
        }
    }
    for n in map.nodes() {
        let p = [n.position.x, n.position.y];
        match n.kind {
            NodeKind::Region => {
                if prior.contains(&n.name) {
                    c.disc(p, 8, [0, 0, 0]);
                }
                c.disc(p, 5, [50, 110, 240]);
            }
            NodeKind::Object => c.square(p, 5, [245, 140, 20]),
        }
    }
    for (i, track) in tracks.values().enumerate() {
        if let Some(last) = track.last() {
            c.disc(*last, 7, robot_color(i));
        }
    }
    c.img
}

fn yaw_quaternion(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

/// Records the run into an MCAP file for Foxglove: the common map on
/// [`MAP_MARKERS_TOPIC`] each time it changes (throttled), every robot's pose on
/// `/robots/<name>/pose` (`geometry_msgs/PoseStamped`) and the robots as arrows with their
/// names and current subtasks on [`ROBOT_MARKERS_TOPIC`]. All in frame [`FRAME`].
pub struct RunRecorder {
    writer: McapWriter<std::io::BufWriter<std::fs::File>>,
    style: VizStyle,
    robots: BTreeMap<String, usize>,
    /// Messages written.
    pub messages: u64,
}

impl RunRecorder {
    /// Creates the file.
    pub fn create(path: &Path) -> Result<RunRecorder, BagError> {
        Ok(RunRecorder {
            writer: McapWriter::create(path)?,
            style: VizStyle::default(),
            robots: BTreeMap::new(),
            messages: 0,
        })
    }

    /// The common map at `stamp_ns`.
    pub fn map(&mut self, map: &SemanticMap, stamp_ns: u64) -> Result<(), BagError> {
        self.messages += 1;
        self.writer.write(
            MAP_MARKERS_TOPIC,
            stamp_ns,
            &map_markers(map, FRAME, stamp_ns, &self.style),
        )
    }

    /// A robot's pose at `stamp_ns`.
    pub fn pose(&mut self, robot: &str, pose: [f64; 3], stamp_ns: u64) -> Result<(), BagError> {
        if !self.robots.contains_key(robot) {
            let n = self.robots.len();
            self.robots.insert(robot.to_string(), n);
        }
        self.messages += 1;
        let msg = PoseStamped {
            header: Header {
                stamp: Time::from_nanos(stamp_ns),
                frame_id: FRAME.into(),
            },
            pose: Pose {
                position: Point {
                    x: pose[0],
                    y: pose[1],
                    z: 0.0,
                },
                orientation: yaw_quaternion(pose[2]),
            },
        };
        self.writer
            .write(&format!("/robots/{robot}/pose"), stamp_ns, &msg)
    }

    /// All robots as arrows with a label (`name: state`) at `stamp_ns`.
    pub fn robots(
        &mut self,
        robots: &BTreeMap<String, ([f64; 3], String)>,
        stamp_ns: u64,
    ) -> Result<(), BagError> {
        let header = Header {
            stamp: Time::from_nanos(stamp_ns),
            frame_id: FRAME.into(),
        };
        let mut markers = vec![Marker {
            header: header.clone(),
            action: MARKER_DELETEALL,
            ..Default::default()
        }];
        for (i, (name, (pose, label))) in robots.iter().enumerate() {
            let [r, g, b] = robot_color(i);
            let color = ColorRgba {
                r: f32::from(r) / 255.0,
                g: f32::from(g) / 255.0,
                b: f32::from(b) / 255.0,
                a: 1.0,
            };
            let position = Point {
                x: pose[0],
                y: pose[1],
                z: 0.3,
            };
            markers.push(Marker {
                header: header.clone(),
                ns: "robots".into(),
                id: i as i32,
                marker_type: MARKER_ARROW,
                pose: Pose {
                    position,
                    orientation: yaw_quaternion(pose[2]),
                },
                scale: Vector3 {
                    x: 2.0,
                    y: 0.5,
                    z: 0.5,
                },
                color,
                ..Default::default()
            });
            markers.push(Marker {
                header: header.clone(),
                ns: "robot_labels".into(),
                id: i as i32,
                marker_type: MARKER_TEXT_VIEW_FACING,
                pose: Pose {
                    position: Point { z: 2.5, ..position },
                    ..Default::default()
                },
                scale: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 1.0,
                },
                color,
                text: format!("{name}: {label}"),
                ..Default::default()
            });
        }
        self.messages += 1;
        self.writer
            .write(ROBOT_MARKERS_TOPIC, stamp_ns, &MarkerArray { markers })
    }

    /// Writes the index and closes the file.
    pub fn finish(self) -> Result<(), BagError> {
        self.writer.finish()
    }
}
