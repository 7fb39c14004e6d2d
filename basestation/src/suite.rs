//! The paper's mission suite in closed loop (`basestation suite`): every mission of
//! the two appendix tables (`missions/paper_missions.json`) with its team, an expert plan and
//! goals (`missions/suite.json`), run in process: the mission state machine
//! ([`crate::mission`]) and one [`agent::Agent`] per robot on its own [`agent::SimRobot`] in
//! the mission's sim world, exchanging the protocol's encoded messages directly (no zenoh),
//! as fast as the simulator steps. Reports success (every goal met and the mission ended by
//! itself), subtasks relative to the expert, the optimal-assignment rate and the tokens an
//! LLM generation call would take, per mission and per category like the paper's Tab. I.

use std::path::{Path, PathBuf};
use std::time::Instant;

use agent::{Agent, AgentProfile, RobotInterface, SimRobot, Timing};
use behaviors::{BehaviorCall, Capability, Platform};
use protocol::{to_agent, to_basestation};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mission::{Mission, MissionConfig, SubtaskState};
use crate::offline::OfflinePlanner;
use crate::planner::{MissionPlanner, PlannerChoice};
use crate::team::{TeamMember, parse_team};

/// Why the suite could not run a mission.
#[derive(Debug, Error)]
pub enum SuiteError {
    /// A suite or mission file is malformed.
    #[error("suite definition {what}: {problem}")]
    Definition {
        /// Which file or mission.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// The mission's world, prior or team could not be set up.
    #[error("mission {mission}: {problem}")]
    Setup {
        /// The mission.
        mission: String,
        /// What failed.
        problem: String,
    },
}

/// One step of an expert's plan: a behavior on a target, by a robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertStep {
    /// Behavior name (`ugv_inspect`).
    pub behavior: String,
    /// Target node(s): `a|b`, `*` for any; a pattern without digits matches names containing
    /// it (`barrel` matches a discovered `chemical_barrel_spot_1_3_1`).
    pub target: String,
    /// Who an expert assigns: a robot name, a platform, `any`, or a capability (`camera`,
    /// `radio`, `speaker`, `carrier`); `!x` for a robot that is not `x`; `a|b` for
    /// alternatives.
    pub robot: String,
}

/// What must hold at the end of a mission for it to count as a success. Goals are checked on
/// facts of the world and of the end state — what the VLM answered, where the robots stand,
/// what was mapped — never on the words of the mission or of the planner's queries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Goal {
    /// A successful `ugv_inspect` of the world object `object` (its own map node, or a
    /// discovered node that stands for it) whose answer carries one of `facts`: an attribute
    /// of the object in the world (`fire`: its whole value) or a phrase of one (`condition:
    /// smoke and flames`).
    Inspected {
        /// A sim world object.
        object: String,
        /// `attribute` or `attribute: phrase of its value`.
        facts: Vec<String>,
    },
    /// At the end of the mission a robot matching `robot` stands within `within_m` of one of
    /// `regions` (a robot sent there and still there: a relay, a block, a report point).
    Reached {
        /// Region names of the mission's map.
        regions: Vec<String>,
        /// Robot selector (see [`ExpertStep::robot`]).
        robot: String,
        /// Distance from the region's position, metres.
        #[serde(default = "default_at_region_m")]
        within_m: f64,
    },
    /// At least `count` distinct regions among `regions` (`*`: any) mapped by a successful
    /// `ugv_map_region`, by a robot matching `robot`.
    Mapped {
        /// Region names or `*`.
        regions: Vec<String>,
        /// How many.
        count: usize,
        /// Robot selector (see [`ExpertStep::robot`]).
        #[serde(default = "any_robot")]
        robot: String,
    },
    /// At the end a robot matching `robot` stands within `within_m` of the world object
    /// `object`, where it truly is (a delivery).
    Delivered {
        /// A sim world object.
        object: String,
        /// Robot selector.
        robot: String,
        /// Distance, metres.
        within_m: f64,
    },
    /// A robot matching `robot` came within `within_m` of the world object `object` at some
    /// time during the mission (a pickup).
    Visited {
        /// A sim world object.
        object: String,
        /// Robot selector.
        robot: String,
        /// Distance, metres.
        within_m: f64,
    },
    /// Each of these call strings ran successfully.
    Succeeded {
        /// Exact call strings.
        calls: Vec<String>,
    },
    /// One of these goals holds.
    Any {
        /// Alternatives.
        of: Vec<Goal>,
    },
}

/// How close to a region a robot must stand to be there, metres: a navigation ends within
/// 1.6 m of its region, and a robot that inspected from it stands a few metres off.
pub const AT_REGION_M: f64 = 5.0;

/// How far a discovered object node may lie from the world object it stands for, metres.
pub const SAME_OBJECT_M: f64 = 5.0;

fn default_at_region_m() -> f64 {
    AT_REGION_M
}

fn any_robot() -> String {
    "any".into()
}

/// One mission of the suite.
#[derive(Debug, Clone)]
pub struct SuiteMission {
    /// Name (`sim_factory_fire`).
    pub name: String,
    /// `subtask_generation`, `capability_reasoning` or `exploration`.
    pub category: String,
    /// `sim` (simulated missions table) or `real` (real-world table).
    pub table: String,
    /// Sim world (built-in name or path).
    pub world: String,
    /// Objects the suite adds to the world for this mission (world-file object entries).
    pub world_objects: Vec<serde_json::Value>,
    /// Prior map, relative to the workspace root.
    pub prior: String,
    /// Mission specification.
    pub mission: String,
    /// Team specification.
    pub team: String,
    /// The expert's plan.
    pub expert: Vec<ExpertStep>,
    /// Success conditions.
    pub goals: Vec<Goal>,
    /// Success in words.
    pub success_rule: String,
}

