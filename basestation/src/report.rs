//! What a live mission leaves behind: the end-of-mission report a person reads (findings per
//! inspected object — what, where, which robot, the VLM's words —, what was mapped and
//! discovered, what failed and why; then the subtasks, assignments, tokens and robots), a PNG
//! of the common map naming the nodes the report talks about, with the robots' tracks, a legend
//! and a scale bar, and a Foxglove MCAP recording of the run (the common map as markers over
//! time, the robots' poses).

use std::collections::BTreeMap;
use std::path::Path;

use bags::msgs::{MARKER_ARROW, MARKER_DELETEALL, MARKER_TEXT_VIEW_FACING};
use bags::{
    BagError, ColorRgba, Header, Marker, MarkerArray, McapWriter, Point, Pose, PoseStamped,
    Quaternion, Time, Vector3,
};
use behaviors::BehaviorCall;
use image::RgbImage;
use mapping::viz::{
    MAP_MARKERS_TOPIC, NodeNote, ReportMapInput, VizStyle, map_markers, report_map,
};
use semantic_map::SemanticMap;
use semantic_map::render::format_coord;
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

/// An object a robot inspected, and what it saw.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Finding {
    /// The object node.
    pub object: String,
    /// What it is (its label).
    pub label: String,
    /// Its description in the map, if any.
    pub description: Option<String>,
    /// Where it is, `[x, y]` metres (`None` when it left the map).
    pub position: Option<[f64; 2]>,
    /// The regions it is seen from.
    pub seen_from: Vec<String>,
    /// The robot that inspected it.
    pub robot: String,
    /// What the robot was asked.
    pub query: String,
    /// The VLM's answer, in its words.
    pub answer: String,
    /// The subtask.
    pub subtask: u64,
}

/// A place a robot mapped, reached or explored.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MappedPlace {
    /// The robot.
    pub robot: String,
    /// The behavior (`ugv_map_region`, `uav_map`, `ugv_explore_to_coord`, …).
    pub behavior: String,
    /// The region, or the coordinate as `(x, y)`.
    pub target: String,
    /// What the robot said of it (region description, map updates).
    pub description: Option<String>,
    /// The subtask.
    pub subtask: u64,
}

/// A node the mission added to the map (not in the prior).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Discovery {
    /// The node.
    pub node: String,
    /// Its label.
    pub label: String,
    /// Its description, if any.
    pub description: Option<String>,
    /// Where, `[x, y]` metres.
    pub position: [f64; 2],
    /// The robot that observed it, if known.
    pub robot: Option<String>,
}

/// A subtask that did not succeed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FailureReport {
    /// The subtask.
    pub subtask: u64,
    /// Its call.
    pub call: String,
    /// The robot it ran on (empty when it never ran).
    pub robot: String,
    /// `failed`, or `pending`/`dispatched` when the mission ended before it did.
    pub state: String,
    /// Why, in words.
    pub reason: String,
    /// A later subtask with the same behavior and target that succeeded.
    pub retried_by: Option<u64>,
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
    /// What the robots found, per inspected object.
    pub findings: Vec<Finding>,
    /// Places mapped, reached or explored.
    pub mapped: Vec<MappedPlace>,
    /// Objects the mission added to the map (beyond the prior).
    pub discoveries: Vec<Discovery>,
    /// Regions the mission added to the map.
    pub new_regions: usize,
    /// Subtasks that failed or never finished, with why.
    pub failures: Vec<FailureReport>,
    /// Findings, mapping and failures as text a person reads.
    pub summary: String,
}

/// Objects a text names at most, in the summary's lists.
const SUMMARY_LIST: usize = 12;
/// Words of the planner's answer the terminal text quotes (`report.json` has all of it).
const ANSWER_WORDS: usize = 60;

/// The first `n` words of `text`, saying where the rest is when there is more.
fn shortened(text: &str, n: usize) -> String {
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.len() <= n {
        text.to_string()
    } else {
        format!(
            "{} … ({} more words in report.json)",
            words[..n].join(" "),
            words.len() - n
        )
    }
}

fn label_of(node: &semantic_map::Node) -> String {
    if node.label.is_empty() {
        semantic_map::node::label_from_name(&node.name)
    } else {
        node.label.clone()
    }
}

fn xy(node: &semantic_map::Node) -> [f64; 2] {
    [node.position.x, node.position.y]
}

/// The subtask's call, parsed (`None` for a call the report cannot read).
fn parsed(s: &SubtaskReport) -> Option<BehaviorCall> {
    BehaviorCall::parse(&s.call).ok()
}

/// Each succeeded inspection with its object as the map holds it at the end.
pub fn findings(subtasks: &[SubtaskReport], map: &SemanticMap) -> Vec<Finding> {
    subtasks
        .iter()
        .filter(|s| s.state == "succeeded")
        .filter_map(|s| match parsed(s)? {
            BehaviorCall::UgvInspect {
                object_node, query, ..
            } => {
                let node = map.node(&object_node);
                Some(Finding {
                    label: node
                        .map(label_of)
                        .unwrap_or_else(|| semantic_map::node::label_from_name(&object_node)),
                    description: node.and_then(|n| n.description.clone()),
                    position: node.map(xy),
                    seen_from: map
                        .regions_seeing(&object_node)
                        .map(|rs| rs.iter().map(|r| r.name.clone()).collect())
                        .unwrap_or_default(),
                    object: object_node,
                    robot: s.robot.clone(),
                    query,
                    answer: s.answer.clone().unwrap_or_default(),
                    subtask: s.id,
                })
            }
            _ => None,
        })
        .collect()
}

/// Each succeeded subtask that mapped, reached or explored a place.
pub fn mapped_places(subtasks: &[SubtaskReport]) -> Vec<MappedPlace> {
    subtasks
        .iter()
        .filter(|s| s.state == "succeeded")
        .filter_map(|s| {
            let call = parsed(s)?;
            if matches!(
                call,
                BehaviorCall::UgvInspect { .. } | BehaviorCall::SetLabels { .. }
            ) {
                return None;
            }
            let target = match (call.target_node(), call.target_coord()) {
                (Some(node), _) => node.to_string(),
                (None, Some((x, y))) => format!("({}, {})", format_coord(x), format_coord(y)),
                (None, None) => return None,
            };
            Some(MappedPlace {
                robot: s.robot.clone(),
                behavior: call.name().to_string(),
                target,
                description: s.answer.clone(),
                subtask: s.id,
            })
        })
        .collect()
}

/// The objects in `map` that `prior` does not hold, by name.
pub fn discoveries(map: &SemanticMap, prior: &SemanticMap) -> Vec<Discovery> {
    map.objects()
        .filter(|n| !prior.contains(&n.name))
        .map(|n| Discovery {
            node: n.name.clone(),
            label: label_of(n),
            description: n.description.clone(),
            position: xy(n),
            robot: n.robot.clone(),
        })
        .collect()
}

/// Behavior and target of a call, for matching a retry to what it retried.
fn goal_of(call: &BehaviorCall) -> (String, String) {
    let target = call
        .target_node()
        .map(str::to_string)
        .or_else(|| call.target_coord().map(|(x, y)| format!("{x},{y}")))
        .unwrap_or_default();
    (call.name().to_string(), target)
}

/// Each subtask that failed or had not finished when the mission ended, with its reason and
/// the later subtask of the same behavior and target that succeeded, if one did.
pub fn failures(subtasks: &[SubtaskReport]) -> Vec<FailureReport> {
    subtasks
        .iter()
        .filter(|s| s.state != "succeeded")
        .map(|s| {
            let goal = parsed(s).map(|c| goal_of(&c));
            let retried_by = subtasks
                .iter()
                .filter(|t| t.id > s.id && t.state == "succeeded")
                .find(|t| goal.is_some() && parsed(t).map(|c| goal_of(&c)) == goal)
                .map(|t| t.id);
            let reason = match s.state.as_str() {
                "failed" => s.reason.clone().unwrap_or_else(|| "no reason given".into()),
                "dispatched" => "still running when the mission ended".into(),
                _ => "never dispatched before the mission ended".into(),
            };
            FailureReport {
                subtask: s.id,
                call: s.call.clone(),
                robot: s.robot.clone(),
                state: s.state.clone(),
                reason,
                retried_by,
            }
        })
        .collect()
}

fn quoted(text: &str) -> String {
    format!("\"{}\"", text.trim())
}

fn place(position: Option<[f64; 2]>, seen_from: &[String]) -> String {
    let mut text = match position {
        Some(p) => format!("at ({}, {})", format_coord(p[0]), format_coord(p[1])),
        None => "no longer in the map".to_string(),
    };
    if !seen_from.is_empty() {
        text.push_str(&format!(", seen from {}", seen_from.join(", ")));
    }
    text
}

impl MissionReport {
    /// Fills the findings, mapped places, discoveries, failures and the summary from the
    /// subtasks and the final map (`prior`: the mission's prior map).
    pub fn describe(&mut self, map: &SemanticMap, prior: &SemanticMap) {
        self.findings = findings(&self.subtasks, map);
        self.mapped = mapped_places(&self.subtasks);
        self.discoveries = discoveries(map, prior);
        self.new_regions = map.regions().filter(|n| !prior.contains(&n.name)).count();
        self.failures = failures(&self.subtasks);
        self.summary = self.summary_text(map, prior);
    }