#[derive(Deserialize)]
struct PaperFile {
    missions: Vec<PaperMission>,
}

#[derive(Deserialize)]
struct PaperMission {
    name: String,
    category: String,
    prior: String,
    mission: String,
    team: String,
}

#[derive(Deserialize)]
struct SuiteFile {
    missions: Vec<SuiteEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteEntry {
    name: String,
    world: String,
    #[serde(default)]
    prior: Option<String>,
    #[serde(default)]
    world_objects: Vec<serde_json::Value>,
    expert: Vec<ExpertStep>,
    goals: Vec<Goal>,
    success: String,
}

const PAPER_MISSIONS: &str = include_str!("../missions/paper_missions.json");
const SUITE: &str = include_str!("../missions/suite.json");

/// The suite's missions, in the paper tables' order.
pub fn missions() -> Result<Vec<SuiteMission>, SuiteError> {
    let bad = |what: &str, e: serde_json::Error| SuiteError::Definition {
        what: what.into(),
        problem: e.to_string(),
    };
    let paper: PaperFile = serde_json::from_str(PAPER_MISSIONS)
        .map_err(|e| bad("basestation/missions/paper_missions.json", e))?;
    let suite: SuiteFile =
        serde_json::from_str(SUITE).map_err(|e| bad("basestation/missions/suite.json", e))?;
    let mut out = Vec::new();
    for p in paper.missions {
        let Some(s) = suite.missions.iter().find(|s| s.name == p.name) else {
            return Err(SuiteError::Definition {
                what: "basestation/missions/suite.json".into(),
                problem: format!("no entry for mission {}", p.name),
            });
        };
        out.push(SuiteMission {
            table: if p.name.starts_with("sim_") {
                "sim"
            } else {
                "real"
            }
            .into(),
            name: p.name,
            category: p.category,
            world: s.world.clone(),
            world_objects: s.world_objects.clone(),
            prior: s.prior.clone().unwrap_or(p.prior),
            mission: p.mission,
            team: p.team,
            expert: s.expert.clone(),
            goals: s.goals.clone(),
            success_rule: s.success.clone(),
        });
    }
    Ok(out)
}

/// How a suite run is set up.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Simulated seconds a mission may take before it counts as failed.
    pub max_sim_s: f64,
    /// Agent control step, simulated seconds.
    pub agent_dt: f64,
    /// Seconds between basestation steps (planning, dispatch, silence checks).
    pub basestation_dt: f64,
    /// Workspace root (priors are relative to it).
    pub root: PathBuf,
    /// Print progress to stderr.
    pub verbose: bool,
    /// Sim seed.
    pub seed: u64,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        SuiteOptions {
            max_sim_s: 1800.0,
            agent_dt: 0.1,
            basestation_dt: 1.0,
            root: Path::new(env!("CARGO_MANIFEST_DIR")).join(".."),
            verbose: false,
            seed: 1,
        }
    }
}

/// One subtask as it ended.
#[derive(Debug, Clone, Serialize)]
pub struct SubtaskRecord {
    /// The call string.
    pub call: String,
    /// Who ran it (empty: never dispatched).
    pub robot: String,
    /// `success`, `failure: …`, `running` or `pending`.
    pub outcome: String,
    /// Whether it matches a step of the expert plan.
    pub expert_step: bool,
    /// Whether the robot is one the expert would pick (only for expert steps).
    pub optimal: Option<bool>,
}

/// A mission's result.
#[derive(Debug, Clone, Serialize)]
pub struct MissionResult {
    /// Mission name.
    pub name: String,
    /// Category.
    pub category: String,
    /// `sim` or `real`.
    pub table: String,
    /// Every goal met and the mission ended with the planner's answer.
    pub success: bool,
    /// Subtasks planned, relative to the expert plan's.
    pub subtasks_ratio: f64,
    /// Share of dispatched subtasks matching an expert step that went to a robot the expert
    /// would pick (None: no dispatched subtask matched an expert step).
    pub optimal_assignment: Option<f64>,
    /// Mean tokens per generation call.
    pub tokens: usize,
    /// Subtasks planned.
    pub subtasks: usize,
    /// Steps of the expert plan.
    pub expert_subtasks: usize,
    /// Generation calls (planning rounds).
    pub rounds: usize,
    /// Tokens of all generation calls.
    pub tokens_total: usize,
    /// Tokens of the round that used the most (the offline planner: one call a round).
    pub tokens_max: usize,
    /// Simulated seconds until the mission ended.
    pub sim_s: f64,
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// Goals not met, in words.
    pub failed_goals: Vec<String>,
    /// The mission answer (empty when it did not end).
    pub answer: String,
    /// The subtasks.
    pub subtask_log: Vec<SubtaskRecord>,
}

/// `selector` (a name, platform, capability, `carrier`, `any`; `!x`: not `x`; `a|b`: either)
/// matches `member`.
pub fn robot_matches(selector: &str, member: &TeamMember) -> bool {
    selector
        .split('|')
        .any(|s| match s.trim().strip_prefix('!') {
            Some(negated) => !one_selector_matches(negated.trim(), member),
            None => one_selector_matches(s.trim(), member),
        })
}

/// "robot" qualified by a selector, for messages (`any` → `robot`, `!carrier` →
/// `non-carrier robot`).
fn robot_of(selector: &str) -> String {
    if selector.trim() == "any" {
        return "robot".into();
    }
    format!("{} robot", kind(selector))
}

/// A robot selector in words for messages (`radio` → `radio`, `!carrier` → `non-carrier`).
fn kind(selector: &str) -> String {
    selector
        .split('|')
        .map(|s| match s.trim().strip_prefix('!') {
            Some(n) => format!("non-{}", n.trim()),
            None => s.trim().to_string(),
        })
        .collect::<Vec<_>>()
        .join(" or ")
}

fn one_selector_matches(selector: &str, member: &TeamMember) -> bool {
    match selector {
        "any" | "*" => true,
        "camera" => member.robot.has(&Capability::Camera),
        "radio" => member.robot.has(&Capability::Radio),
        "speaker" => member.robot.has(&Capability::Speaker),
        "carrier" => !member.carries.is_empty() || member.robot.has(&Capability::Payload),
        other => {
            member.robot.name == other || Platform::parse(other) == Some(member.robot.platform)
        }
    }
}

/// `pattern` (`a|b`, `*`, or a digit-free substring) matches node `name`.
pub fn target_matches(pattern: &str, name: Option<&str>) -> bool {
    pattern.split('|').any(|p| {
        let p = p.trim();
        p == "*"
            || name.is_some_and(|n| {
                n == p || (!p.chars().any(|c| c.is_ascii_digit()) && n.contains(p))
            })
    })
}

struct Robot {
    member: TeamMember,
    agent: Agent,
    sim: SimRobot,
    /// Where the robot truly stood at each basestation step.
    track: Vec<[f64; 2]>,
}

impl Robot {
    /// Where the robot truly stands now (the simulator's pose, not the robot's estimate).
    fn true_position(&self) -> Option<[f64; 2]> {
        let world = self.sim.world();
        let id = world.robot_id(&self.member.robot.name)?;
        let p = world.robot(id).pose();
        Some([p.x, p.y])
    }
}

/// The agent profile of a team member (through the profile's JSON, so that fields added to
/// profiles later take their defaults).
fn profile_of(member: &TeamMember, state: &Path) -> Result<AgentProfile, String> {
    let speed = member.robot.platform.nominal_speed() * member.speed_factor.min(1.0);
    let json = serde_json::json!({
        "name": member.robot.name,
        "platform": member.robot.platform,
        "capabilities": member.robot.capabilities,
        "speeds": {"max": speed, "nominal": speed * 0.9},
        "region_spacing": 4.0,
        "state_dir": state,
    });
    AgentProfile::from_json(
        &json.to_string(),
        &format!("suite profile of {}", member.robot.name),
    )
    .map_err(|e| e.to_string())
}

/// Runs one mission in closed loop.
pub fn run_mission(
    m: &SuiteMission,
    planner: &mut MissionPlanner,
    opts: &SuiteOptions,
) -> Result<MissionResult, SuiteError> {
    let setup = |problem: String| SuiteError::Setup {
        mission: m.name.clone(),
        problem,
    };
    let wall = Instant::now();
    let spec = world_of(m, &opts.root)?;
    let prior = semantic_map::read_prior_map_file(&opts.root.join(&m.prior))
        .map_err(|e| setup(e.to_string()))?;
    check_goals(m, &spec, &prior)?;
    let team = parse_team(&m.team).map_err(|e| setup(e.to_string()))?;
    let state_root =
        std::env::temp_dir().join(format!("spine-suite-{}-{}", std::process::id(), m.name));
    let _ = std::fs::remove_dir_all(&state_root);
    let mut robots = Vec::new();
    for (i, member) in team.iter().enumerate() {
        let dir = state_root.join(&member.robot.name);
        std::fs::create_dir_all(&dir).map_err(|e| setup(format!("{}: {e}", dir.display())))?;
        let profile = profile_of(member, &dir).map_err(setup)?;
        // Side by side at the start, within a metre of it.
        let offset = [0.0, 0.8, -0.8, 0.0, 0.0][i % 5];
        let along = [0.0, 0.0, 0.0, 0.8, -0.8][i % 5];
        let (s, c) = spec.start[2].sin_cos();
        let start = [
            spec.start[0] + along * c - offset * s,
            spec.start[1] + along * s + offset * c,
            spec.start[2],
        ];
        let sim = SimRobot::new(sim::World::new(spec.clone(), opts.seed), &profile, start)
            .map_err(|e| setup(e.to_string()))?;
        let agent = Agent::new(profile, prior.clone(), &dir, Timing::default())
            .map_err(|e| setup(e.to_string()))?;
        robots.push(Robot {
            member: member.clone(),
            agent,
            sim,
            track: Vec::new(),
        });
    }
    let mut config = MissionConfig::new(&m.mission);
    config.deadline_s = 600.0;
    config.silence_s = 30.0;
    let mut mission = Mission::new(config, team.clone(), prior.clone(), None);
    planner.begin(&m.team);
    let mut generation_failures = Vec::new();
    let mut now = 0.0;
    let mut next_step = 0.0;
    let mut inbox: Vec<(String, to_agent::Message)> = Vec::new();
    while now <= opts.max_sim_s {
        if now >= next_step {
            next_step += opts.basestation_dt;
            for r in &mut robots {
                if let Some(p) = r.true_position() {
                    r.track.push(p);
                }
            }
            inbox.extend(
                mission
                    .step(now, planner)
                    .map_err(|e| setup(e.to_string()))?,
            );
            for w in mission.take_warnings() {
                eprintln!("warning: {}: {w}", m.name);
            }
            generation_failures.extend(planner.take_warnings());
            if mission.answer().is_some() {
                break;
            }
        }
        deliver(&mut robots, &mission, &mut inbox, opts.verbose, now);
        for r in &mut robots {
            r.sim.advance(opts.agent_dt);
            if let Err(e) = r.agent.tick(&mut r.sim) {
                return Err(setup(format!("agent {}: {e}", r.member.robot.name)));
            }
            for (key, bytes) in r.agent.take_outgoing() {
                match to_basestation::decode(&bytes) {
                    Ok(message) => inbox.extend(
                        mission
                            .receive(now, message)
                            .map_err(|e| setup(e.to_string()))?,
                    ),
                    Err(e) => eprintln!("warning: {}: message on {key}: {e}", m.name),
                }
            }
            for line in r.agent.take_log() {
                if opts.verbose {
                    eprintln!("  {now:7.1} s  {}: {line}", r.member.robot.name);
                }
            }
        }
        deliver(&mut robots, &mission, &mut inbox, opts.verbose, now);
        now += opts.agent_dt;
    }
    let ending = Ending {
        mission: &mission,
        robots: &robots,
        spec: &spec,
    };
    let result = evaluate(
        m,
        &ending,
        Generation {
            round_tokens: planner.round_tokens(),
            failures: &generation_failures,
        },
        now,
        wall.elapsed(),
    );
    let _ = std::fs::remove_dir_all(&state_root);
    Ok(result)
}