    /// The nodes the report talks about, with what it says of each (for the map PNG).
    pub fn notes(&self) -> BTreeMap<String, NodeNote> {
        let mut notes = BTreeMap::new();
        for f in &self.failures {
            if f.retried_by.is_none()
                && let Some(target) = BehaviorCall::parse(&f.call)
                    .ok()
                    .and_then(|c| c.target_node().map(str::to_string))
            {
                notes.insert(target, NodeNote::Failed);
            }
        }
        for m in &self.mapped {
            notes.insert(m.target.clone(), NodeNote::Mapped);
        }
        for f in &self.findings {
            notes.insert(f.object.clone(), NodeNote::Inspected);
        }
        notes
    }

    fn summary_text(&self, map: &SemanticMap, prior: &SemanticMap) -> String {
        let mut out = String::new();
        if self.findings.is_empty() {
            out.push_str("Findings: no object was inspected.\n");
        } else {
            out.push_str(&format!("Findings ({} inspected):\n", self.findings.len()));
            for f in &self.findings {
                out.push_str(&format!(
                    "- {} ({}) {}: {} asked {} and saw {}\n",
                    f.label,
                    f.object,
                    place(f.position, &f.seen_from),
                    f.robot,
                    quoted(&f.query),
                    if f.answer.trim().is_empty() {
                        "nothing (no answer)".to_string()
                    } else {
                        quoted(&f.answer)
                    }
                ));
            }
        }
        out.push_str(&format!(
            "Mapped: the map grew from {} to {} regions and from {} to {} objects.\n",
            prior.regions().count(),
            map.regions().count(),
            prior.objects().count(),
            map.objects().count()
        ));
        for m in &self.mapped {
            out.push_str(&format!("- {} {} {}", m.robot, m.behavior, m.target));
            match &m.description {
                Some(d) if !d.trim().is_empty() => out.push_str(&format!(": {}\n", quoted(d))),
                _ => out.push('\n'),
            }
        }
        if !self.discoveries.is_empty() {
            let listed: Vec<String> = self
                .discoveries
                .iter()
                .take(SUMMARY_LIST)
                .map(|d| {
                    let by = d
                        .robot
                        .as_ref()
                        .map(|r| format!(" by {r}"))
                        .unwrap_or_default();
                    format!(
                        "{} ({}) at ({}, {}){by}",
                        d.label,
                        d.node,
                        format_coord(d.position[0]),
                        format_coord(d.position[1])
                    )
                })
                .collect();
            let more = self.discoveries.len().saturating_sub(SUMMARY_LIST);
            out.push_str(&format!(
                "- objects found: {}{}\n",
                listed.join("; "),
                if more > 0 {
                    format!("; and {more} more (report.json)")
                } else {
                    String::new()
                }
            ));
        }
        if self.failures.is_empty() {
            out.push_str("Not done: nothing; every subtask succeeded.\n");
        } else {
            out.push_str("Not done:\n");
            for f in &self.failures {
                let by = if f.robot.is_empty() {
                    String::new()
                } else {
                    format!(" on {}", f.robot)
                };
                let retried = f
                    .retried_by
                    .map(|id| format!(" (retried as #{id}, which succeeded)"))
                    .unwrap_or_default();
                out.push_str(&format!(
                    "- #{} {}{by}: {}{retried}\n",
                    f.subtask, f.call, f.reason
                ));
            }
        }
        out
    }

    /// The report as terminal text: the summary first, then the planner's answer, rounds,
    /// subtasks, assignments, tokens, the map's counts, the robots and the files.
    pub fn render(&self) -> String {
        let mut out = String::new();
        out.push_str("\n== mission report ==\n");
        out.push_str(&format!("mission: {}\n", self.mission));
        out.push_str(&self.summary);
        out.push_str(&format!(
            "answer: {}\n",
            match self.answer.as_deref() {
                None => "(none: the mission did not end)".to_string(),
                Some(a) => shortened(a, ANSWER_WORDS),
            }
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
        let calls = t.prompt_per_call.len();
        out.push_str(&format!(
            "tokens ({}): {} generation calls, prompt {} in all (largest {}, mean {}), completion {}\n",
            t.planner,
            calls,
            t.prompt_total,
            t.prompt_per_call.iter().max().copied().unwrap_or(0),
            t.prompt_total / calls.max(1),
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

fn robot_color(i: usize) -> [u8; 3] {
    mapping::viz::report_map::robot_color(i)
}

/// Draws the report map ([`mapping::viz::report_map`]): the common map, the robots' tracks,
/// the nodes in `notes` named, a legend and a scale bar, north up, about `size` pixels on the
/// map's longer side.
pub fn render_png(
    map: &SemanticMap,
    prior: &SemanticMap,
    tracks: &BTreeMap<String, Vec<[f64; 2]>>,
    notes: &BTreeMap<String, NodeNote>,
    size: u32,
) -> RgbImage {
    report_map(&ReportMapInput {
        map,
        prior,
        tracks,
        notes,
        size,
    })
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