/// Hands the basestation's messages to the agents; a subtask goes with the common map, so
/// the robot plans on what the whole team found.
fn deliver(
    robots: &mut [Robot],
    mission: &Mission,
    inbox: &mut Vec<(String, to_agent::Message)>,
    verbose: bool,
    now: f64,
) {
    for (robot, message) in std::mem::take(inbox) {
        let Some(r) = robots.iter_mut().find(|r| r.member.robot.name == robot) else {
            continue;
        };
        if let to_agent::Message::Subtask(s) = &message {
            if verbose {
                eprintln!("  {now:7.1} s  {robot} ← {}", s.call);
            }
            let map = to_agent::Message::Map(Box::new(mission.map_snapshot()));
            let _ = r.agent.handle(map, &mut r.sim);
        }
        // Messages go through the wire format, as over zenoh.
        let bytes = to_agent::encode(&message);
        if let Err(e) = r.agent.handle_bytes("suite", &bytes, &mut r.sim) {
            eprintln!("warning: {robot}: {e}");
        }
    }
}

/// What the planner did over a mission: each round's tokens, and the rounds its LLM did not
/// plan (the offline planner did).
struct Generation<'a> {
    round_tokens: &'a [usize],
    failures: &'a [String],
}

/// A test on a finished subtask: its call, robot and answer.
type SubtaskTest<'a> = dyn Fn(&BehaviorCall, &str, Option<&str>) -> bool + 'a;

/// What a mission ended with, as the goals are checked against it.
struct Ending<'a> {
    mission: &'a Mission,
    robots: &'a [Robot],
    spec: &'a sim::WorldSpec,
}

impl Ending<'_> {
    /// Whether some successful subtask passes `test`.
    fn succeeded(&self, test: &SubtaskTest) -> bool {
        self.mission.subtasks().iter().any(|s| match &s.state {
            SubtaskState::Done(o) if o.success => test(&s.call, &o.robot, o.answer.as_deref()),
            _ => false,
        })
    }

    /// Whether the robot `name` matches `selector`.
    fn member_ok(&self, name: &str, selector: &str) -> bool {
        self.robots
            .iter()
            .any(|r| r.member.robot.name == name && robot_matches(selector, &r.member))
    }

    /// Where each robot matching `selector` truly stands at the end.
    fn end_positions(&self, selector: &str) -> Vec<(&str, [f64; 2])> {
        self.robots
            .iter()
            .filter(|r| robot_matches(selector, &r.member))
            .filter_map(|r| Some((r.member.robot.name.as_str(), r.true_position()?)))
            .collect()
    }

    /// Whether `goal` holds, or what is missing.
    fn check(&self, goal: &Goal) -> Result<(), String> {
        match goal {
            Goal::Inspected { object, facts } => self.inspected(object, facts),
            Goal::Reached {
                regions,
                robot,
                within_m,
            } => self.reached(regions, robot, *within_m),
            Goal::Mapped {
                regions,
                count,
                robot,
            } => self.mapped(regions, *count, robot),
            Goal::Delivered {
                object,
                robot,
                within_m,
            } => self.delivered(object, robot, *within_m),
            Goal::Visited {
                object,
                robot,
                within_m,
            } => self.visited(object, robot, *within_m),
            Goal::Succeeded { calls } => self.all_succeeded(calls),
            Goal::Any { of } => {
                let errors: Vec<String> = of.iter().filter_map(|g| self.check(g).err()).collect();
                if errors.len() < of.len() {
                    Ok(())
                } else {
                    Err(format!("none of: {}", errors.join(" | ")))
                }
            }
        }
    }

    /// A successful inspection of the world object whose answer carries one of its facts.
    fn inspected(&self, object: &str, facts: &[String]) -> Result<(), String> {
        let o = self
            .spec
            .object(object)
            .ok_or_else(|| format!("no object {object} in the world"))?;
        let phrases: Vec<String> = facts
            .iter()
            .filter_map(|f| fact_phrase(o, f).ok())
            .map(|p| p.to_lowercase())
            .collect();
        let inspected_without_fact = std::cell::Cell::new(false);
        let ok = self.succeeded(&|call, _, answer| {
            let BehaviorCall::UgvInspect { object_node, .. } = call else {
                return false;
            };
            if !stands_for(self.mission.map(), object_node, o) {
                return false;
            }
            let answer = answer.unwrap_or("").to_lowercase();
            let carried = phrases.iter().any(|p| answer.contains(p.as_str()));
            if !carried {
                inspected_without_fact.set(true);
            }
            carried
        });
        if ok {
            Ok(())
        } else if inspected_without_fact.get() {
            Err(format!(
                "{object} inspected, but no answer carried {}",
                facts.join(" / ")
            ))
        } else {
            Err(format!("{object} not inspected"))
        }
    }

    /// A robot of the right kind stands at one of the regions at the end.
    fn reached(&self, regions: &[String], robot: &str, within_m: f64) -> Result<(), String> {
        let map = self.mission.map();
        let places: Vec<(&str, [f64; 2])> = regions
            .iter()
            .filter_map(|r| {
                map.node(r)
                    .map(|n| (r.as_str(), [n.position.x, n.position.y]))
            })
            .collect();
        let robots = self.end_positions(robot);
        let mut nearest: Option<(f64, &str, &str)> = None;
        for (who, p) in &robots {
            for (region, q) in &places {
                let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                if nearest.is_none_or(|(best, _, _)| d < best) {
                    nearest = Some((d, who, region));
                }
            }
        }
        match nearest {
            Some((d, _, _)) if d <= within_m => Ok(()),
            Some((d, who, region)) => {
                let went: Vec<String> = self
                    .mission
                    .subtasks()
                    .iter()
                    .filter_map(|s| match &s.state {
                        SubtaskState::Done(o)
                            if o.success
                                && s.call
                                    .target_node()
                                    .is_some_and(|t| regions.iter().any(|r| r == t)) =>
                        {
                            Some(o.robot.clone())
                        }
                        _ => None,
                    })
                    .collect();
                let history: String = went
                    .iter()
                    .map(|w| self.whereabouts(w))
                    .collect::<Vec<_>>()
                    .concat();
                Err(format!(
                    "no {} at {} at the end (nearest: {who}, {d:.0} m from {region}; \
                     within {within_m} m counts){}",
                    robot_of(robot),
                    regions.join("/"),
                    if history.is_empty() {
                        "; no robot went there".to_string()
                    } else {
                        history
                    }
                ))
            }
            None if robots.is_empty() => Err(format!("no {} in the team", robot_of(robot))),
            None => Err(format!("none of {} in the map", regions.join("/"))),
        }
    }

    fn mapped(&self, regions: &[String], count: usize, robot: &str) -> Result<(), String> {
        let mut done: Vec<String> = self
            .mission
            .subtasks()
            .iter()
            .filter(|s| {
                matches!(&s.state, SubtaskState::Done(o)
                    if o.success && self.member_ok(&o.robot, robot))
            })
            .filter(|s| matches!(s.call, BehaviorCall::UgvMapRegion { .. }))
            .filter_map(|s| s.call.target_node().map(str::to_string))
            .filter(|t| regions.iter().any(|r| r == "*" || r == t))
            .collect();
        done.sort();
        done.dedup();
        if done.len() >= count {
            Ok(())
        } else {
            let by = if robot == "any" {
                String::new()
            } else {
                format!(" by a {}", robot_of(robot))
            };
            Err(format!(
                "{} of {count} regions mapped{by} ({})",
                done.len(),
                regions.join("/")
            ))
        }
    }

    /// A robot of the right kind ends by the world object (where it truly is). Whether a map
    /// node stands for the object is said in the message, not required: a planner may send
    /// the carrier on what an inspection answer said.
    fn delivered(&self, object: &str, robot: &str, within_m: f64) -> Result<(), String> {
        let Some(o) = self.spec.object(object) else {
            return Err(format!("no object {object} in the world"));
        };
        let best = self
            .end_positions(robot)
            .into_iter()
            .map(|(who, p)| ((p[0] - o.position[0]).hypot(p[1] - o.position[1]), who))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((d, _)) if d <= within_m => Ok(()),
            Some((d, who)) => Err(format!(
                "{who} ({}) ended {d:.0} m from {object} (goal ≤ {within_m} m; {}){}",
                kind(robot),
                self.map_knows(o),
                self.whereabouts(who)
            )),
            None => Err(format!("no {} in the team", robot_of(robot))),
        }
    }

    /// A robot of the right kind came by the world object at some time (a pickup).
    fn visited(&self, object: &str, robot: &str, within_m: f64) -> Result<(), String> {
        let Some(o) = self.spec.object(object) else {
            return Err(format!("no object {object} in the world"));
        };
        let best = self
            .robots
            .iter()
            .filter(|r| robot_matches(robot, &r.member))
            .flat_map(|r| {
                r.track.iter().map(|p| {
                    (
                        (p[0] - o.position[0]).hypot(p[1] - o.position[1]),
                        r.member.robot.name.as_str(),
                    )
                })
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match best {
            Some((d, _)) if d <= within_m => Ok(()),
            Some((d, who)) => Err(format!(
                "{who} ({}) came no closer than {d:.0} m to {object} (goal ≤ {within_m} m; {}){}",
                kind(robot),
                self.map_knows(o),
                self.whereabouts(who)
            )),
            None => Err(format!("no {} in the team", robot_of(robot))),
        }
    }

    /// What the mission's map holds of world object `o`, for a failure message: the node
    /// that stands for it and the regions seeing it, or the nearest node of its label.
    fn map_knows(&self, o: &sim::world::Object) -> String {
        let map = self.mission.map();
        if let Some(n) = map.objects().find(|n| stands_for(map, &n.name, o)) {
            let seen = match map.regions_seeing(&n.name) {
                Ok(r) if !r.is_empty() => format!(
                    "seen from {}",
                    r.iter()
                        .map(|n| n.name.as_str())
                        .collect::<Vec<_>>()
                        .join("/")
                ),
                Ok(_) => "seen from no region".to_string(),
                Err(e) => format!("regions seeing it unknown: {e}"),
            };
            return format!("in the map as {}, {seen}", n.name);
        }
        let nearest = map
            .objects()
            .filter(|n| n.label == o.label)
            .map(|n| {
                let d = (n.position.x - o.position[0]).hypot(n.position.y - o.position[1]);
                (d, n.name.as_str())
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match nearest {
            Some((d, name)) => format!(
                "not in the map: the nearest {} node, {name}, is {d:.0} m from it",
                o.label
            ),
            None => format!("no {} node in the map", o.label),
        }
    }

    /// What robot `who` ran, in order, for a failure message: `; who ran a, then b`.
    fn whereabouts(&self, who: &str) -> String {
        let calls: Vec<String> = self
            .mission
            .subtasks()
            .iter()
            .filter(|s| match &s.state {
                SubtaskState::Done(o) => o.robot == who,
                SubtaskState::Dispatched { robot, .. } => robot == who,
                SubtaskState::Pending => false,
            })
            .map(|s| s.call.to_string())
            .collect();
        if calls.is_empty() {
            format!("; {who} ran no subtask")
        } else {
            format!("; {who} ran {}", calls.join(", then "))
        }
    }

    fn all_succeeded(&self, calls: &[String]) -> Result<(), String> {
        let missing: Vec<&str> = calls
            .iter()
            .filter(|c| !self.succeeded(&|call, _, _| call.to_string() == **c))
            .map(String::as_str)
            .collect();
        if missing.is_empty() {
            Ok(())
        } else {
            Err(format!("not done: {}", missing.join("; ")))
        }
    }
}

/// The text of a goal's fact about world object `o`: `attribute` (its whole value) or
/// `attribute: phrase` (a phrase of the value), or why the world does not hold it.
fn fact_phrase(o: &sim::world::Object, fact: &str) -> Result<String, String> {
    let (key, phrase) = match fact.split_once(':') {
        Some((k, p)) => (k.trim(), Some(p.trim())),
        None => (fact.trim(), None),
    };
    let value = o
        .attributes
        .get(key)
        .map(sim::vlm::value_text)
        .ok_or_else(|| {
            format!(
                "{} has no attribute {key:?} (it has {})",
                o.name,
                o.attributes.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })?;
    match phrase {
        None => Ok(value),
        Some(p) if !p.is_empty() && value.to_lowercase().contains(&p.to_lowercase()) => {
            Ok(p.to_string())
        }
        Some(p) => Err(format!("{}'s {key} ({value:?}) does not say {p:?}", o.name)),
    }
}

/// Whether map node `node` stands for world object `o`: it is the object's own node, or a
/// discovered node named after the object's label (`chemical_barrel_spot_1_3_1`) within
/// [`SAME_OBJECT_M`] of where the object truly is.
fn stands_for(map: &semantic_map::SemanticMap, node: &str, o: &sim::world::Object) -> bool {
    if node == o.name {
        return true;
    }
    let slug: String = o
        .label
        .chars()
        .map(|c| if c.is_alphanumeric() { c } else { '_' })
        .collect();
    format!("_{node}_").contains(&format!("_{slug}_"))
        && map.node(node).is_some_and(|n| {
            (n.position.x - o.position[0]).hypot(n.position.y - o.position[1]) <= SAME_OBJECT_M
        })
}

/// Checks a mission's goals against its world and prior map: every object and fact a goal
/// names is in the world, every region in the prior.
pub fn check_goals(
    m: &SuiteMission,
    spec: &sim::WorldSpec,
    prior: &semantic_map::SemanticMap,
) -> Result<(), SuiteError> {
    fn walk(
        goal: &Goal,
        spec: &sim::WorldSpec,
        prior: &semantic_map::SemanticMap,
        problems: &mut Vec<String>,
    ) {
        let object = |name: &str, problems: &mut Vec<String>| {
            let o = spec.object(name);
            if o.is_none() {
                problems.push(format!("no object {name} in world {}", spec.name));
            }
            o
        };
        let regions = |names: &[String], problems: &mut Vec<String>| {
            for r in names.iter().filter(|r| *r != "*") {
                if prior.node(r).is_none() {
                    problems.push(format!("no region {r} in the prior map"));
                }
            }
        };
        match goal {
            Goal::Inspected {
                object: name,
                facts,
            } => {
                if facts.is_empty() {
                    problems.push(format!("an inspection of {name} names no fact"));
                }
                if let Some(o) = object(name, problems) {
                    problems.extend(facts.iter().filter_map(|f| fact_phrase(o, f).err()));
                }
            }
            Goal::Reached { regions: r, .. } | Goal::Mapped { regions: r, .. } => {
                regions(r, problems)
            }
            Goal::Delivered { object: name, .. } | Goal::Visited { object: name, .. } => {
                object(name, problems);
            }
            Goal::Succeeded { .. } => {}
            Goal::Any { of } => of.iter().for_each(|g| walk(g, spec, prior, problems)),
        }
    }
    let mut problems = Vec::new();
    for g in &m.goals {
        walk(g, spec, prior, &mut problems);
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(SuiteError::Definition {
            what: format!("basestation/missions/suite.json, mission {}", m.name),
            problem: problems.join("; "),
        })
    }
}

/// The mission's world: its built-in or file world, with the objects the suite adds for it.
pub fn world_of(m: &SuiteMission, root: &Path) -> Result<sim::WorldSpec, SuiteError> {
    let setup = |problem: String| SuiteError::Setup {
        mission: m.name.clone(),
        problem,
    };
    if m.world_objects.is_empty() {
        return sim::WorldSpec::load(&m.world).map_err(|e| setup(e.to_string()));
    }
    let builtin = sim::builtin_worlds().iter().any(|(n, _)| *n == m.world);
    let path = if builtin {
        root.join("sim/worlds").join(format!("{}.json", m.world))
    } else {
        root.join(&m.world)
    };
    let text =
        std::fs::read_to_string(&path).map_err(|e| setup(format!("{}: {e}", path.display())))?;
    let mut world: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| setup(format!("{}: {e}", path.display())))?;
    let Some(objects) = world
        .as_object_mut()
        .map(|w| w.entry("objects").or_insert_with(|| serde_json::json!([])))
        .and_then(|o| o.as_array_mut())
    else {
        return Err(setup(format!("{}: no objects list", path.display())));
    };
    objects.extend(m.world_objects.iter().cloned());
    sim::WorldSpec::from_json(
        &world.to_string(),
        &format!("{} with the suite's objects of {}", path.display(), m.name),
    )
    .map_err(|e| setup(e.to_string()))
}

/// A subtask as the suite logs it, and whether its robot is one the expert would pick
/// (`None` for a subtask that matches no expert step or was never dispatched).
fn subtask_record(
    m: &SuiteMission,
    s: &crate::mission::Subtask,
    robots: &[Robot],
) -> SubtaskRecord {
    let (robot, outcome) = match &s.state {
        SubtaskState::Pending => (String::new(), "pending".to_string()),
        SubtaskState::Dispatched { robot, .. } => (robot.clone(), "running".to_string()),
        SubtaskState::Done(o) if o.success => (o.robot.clone(), "success".to_string()),
        SubtaskState::Done(o) => (
            o.robot.clone(),
            format!(
                "failure: {}",
                o.reason.as_ref().map(|r| r.to_string()).unwrap_or_default()
            ),
        ),
    };
    let steps: Vec<&ExpertStep> = m
        .expert
        .iter()
        .filter(|e| e.behavior == s.call.name() && target_matches(&e.target, s.call.target_node()))
        .collect();
    let optimal = (!steps.is_empty() && !robot.is_empty()).then(|| {
        robots
            .iter()
            .find(|r| r.member.robot.name == robot)
            .is_some_and(|r| steps.iter().any(|e| robot_matches(&e.robot, &r.member)))
    });
    SubtaskRecord {
        call: s.call.to_string(),
        robot,
        outcome,
        expert_step: !steps.is_empty(),
        optimal,
    }
}

/// Why a mission that did not end by itself failed (`None` when the planner answered).
fn not_ended(answer: &str, now: f64) -> Option<String> {
    if answer.is_empty() {
        Some(format!(
            "the mission did not end within {now:.0} s of sim time"
        ))
    } else if answer.starts_with("Stopped after") {
        Some("the planner never declared the mission complete (round limit)".to_string())
    } else {
        None
    }
}

/// The mission's result: its subtasks against the expert plan, its goals, whether it ended
/// by itself, and the planner's tokens and failures.
fn evaluate(
    m: &SuiteMission,
    ending: &Ending,
    generation: Generation,
    now: f64,
    wall: std::time::Duration,
) -> MissionResult {
    let mission = ending.mission;
    let log: Vec<SubtaskRecord> = mission
        .subtasks()
        .iter()
        .map(|s| subtask_record(m, s, ending.robots))
        .collect();
    let matched = log.iter().filter(|r| r.optimal.is_some()).count();
    let optimal = log.iter().filter(|r| r.optimal == Some(true)).count();
    let mut failed_goals: Vec<String> = m
        .goals
        .iter()
        .filter_map(|g| ending.check(g).err())
        .collect();
    let answer = mission.answer().unwrap_or("").to_string();
    failed_goals.extend(not_ended(&answer, now));
    for e in generation.failures {
        failed_goals.push(format!("generation failed: {e}"));
    }
    let rounds = generation.round_tokens.len();
    let tokens_total: usize = generation.round_tokens.iter().sum();
    MissionResult {
        name: m.name.clone(),
        category: m.category.clone(),
        table: m.table.clone(),
        success: failed_goals.is_empty(),
        subtasks_ratio: mission.subtasks().len() as f64 / m.expert.len().max(1) as f64,
        optimal_assignment: (matched > 0).then(|| optimal as f64 / matched as f64),
        tokens: tokens_total / rounds.max(1),
        subtasks: mission.subtasks().len(),
        expert_subtasks: m.expert.len(),
        rounds,
        tokens_total,
        tokens_max: generation.round_tokens.iter().copied().max().unwrap_or(0),
        sim_s: now,
        wall_s: wall.as_secs_f64(),
        failed_goals,
        answer,
        subtask_log: log,
    }
}

/// Figures over a group of missions (a category, a table, or all).
#[derive(Debug, Clone, Serialize)]
pub struct GroupSummary {
    /// Missions in the group.
    pub missions: usize,
    /// Share that succeeded.
    pub success_rate: f64,
    /// Mean subtasks ratio over the successful missions (None without any).
    pub subtasks_ratio: Option<f64>,
    /// Mean optimal-assignment rate over the missions that have one.
    pub optimal_assignment: Option<f64>,
    /// Mean tokens per generation call.
    pub tokens: f64,
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = values.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Summarises results.
pub fn summarize(results: &[&MissionResult]) -> GroupSummary {
    GroupSummary {
        missions: results.len(),
        success_rate: results.iter().filter(|r| r.success).count() as f64
            / results.len().max(1) as f64,
        subtasks_ratio: mean(
            results
                .iter()
                .filter(|r| r.success)
                .map(|r| r.subtasks_ratio),
        ),
        optimal_assignment: mean(results.iter().filter_map(|r| r.optimal_assignment)),
        tokens: mean(results.iter().map(|r| r.tokens as f64)).unwrap_or(0.0),
    }
}

/// The categories in Tab. I's order.
pub const CATEGORIES: [&str; 3] = ["subtask_generation", "capability_reasoning", "exploration"];

/// The summary object of `--json`: per table (`sim`, `real`), per category within each, and
/// over everything.
pub fn summary_json(results: &[MissionResult]) -> serde_json::Value {
    let mut out = serde_json::Map::new();
    for table in ["sim", "real"] {
        let of_table: Vec<&MissionResult> = results.iter().filter(|r| r.table == table).collect();
        if of_table.is_empty() {
            continue;
        }
        let mut t = serde_json::Map::new();
        t.insert(
            "all".into(),
            serde_json::to_value(summarize(&of_table)).unwrap_or_default(),
        );
        for c in CATEGORIES {
            let of: Vec<&MissionResult> = of_table
                .iter()
                .copied()
                .filter(|r| r.category == c)
                .collect();
            if !of.is_empty() {
                t.insert(
                    c.into(),
                    serde_json::to_value(summarize(&of)).unwrap_or_default(),
                );
            }
        }
        out.insert(table.into(), serde_json::Value::Object(t));
    }
    let all: Vec<&MissionResult> = results.iter().collect();
    out.insert(
        "all".into(),
        serde_json::to_value(summarize(&all)).unwrap_or_default(),
    );
    serde_json::Value::Object(out)
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.1}%", v * 100.0))
}

/// The results as text: one line per mission, then Tab. I-style figures per category.
pub fn render_table(results: &[MissionResult]) -> String {
    let mut out = String::from(
        "| mission | category | success | ST | Opt. | Tok. | rounds | sim s | why not |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in results {
        out.push_str(&format!(
            "| {} | {} | {} | {:.2} | {} | {} | {} | {:.0} | {} |\n",
            r.name,
            r.category,
            if r.success { "yes" } else { "**no**" },
            r.subtasks_ratio,
            pct(r.optimal_assignment),
            r.tokens,
            r.rounds,
            r.sim_s,
            r.failed_goals.join("; ")
        ));
    }
    out.push_str("\n| table | category | missions | Suc. | ST | Opt. | Tok. |\n| --- | --- | --- | --- | --- | --- | --- |\n");
    for table in ["sim", "real"] {
        let of_table: Vec<&MissionResult> = results.iter().filter(|r| r.table == table).collect();
        if of_table.is_empty() {
            continue;
        }
        let mut rows: Vec<(String, GroupSummary)> = CATEGORIES
            .iter()
            .filter_map(|c| {
                let of: Vec<&MissionResult> = of_table
                    .iter()
                    .copied()
                    .filter(|r| r.category == *c)
                    .collect();
                (!of.is_empty()).then(|| (c.to_string(), summarize(&of)))
            })
            .collect();
        rows.push(("all".into(), summarize(&of_table)));
        for (c, s) in rows {
            out.push_str(&format!(
                "| {table} | {c} | {} | {:.1}% | {} | {} | {:.1}k |\n",
                s.missions,
                s.success_rate * 100.0,
                s.subtasks_ratio.map_or("-".into(), |v| format!("{v:.2}")),
                pct(s.optimal_assignment),
                s.tokens / 1000.0
            ));
        }
    }
    out
}

/// Which generator the `suite` command uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SuiteLlm {
    /// The built-in offline planner (no network).
    Offline,
    /// An OpenAI-compatible endpoint (SPINE_LLM_BASE_URL, SPINE_LLM_MODEL, SPINE_LLM_API_KEY).
    Openai,
}

/// Arguments of `basestation suite`.
#[derive(Debug, Clone, clap::Args)]
pub struct SuiteArgs {
    /// Which planner.
    #[arg(long, value_enum, default_value = "offline")]
    pub llm: SuiteLlm,
    /// Print one JSON object (`missions`, `summary`).
    #[arg(long)]
    pub json: bool,
    /// Run only these missions: names, categories, or `sim` / `real` (repeatable).
    #[arg(long)]
    pub only: Vec<String>,
    /// Simulated seconds a mission may take.
    #[arg(long, default_value_t = 1800.0)]
    pub max_sim_s: f64,
    /// Print each dispatched subtask to stderr.
    #[arg(long)]
    pub verbose: bool,
}

/// Selects missions by name, category or table (all when `only` is empty).
pub fn select(all: Vec<SuiteMission>, only: &[String]) -> Vec<SuiteMission> {
    if only.is_empty() {
        return all;
    }
    all.into_iter()
        .filter(|m| {
            only.iter()
                .any(|o| *o == m.name || *o == m.category || *o == m.table)
        })
        .collect()
}

/// Runs the suite as the command does, the offline planner grounding with MiniLM from
/// `minilm_dir` (names and descriptions only when it cannot be loaded); returns the printed
/// report and the results.
pub fn run_command(
    args: &SuiteArgs,
    minilm_dir: &Path,
) -> anyhow::Result<(String, Vec<MissionResult>)> {
    let chosen = select(missions()?, &args.only);
    if chosen.is_empty() {
        anyhow::bail!(
            "--only {:?} selects no mission (names, categories, sim or real)",
            args.only
        );
    }
    let choice = match args.llm {
        SuiteLlm::Offline => PlannerChoice::Offline,
        SuiteLlm::Openai => PlannerChoice::OpenAi(crate::llm::OpenAiConfig::from_env()?),
    };
    let mut planner = MissionPlanner::from_choice(
        &choice,
        OfflinePlanner::with_similarity(crate::offline::similarity_from(minilm_dir)),
    );
    let opts = SuiteOptions {
        max_sim_s: args.max_sim_s,
        verbose: args.verbose,
        ..SuiteOptions::default()
    };
    let mut results = Vec::new();
    for m in &chosen {
        if args.verbose || !args.json {
            eprintln!("mission {} ({}, {})", m.name, m.category, m.table);
        }
        let r = run_mission(m, &mut planner, &opts)?;
        eprintln!(
            "  {} in {:.0} sim s ({:.1} s wall): ST {:.2}, Opt. {}, {} tokens/call{}",
            if r.success { "success" } else { "FAILED" },
            r.sim_s,
            r.wall_s,
            r.subtasks_ratio,
            pct(r.optimal_assignment),
            r.tokens,
            if r.failed_goals.is_empty() {
                String::new()
            } else {
                format!(" — {}", r.failed_goals.join("; "))
            }
        );
        results.push(r);
    }
    let text = if args.json {
        let missions: Vec<serde_json::Value> = results
            .iter()
            .map(|r| serde_json::to_value(r).unwrap_or_default())
            .collect();
        format!(
            "{}\n",
            serde_json::json!({"missions": missions, "summary": summary_json(&results)})
        )
    } else {
        render_table(&results)
    };
    Ok((text, results))
}
