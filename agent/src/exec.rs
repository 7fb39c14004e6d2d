//! Behavior execution (paper §III-A): each subtask becomes an [`Execution`] that is stepped
//! with the robot interface and the agent's map, and yields map edits and, at the end, an
//! outcome. Navigation plans a path on the region graph and follows it leg by leg; a leg
//! that the robot cannot drive (no path, blocked for long, a detour far longer than the
//! edge, or far slower than expected) is a blocked edge: it is removed from the map
//! (`remove_connections`) and the robot re-plans around it on the graph (up to
//! [`MAX_REROUTES`] times). With no graph path left it drives straight for the target with
//! its own local planner (the simulator's or Nav2's cost map), so the regions it passes
//! are added to the map; only when that fails too does the subtask fail with "path between
//! A and B was blocked" (the first blocked edge).

use std::f64::consts::PI;

use behaviors::catalog::spec;
use behaviors::precondition::COORD_TOLERANCE_M;
use behaviors::{BehaviorCall, FailureReason, Robot};
use protocol::to_basestation::Pose2;
use semantic_map::{Connection, DeltaBatch, DeltaOp, NodeUpdate, SemanticMap};

use crate::robot::{Motion, RobotInterface};

/// A leg counts as reached within this distance of its region, metres.
pub const ARRIVE_TOLERANCE_M: f64 = 1.2;
/// A leg also counts as reached this close once the robot's own controller says it arrived,
/// metres; a robot that finished a navigation this close is at its goal region.
pub const ARRIVED_WITHIN_M: f64 = 2.0 * ARRIVE_TOLERANCE_M;
/// Blocked for longer than this (robot time) is a blocked edge, seconds.
pub const BLOCKED_FOR_S: f64 = 4.0;
/// Distance within which the robot is "at" a region, metres.
pub const AT_REGION_M: f64 = 1.6;
/// A leg's region that moved farther than this (a loop closure re-posed it) is driven to
/// where it is now, m.
pub const LEG_GOAL_MOVED_M: f64 = 0.25;
/// A target region that is gone (merged into another when a loop closure brought two visits
/// of one place together) is taken to be the region nearest its last place within this, m.
pub const MERGED_WITHIN_M: f64 = 4.0;

/// Frontier-guided exploration steps this far into unknown space at a time, metres.
pub const FRONTIER_STEP_M: f64 = 8.0;
/// Closed frontier points tried before exploration gives up.
pub const FRONTIER_TRIES: usize = 6;

/// Blocked edges a navigation re-plans around on the region graph before it tries the
/// local planner alone.
pub const MAX_REROUTES: usize = 4;

/// An inspection may be made from a region this close to the object (the camera reaches
/// about 10 m), besides the regions the map connects to the object; such regions are
/// preferred, metres.
pub const VIEW_RANGE_M: f64 = 7.0;

/// At a viewpoint farther than this from the object (the simulated camera reaches 10 m), the
/// robot first drives closer on its local planner (to [`INSPECT_STANDOFF_M`] from it),
/// metres.
pub const INSPECT_RANGE_M: f64 = 10.0;

/// How far from the object an approach stops, metres.
pub const INSPECT_STANDOFF_M: f64 = 3.5;

/// The next intermediate goal of an exploration from `pos` toward `goal`: the goal itself
/// when it is within one step; otherwise, among points one [`FRONTIER_STEP_M`] away at
/// bearings within ±90° of the goal's (30° apart), those not next to a point that proved
/// closed (`failed`), the one nearest the goal, with points outside the known map (no
/// region within [`AT_REGION_M`] × 2.5) preferred by 1 m. `None` when every way is closed.
pub fn frontier_waypoint(
    map: &SemanticMap,
    pos: [f64; 2],
    goal: [f64; 2],
    failed: &[[f64; 2]],
) -> Option<[f64; 2]> {
    let open = |p: [f64; 2]| failed.iter().all(|f| dist(*f, p) > 3.0);
    if dist(pos, goal) <= FRONTIER_STEP_M * 1.5 && open(goal) {
        return Some(goal);
    }
    let base = (goal[1] - pos[1]).atan2(goal[0] - pos[0]);
    let known = |p: [f64; 2]| {
        map.nearest_region(p[0], p[1])
            .is_some_and(|(_, d)| d <= AT_REGION_M * 2.5)
    };
    (-3..=3)
        .map(|k| {
            let a = base + k as f64 * PI / 6.0;
            [
                pos[0] + FRONTIER_STEP_M * a.cos(),
                pos[1] + FRONTIER_STEP_M * a.sin(),
            ]
        })
        .filter(|p| open(*p))
        .map(|p| (dist(p, goal) - if known(p) { 0.0 } else { 1.0 }, p))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, p)| p)
}

/// How a finished subtask ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    /// Whether it succeeded.
    pub success: bool,
    /// Why not.
    pub reason: Option<FailureReason>,
    /// Answer text.
    pub answer: Option<String>,
}

impl Finished {
    fn ok(answer: Option<String>) -> Self {
        Finished {
            success: true,
            reason: None,
            answer,
        }
    }

    fn fail(reason: FailureReason, answer: Option<String>) -> Self {
        Finished {
            success: false,
            reason: Some(reason),
            answer,
        }
    }
}

/// What one step produced.
#[derive(Debug, Default)]
pub struct Step {
    /// Map edits to publish (one batch).
    pub ops: Vec<DeltaOp>,
    /// Set when the subtask ended.
    pub finished: Option<Finished>,
}

/// An object node the robot's onboard pipeline mapped, and when the robot last saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    /// The object node.
    pub name: String,
    /// Its label.
    pub label: String,
    /// Robot time of the last frame that detected it, seconds.
    pub seen_at: f64,
}

/// What the executor knows about the robot running it.
#[derive(Debug, Clone)]
pub struct Context<'a> {
    /// The robot.
    pub robot: Robot,
    /// Nominal speed, m/s.
    pub nominal_speed: f64,
    /// The objects the robot's perception mapped, with when it last saw each.
    pub sightings: &'a [Sighting],
    /// Now on the clock the map's times are on (`first_seen`, `last_seen`): the robot's
    /// sensor clock, seconds (see `Agent::map_time`).
    pub map_time: f64,
}

#[derive(Debug, Clone)]
struct Leg {
    from: Option<String>,
    to: String,
    goal: [f64; 2],
    length: f64,
}

#[derive(Debug, Clone)]
enum After {
    Nothing,
    LookAround { region: String },
    Inspect { object: String, query: String },
}

#[derive(Debug, Clone)]
enum Phase {
    Start,
    Legs {
        legs: Vec<Leg>,
        index: usize,
        after: After,
        leg_started: Option<f64>,
        driven: f64,
        blocked_since: Option<f64>,
        /// The region the legs lead to.
        target: String,
        /// Edges found blocked on the way (removed from the map), first first.
        removed: Vec<(String, String)>,
        /// Driving straight for the target on the local planner (no graph path left).
        direct: bool,
    },
    LookAround {
        region: String,
        since: f64,
        until: f64,
        next_turn: f64,
    },
    Approach {
        object: String,
        query: String,
        target: [f64; 2],
        goal: [f64; 2],
        started: bool,
        stuck_since: Option<f64>,
        until: f64,
        from_m: f64,
    },
    Face {
        object: String,
        query: String,
        target: [f64; 2],
        until: f64,
    },
    Travel {
        goal: [f64; 2],
        tolerance: f64,
        initial: f64,
        started: bool,
        stuck_since: Option<f64>,
        /// Frontier-guided (ground robots): intermediate goals at the edge of the known map.
        frontier: bool,
        waypoint: [f64; 2],
        failed: Vec<[f64; 2]>,
    },
    Done,
}

/// What follows the last leg: nothing (`None`), a look-around, or an inspection (an
/// approach first when the object is beyond the camera's range).
fn phase_after_legs(
    after: After,
    map: &SemanticMap,
    pos: [f64; 2],
    now: f64,
    ctx: &Context,
) -> Option<Phase> {
    Some(match after {
        After::Nothing => return None,
        After::LookAround { region } => Phase::LookAround {
            region,
            since: now,
            until: now + 2.0 * PI / 0.8,
            next_turn: now,
        },
        After::Inspect { object, query } => {
            let target = map
                .node(&object)
                .map_or(pos, |n| [n.position.x, n.position.y]);
            let d = dist(pos, target);
            if d > INSPECT_RANGE_M {
                let k = (d - INSPECT_STANDOFF_M) / d;
                let goal = [
                    pos[0] + k * (target[0] - pos[0]),
                    pos[1] + k * (target[1] - pos[1]),
                ];
                Phase::Approach {
                    object,
                    query,
                    target,
                    goal,
                    started: false,
                    stuck_since: None,
                    until: now + 10.0 + 3.0 * d / ctx.nominal_speed.max(0.1),
                    from_m: d,
                }
            } else {
                Phase::Face {
                    object,
                    query,
                    target,
                    until: now + 15.0,
                }
            }
        }
    })
}

/// The way around blocked edges: on the graph without them (after an edge leg, up to
/// [`MAX_REROUTES`] times), else straight for the target on the local planner (once; the
/// `bool` says so). `None` when the straight drive failed too.
fn detour(
    map: &SemanticMap,
    pos: [f64; 2],
    target: &str,
    leg: &Leg,
    removed: &[(String, String)],
    direct: bool,
) -> Option<(Vec<Leg>, bool)> {
    if direct {
        return None;
    }
    if leg.from.is_some()
        && removed.len() <= MAX_REROUTES
        && let Some(avoid) = without_edges(map, removed)
        && let Ok(new) = Execution::plan(&avoid, pos, target)
    {
        return Some((new, false));
    }
    map.node(target).map(|n| {
        let goal = [n.position.x, n.position.y];
        let leg = Leg {
            from: None,
            to: target.to_string(),
            goal,
            length: dist(pos, goal),
        };
        (vec![leg], true)
    })
}

/// Regions move and merge while a robot drives (the SLAM re-poses them after a loop
/// closure): the legs from `index` on head for where their regions are now; a leg whose
/// region is gone is planned again from `pos`, and a target that is gone becomes the region
/// nearest its last place (within [`MERGED_WITHIN_M`]). Returns whether the current leg's
/// goal changed (to be sent again), or why the navigation cannot go on.
fn follow_moved_regions(
    map: &SemanticMap,
    legs: &mut Vec<Leg>,
    index: &mut usize,
    target: &mut String,
    pos: [f64; 2],
) -> Result<bool, FailureReason> {
    if map.node(target).is_none() {
        let last = legs.last().map_or(pos, |l| l.goal);
        match map.nearest_region(last[0], last[1]) {
            Some((n, d)) if d <= MERGED_WITHIN_M => *target = n.name.clone(),
            _ => {
                return Err(FailureReason::Unreachable {
                    target: target.clone(),
                });
            }
        }
    }
    let gone = legs[*index..].iter().any(|l| map.node(&l.to).is_none());
    if gone || legs.last().is_none_or(|l| l.to != *target) {
        *legs = Execution::plan(map, pos, target)?;
        *index = 0;
        return Ok(true);
    }
    let mut changed = false;
    for (i, leg) in legs.iter_mut().enumerate().skip(*index) {
        let Some(n) = map.node(&leg.to) else {
            continue;
        };
        let at = [n.position.x, n.position.y];
        if dist(at, leg.goal) > LEG_GOAL_MOVED_M {
            leg.goal = at;
            changed |= i == *index;
        }
    }
    Ok(changed)
}

/// A robot command's failure as the subtask's end.
fn command(r: Result<(), crate::robot::RobotError>) -> Option<Finished> {
    r.err().map(|e| {
        Finished::fail(
            FailureReason::Other {
                message: e.to_string(),
            },
            None,
        )
    })
}

/// One subtask being run.
#[derive(Debug, Clone)]
pub struct Execution {
    /// Subtask id.
    pub id: u64,
    /// The parsed call.
    pub call: BehaviorCall,
    started: f64,
    deadline_s: Option<f64>,
    phase: Phase,
    progress: f64,
    last_pos: Option<[f64; 2]>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// `map` without the connections `edges` (`None` when they cannot be removed).
fn without_edges(map: &SemanticMap, edges: &[(String, String)]) -> Option<SemanticMap> {
    let mut avoid = map.clone();
    let present: Vec<(String, String)> = edges
        .iter()
        .filter(|(a, b)| avoid.edge(a, b).is_some())
        .cloned()
        .collect();
    if !present.is_empty() {
        avoid
            // Stamped after any write, so the removal wins the map's merge rule.
            .apply(
                &DeltaBatch::new("navigation", 1, 1e12).with(DeltaOp::RemoveConnections(present)),
            )
            .ok()?;
    }
    Some(avoid)
}

/// The region the robot is at (nearest within [`AT_REGION_M`]), if any.
pub fn region_at(map: &SemanticMap, p: [f64; 2]) -> Option<String> {
    map.nearest_region(p[0], p[1])
        .filter(|(_, d)| *d <= AT_REGION_M)
        .map(|(n, _)| n.name.clone())
}

/// The region to plan from: among the regions within 4 m, nearest first, the first that is
/// `target` or has a path to it; otherwise the region the robot is at.
pub fn start_region(map: &SemanticMap, p: [f64; 2], target: Option<&str>) -> Option<String> {
    if let Some(target) = target.filter(|t| map.contains(t)) {
        let mut near = map.regions_within(p[0], p[1], 4.0);
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((n, _)) = near
            .iter()
            .find(|(n, _)| n.name == target || map.path_exists(&n.name, target).unwrap_or(false))
        {
            return Some(n.name.clone());
        }
    }
    region_at(map, p)
}

/// Checks the call's capability requirements; `Some(missing)` names the first one unmet.
pub fn missing_capability(call: &BehaviorCall, robot: &Robot) -> Option<String> {
    let entry = spec(call.name())?;
    entry
        .requires
        .iter()
        .find(|r| !r.met_by(&robot.capabilities))
        .map(|r| r.describe())
}

impl Execution {
    /// A subtask starting at robot time `now`.
    pub fn new(id: u64, call: BehaviorCall, now: f64, deadline_s: Option<f64>) -> Execution {
        Execution {
            id,
            call,
            started: now,
            deadline_s,
            phase: Phase::Start,
            progress: 0.0,
            last_pos: None,
        }
    }

    /// Progress, 0 to 1.
    pub fn progress(&self) -> f64 {
        self.progress.clamp(0.0, 1.0)
    }

    /// Stops the robot and ends the subtask with `reason` (cancel, pre-empt).
    pub fn abort(&mut self, robot: &mut dyn RobotInterface, reason: FailureReason) -> Finished {
        let _ = robot.stop();
        robot.set_looking(false);
        self.phase = Phase::Done;
        Finished::fail(reason, None)
    }

    /// Plans legs from the robot's position to `target` on the region graph.
    fn plan(map: &SemanticMap, pos: [f64; 2], target: &str) -> Result<Vec<Leg>, FailureReason> {
        let unreachable = || FailureReason::Unreachable {
            target: target.to_string(),
        };
        let goal_node = map.node(target).ok_or_else(unreachable)?;
        let mut legs = Vec::new();
        let start = match start_region(map, pos, Some(target)) {
            Some(r)
                if map
                    .node(&r)
                    .is_some_and(|n| dist(pos, [n.position.x, n.position.y]) <= AT_REGION_M) =>
            {
                r
            }
            Some(r) => {
                let n = map.node(&r).expect("listed");
                legs.push(Leg {
                    from: None,
                    to: r.clone(),
                    goal: [n.position.x, n.position.y],
                    length: dist(pos, [n.position.x, n.position.y]),
                });
                r
            }
            None => {
                // Approach the nearest region first.
                let (near, d) = map.nearest_region(pos[0], pos[1]).ok_or_else(unreachable)?;
                legs.push(Leg {
                    from: None,
                    to: near.name.clone(),
                    goal: [near.position.x, near.position.y],
                    length: d,
                });
                near.name.clone()
            }
        };
        if start == target {
            if legs.is_empty() {
                legs.push(Leg {
                    from: None,
                    to: target.to_string(),
                    goal: [goal_node.position.x, goal_node.position.y],
                    length: dist(pos, [goal_node.position.x, goal_node.position.y]),
                });
            }
            return Ok(legs);
        }
        let path = map
            .shortest_path(&start, target)
            .ok()
            .flatten()
            .ok_or_else(unreachable)?;
        for pair in path.regions.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            let (Some(na), Some(nb)) = (map.node(a), map.node(b)) else {
                return Err(unreachable());
            };
            let (pa, pb) = (
                [na.position.x, na.position.y],
                [nb.position.x, nb.position.y],
            );
            legs.push(Leg {
                from: Some(a.clone()),
                to: b.clone(),
                goal: pb,
                length: dist(pa, pb),
            });
        }
        Ok(legs)
    }

    fn start(&mut self, map: &SemanticMap, ctx: &Context, pos: [f64; 2]) -> Result<(), Finished> {
        let target = match &self.call {
            BehaviorCall::UgvInspect { object_node, .. } => map
                .regions_seeing(object_node)
                .ok()
                .and_then(|v| v.first().map(|n| n.name.clone())),
            other => other.target_node().map(str::to_string),
        };
        let location = start_region(map, pos, target.as_deref());
        if let Err(infeasible) = behaviors::check(&self.call, &ctx.robot, location.as_deref(), map)
        {
            let reason = if infeasible.capability {
                FailureReason::Capability {
                    missing: missing_capability(&self.call, &ctx.robot)
                        .unwrap_or_else(|| "the platform this call asks for".into()),
                }
            } else {
                match self.call.target_node() {
                    Some(t) if infeasible.feedback.contains("unreachable") => {
                        FailureReason::Unreachable { target: t.into() }
                    }
                    _ => FailureReason::Other {
                        message: infeasible.feedback.clone(),
                    },
                }
            };
            return Err(Finished::fail(reason, Some(infeasible.feedback)));
        }
        let legs_to = |target: &str, after: After| -> Result<Phase, Finished> {
            let legs = Self::plan(map, pos, target).map_err(|r| Finished::fail(r, None))?;
            Ok(Phase::Legs {
                legs,
                index: 0,
                after,
                leg_started: None,
                driven: 0.0,
                blocked_since: None,
                target: target.to_string(),
                removed: Vec::new(),
                direct: false,
            })
        };
        self.phase = match &self.call {
            BehaviorCall::UgvNavigate { region_node, .. } => legs_to(region_node, After::Nothing)?,
            BehaviorCall::UgvMapRegion { region_node, .. } => legs_to(
                region_node,
                After::LookAround {
                    region: region_node.clone(),
                },
            )?,
            BehaviorCall::UgvInspect {
                object_node, query, ..
            } => {
                // The closest region by path length among those the map connects to the
                // object and those within view range of it.
                let mut viewpoints: Vec<String> = map
                    .regions_seeing(object_node)
                    .unwrap_or_default()
                    .into_iter()
                    .map(|n| n.name.clone())
                    .collect();
                if let Some(o) = map.node(object_node) {
                    for (n, _) in map.regions_within(o.position.x, o.position.y, VIEW_RANGE_M) {
                        if !viewpoints.contains(&n.name) {
                            viewpoints.push(n.name.clone());
                        }
                    }
                }
                let object_at = map.node(object_node).map(|o| [o.position.x, o.position.y]);
                // (out of view range, path length): in range first, then the shortest path.
                let mut best: Option<((bool, f64), String)> = None;
                for v in viewpoints {
                    if let Ok(legs) = Self::plan(map, pos, &v) {
                        let len: f64 = legs.iter().map(|l| l.length).sum();
                        let far = match (object_at, map.node(&v)) {
                            (Some(o), Some(n)) => {
                                dist(o, [n.position.x, n.position.y]) > VIEW_RANGE_M
                            }
                            _ => true,
                        };
                        let key = (far, len);
                        if best.as_ref().is_none_or(|(b, _)| key < *b) {
                            best = Some((key, v));
                        }
                    }
                }
                let Some((_, viewpoint)) = best else {
                    return Err(Finished::fail(
                        FailureReason::Unreachable {
                            target: object_node.clone(),
                        },
                        None,
                    ));
                };
                legs_to(
                    &viewpoint,
                    After::Inspect {
                        object: object_node.clone(),
                        query: query.clone(),
                    },
                )?
            }
            BehaviorCall::UgvExploreToCoord { x, y, .. } | BehaviorCall::UavExploreTo { x, y } => {
                Phase::Travel {
                    goal: [*x, *y],
                    tolerance: COORD_TOLERANCE_M,
                    initial: dist(pos, [*x, *y]).max(1e-6),
                    started: false,
                    stuck_since: None,
                    frontier: ctx.robot.platform.is_ground(),
                    waypoint: [*x, *y],
                    failed: Vec::new(),
                }
            }
            BehaviorCall::UgvExploreToNode { region_node, .. }
            | BehaviorCall::UavMap { region_node } => {
                let n = map.node(region_node).expect("checked by the precondition");
                let goal = [n.position.x, n.position.y];
                Phase::Travel {
                    goal,
                    tolerance: if ctx.robot.platform.is_ground() {
                        AT_REGION_M
                    } else {
                        COORD_TOLERANCE_M
                    },
                    initial: dist(pos, goal).max(1e-6),
                    started: false,
                    stuck_since: None,
                    frontier: ctx.robot.platform.is_ground(),
                    waypoint: goal,
                    failed: Vec::new(),
                }
            }
            BehaviorCall::SetLabels { .. } => {
                return Err(Finished::ok(None));
            }
        };
        Ok(())
    }

    /// Advances the subtask by one control step at robot time `now`.
    pub fn step(
        &mut self,
        robot: &mut dyn RobotInterface,
        map: &SemanticMap,
        ctx: &Context,
    ) -> Step {
        let mut step = Step::default();
        let now = robot.time();
        let Some(p) = robot.pose() else {
            return step; // wait for localisation
        };
        let pos = [p.x, p.y];
        let moved = self.last_pos.map_or(0.0, |l| dist(l, pos));
        self.last_pos = Some(pos);
        if let Some(limit) = self.deadline_s
            && now - self.started > limit
        {
            step.finished = Some(self.abort(robot, FailureReason::Timeout { after_s: limit }));
            return step;
        }
        if matches!(self.phase, Phase::Start)
            && let Err(finished) = self.start(map, ctx, pos)
        {
            self.phase = Phase::Done;
            step.finished = Some(finished);
            return step;
        }
        match &self.phase {
            Phase::Start | Phase::Done => step,
            Phase::Legs { .. } => self.step_legs(robot, map, ctx, now, pos, moved),
            Phase::LookAround { .. } => self.step_look_around(robot, map, ctx, now),
            Phase::Approach { .. } => self.step_approach(robot, now, pos),
            Phase::Face { .. } => self.step_face(robot, now, p),
            Phase::Travel { .. } => self.step_travel(robot, map, now, pos),
        }
    }

    /// Drives the planned legs one by one; a leg it cannot drive is a blocked edge: it
    /// re-plans around it, or drives straight for the target once.
    fn step_legs(
        &mut self,
        robot: &mut dyn RobotInterface,
        map: &SemanticMap,
        ctx: &Context,
        now: f64,
        pos: [f64; 2],
        moved: f64,
    ) -> Step {
        let mut step = Step::default();
        let Phase::Legs {
            legs,
            index,
            after,
            leg_started,
            driven,
            blocked_since,
            target,
            removed,
            direct,
        } = &mut self.phase
        else {
            return step;
        };
        match follow_moved_regions(map, legs, index, target, pos) {
            Ok(true) if leg_started.is_some() => {
                let goal = legs[*index].goal;
                if let Some(f) = command(robot.go_to(goal[0], goal[1])) {
                    step.finished = Some(f);
                    self.phase = Phase::Done;
                    return step;
                }
            }
            Ok(_) => {}
            Err(reason) => {
                let _ = robot.stop();
                step.finished = Some(Finished::fail(reason, None));
                self.phase = Phase::Done;
                return step;
            }
        }
        let leg = legs[*index].clone();
        if leg_started.is_none() {
            *leg_started = Some(now);
            *driven = 0.0;
            *blocked_since = None;
            if let Some(f) = command(robot.go_to(leg.goal[0], leg.goal[1])) {
                step.finished = Some(f);
                self.phase = Phase::Done;
                return step;
            }
            return step;
        }
        *driven += moved;
        let elapsed = now - leg_started.unwrap_or(now);
        let d = dist(pos, leg.goal);
        let motion = robot.motion();
        let arrived =
            d <= ARRIVE_TOLERANCE_M || (motion == Motion::Arrived && d <= ARRIVED_WITHIN_M);
        if arrived {
            *index += 1;
            *leg_started = None;
            self.progress = *index as f64 / (legs.len() as f64 + 1.0);
            if *index == legs.len() {
                let _ = robot.stop();
                match phase_after_legs(after.clone(), map, pos, now, ctx) {
                    Some(next) => self.phase = next,
                    None => {
                        self.phase = Phase::Done;
                        step.finished = Some(Finished::ok(None));
                    }
                }
            }
            return step;
        }
        if matches!(motion, Motion::Blocked { .. }) {
            blocked_since.get_or_insert(now);
        } else {
            *blocked_since = None;
        }
        let expected = leg.length / ctx.nominal_speed.max(0.1);
        // Straight for the target, the local planner may detour a good deal.
        let (stretch, slack) = if *direct { (3.0, 15.0) } else { (2.0, 6.0) };
        // The local planner gave up short of the goal (it went to the nearest free
        // place: the goal is inside an obstacle) or found no path.
        let blocked = motion == Motion::NoPath
            || motion == Motion::Arrived
            || blocked_since.is_some_and(|t| now - t > BLOCKED_FOR_S)
            || *driven > stretch * leg.length + slack
            || elapsed > (stretch + 1.0) * expected + 20.0 + slack;
        if blocked {
            let _ = robot.stop();
            if let Some(from) = &leg.from {
                step.ops.push(DeltaOp::RemoveConnections(vec![(
                    from.clone(),
                    leg.to.clone(),
                )]));
                removed.push((from.clone(), leg.to.clone()));
            }
            let reroute = detour(map, pos, target, &leg, removed, *direct);
            if let Some((new, straight)) = reroute {
                *legs = new;
                *index = 0;
                *leg_started = None;
                *direct = straight;
                return step;
            }
            step.finished = Some(match removed.first() {
                Some((from, to)) => Finished::fail(
                    FailureReason::Blocked {
                        from: from.clone(),
                        to: to.clone(),
                    },
                    None,
                ),
                None => Finished::fail(
                    FailureReason::Unreachable {
                        target: leg.to.clone(),
                    },
                    None,
                ),
            });
            self.phase = Phase::Done;
        }
        step
    }

    /// Turns on the spot while the onboard pipeline maps what the camera sees; at the end,
    /// answers with the objects seen meanwhile.
    fn step_look_around(
        &mut self,
        robot: &mut dyn RobotInterface,
        map: &SemanticMap,
        ctx: &Context,
        now: f64,
    ) -> Step {
        let mut step = Step::default();
        let Phase::LookAround {
            region,
            since,
            until,
            next_turn,
        } = &mut self.phase
        else {
            return step;
        };
        if now >= *next_turn {
            *next_turn = now + 0.5;
            robot.set_looking(true);
            if let Some(f) = command(robot.set_velocity(0.0, 0.8)) {
                robot.set_looking(false);
                step.finished = Some(f);
                self.phase = Phase::Done;
                return step;
            }
        }
        if now >= *until {
            let _ = robot.stop();
            robot.set_looking(false);
            let (ops, answer) = in_view(map, ctx, region, *since);
            step.ops = ops;
            step.finished = Some(Finished::ok(Some(answer)));
            self.phase = Phase::Done;
        }
        step
    }

    /// Drives closer to the object on the local planner, then faces it.
    fn step_approach(&mut self, robot: &mut dyn RobotInterface, now: f64, pos: [f64; 2]) -> Step {
        let mut step = Step::default();
        let Phase::Approach {
            object,
            query,
            target,
            goal,
            started,
            stuck_since,
            until,
            from_m,
        } = &mut self.phase
        else {
            return step;
        };
        // Closer to the object on the local planner; whatever stops it (or a detour
        // that leads away from it), look from where it got to.
        if !*started {
            *started = true;
            if let Some(f) = command(robot.go_to(goal[0], goal[1])) {
                step.finished = Some(f);
                self.phase = Phase::Done;
            }
            return step;
        }
        let motion = robot.motion();
        if matches!(motion, Motion::Blocked { .. }) {
            stuck_since.get_or_insert(now);
        } else {
            *stuck_since = None;
        }
        let d = dist(pos, *target);
        let done = d <= INSPECT_RANGE_M - 1.0
            || d > *from_m + 1.0
            || matches!(motion, Motion::Arrived | Motion::Idle | Motion::NoPath)
            || stuck_since.is_some_and(|t| now - t > BLOCKED_FOR_S)
            || now >= *until;
        if done {
            let _ = robot.stop();
            self.phase = Phase::Face {
                object: object.clone(),
                query: query.clone(),
                target: *target,
                until: now + 15.0,
            };
        }
        step
    }

    /// Turns toward the object, then asks the VLM about it.
    fn step_face(&mut self, robot: &mut dyn RobotInterface, now: f64, p: Pose2) -> Step {
        let mut step = Step::default();
        let Phase::Face {
            object,
            query,
            target,
            until,
        } = &mut self.phase
        else {
            return step;
        };
        let heading = (target[1] - p.y).atan2(target[0] - p.x);
        let err = wrap(heading - p.yaw);
        if err.abs() > 0.15 && now < *until {
            let _ = robot.set_velocity(0.0, (1.5 * err).clamp(-1.0, 1.0));
            return step;
        }
        let _ = robot.stop();
        let (object, query) = (object.clone(), query.clone());
        self.phase = Phase::Done;
        step.finished = Some(match robot.inspect(&object, &query) {
            Ok(o) if o.visible => Finished::ok(Some(o.answer)),
            Ok(o) => Finished::fail(
                FailureReason::Other {
                    message: format!("{object} was not in view: {}", o.answer),
                },
                Some(o.answer),
            ),
            Err(crate::robot::RobotError::NoVlm { hint, .. }) => Finished::fail(
                FailureReason::NoVlm,
                Some(format!("no VLM configured to answer {query:?}: {hint}")),
            ),
            Err(e) => Finished::fail(
                FailureReason::Other {
                    message: e.to_string(),
                },
                None,
            ),
        });
        step
    }

    /// Drives to a coordinate through intermediate goals (frontier-guided on the ground).
    fn step_travel(
        &mut self,
        robot: &mut dyn RobotInterface,
        map: &SemanticMap,
        now: f64,
        pos: [f64; 2],
    ) -> Step {
        let mut step = Step::default();
        let Phase::Travel {
            goal,
            tolerance,
            initial,
            started,
            stuck_since,
            frontier,
            waypoint,
            failed,
        } = &mut self.phase
        else {
            return step;
        };
        let (goal, tol) = (*goal, *tolerance);
        let d = dist(pos, goal);
        self.progress = 1.0 - d / *initial;
        let mut next = None;
        if !*started {
            *started = true;
            next = Some(if *frontier {
                frontier_waypoint(map, pos, goal, failed)
            } else {
                Some(goal)
            });
        } else if d <= tol.min(2.0) {
            let _ = robot.stop();
            self.phase = Phase::Done;
            step.finished = Some(Finished::ok(Some(format!("reached within {d:.1} m"))));
            return step;
        } else {
            let motion = robot.motion();
            if matches!(motion, Motion::Blocked { .. }) {
                stuck_since.get_or_insert(now);
            } else {
                *stuck_since = None;
            }
            let stuck =
                motion == Motion::NoPath || stuck_since.is_some_and(|t| now - t > BLOCKED_FOR_S);
            let at_goal = *waypoint == goal;
            let reached = dist(pos, *waypoint) <= ARRIVE_TOLERANCE_M
                || matches!(motion, Motion::Arrived | Motion::Idle);
            if stuck && *frontier && failed.len() < FRONTIER_TRIES {
                // This way is closed: try another frontier point.
                failed.push(*waypoint);
                next = Some(frontier_waypoint(map, pos, goal, failed));
            } else if stuck || (reached && at_goal) {
                next = Some(None);
            } else if reached {
                next = Some(frontier_waypoint(map, pos, goal, failed));
            }
        }
        match next {
            None => {}
            Some(Some(w)) => {
                *waypoint = w;
                *stuck_since = None;
                if let Some(f) = command(robot.go_to(w[0], w[1])) {
                    step.finished = Some(f);
                    self.phase = Phase::Done;
                }
            }
            Some(None) => {
                let _ = robot.stop();
                self.phase = Phase::Done;
                step.finished = Some(if d <= tol {
                    Finished::ok(Some(format!("reached within {d:.1} m")))
                } else {
                    Finished::fail(FailureReason::NotReached { distance_m: d }, None)
                });
            }
        }
        step
    }
}

/// The answer of a look-around from `region` that began at `since`: the object nodes the
/// pipeline mapped and saw meanwhile, each connected to `region` (the camera saw it from
/// there), and the region's description naming them.
fn in_view(map: &SemanticMap, ctx: &Context, region: &str, since: f64) -> (Vec<DeltaOp>, String) {
    let seen: Vec<&Sighting> = ctx
        .sightings
        .iter()
        .filter(|s| s.seen_at >= since && map.contains(&s.name))
        .collect();
    let connect: Vec<Connection> = seen
        .iter()
        .filter(|s| map.edge(&s.name, region).is_none())
        .map(|s| Connection::new(s.name.clone(), region))
        .collect();
    let names: Vec<String> = seen
        .iter()
        .map(|s| format!("{} ({})", s.name, s.label))
        .collect();
    let description = if names.is_empty() {
        format!("{region}: no objects in view")
    } else {
        format!("{region}: in view: {}", names.join(", "))
    };
    let mut ops = Vec::new();
    if !connect.is_empty() {
        ops.push(DeltaOp::AddConnections(connect));
    }
    ops.push(DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
        name: region.to_string(),
        description: Some(description.clone()),
        last_seen: Some(ctx.map_time),
        ..NodeUpdate::default()
    }]));
    (ops, description)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(map: &mut SemanticMap, ops: Vec<DeltaOp>) {
        let mut b = DeltaBatch::new("test", 1, 0.0);
        b.ops = ops;
        map.apply(&b).unwrap();
    }

    fn region(name: &str, x: f64, y: f64) -> semantic_map::Node {
        semantic_map::Node::region(name, x, y)
    }

    fn moved(name: &str, x: f64, y: f64) -> DeltaOp {
        DeltaOp::UpdateNodeAttributes(vec![NodeUpdate {
            name: name.into(),
            position: Some(semantic_map::Position::xy(x, y)),
            ..NodeUpdate::default()
        }])
    }

    #[test]
    fn legs_follow_regions_that_move_and_merge_while_driving() {
        let mut map = SemanticMap::new();
        apply(
            &mut map,
            vec![
                DeltaOp::AddNodes(vec![
                    region("a", 0.0, 0.0),
                    region("b", 5.0, 0.0),
                    region("c", 10.0, 0.0),
                ]),
                DeltaOp::AddConnections(vec![Connection::new("a", "b"), Connection::new("b", "c")]),
            ],
        );
        let mut legs = Execution::plan(&map, [0.0, 0.0], "c").unwrap();
        let (mut index, mut target) = (0, "c".to_string());
        assert_eq!(legs.len(), 2);
        // The next region moved: its leg heads for where it is now, to be sent again.
        apply(&mut map, vec![moved("b", 5.0, 1.0)]);
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(f, Ok(true));
        assert_eq!(legs[0].goal, [5.0, 1.0]);
        // A later one moved by less than the threshold: nothing to send.
        apply(&mut map, vec![moved("c", 10.1, 0.0)]);
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(f, Ok(false));
        // A later leg's region moved: its goal follows, the current leg is not sent again.
        apply(&mut map, vec![moved("c", 10.0, 2.0)]);
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(f, Ok(false));
        assert_eq!(legs[1].goal, [10.0, 2.0]);
        // The next region merged into another: the legs are planned again through it.
        apply(
            &mut map,
            vec![
                DeltaOp::RemoveNodes(vec!["b".into()]),
                DeltaOp::AddNodes(vec![region("b2", 5.0, 0.5)]),
                DeltaOp::AddConnections(vec![
                    Connection::new("a", "b2"),
                    Connection::new("b2", "c"),
                ]),
            ],
        );
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(f, Ok(true));
        assert_eq!((index, legs[0].to.as_str()), (0, "b2"));
        // The target merged into a region 1 m off: that one is the target now.
        apply(
            &mut map,
            vec![
                DeltaOp::RemoveNodes(vec!["c".into()]),
                DeltaOp::AddNodes(vec![region("c2", 11.0, 2.0)]),
                DeltaOp::AddConnections(vec![Connection::new("b2", "c2")]),
            ],
        );
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(f, Ok(true));
        assert_eq!(
            (target.as_str(), legs.last().unwrap().to.as_str()),
            ("c2", "c2")
        );
        // The target gone with no region near its place: unreachable, named.
        apply(&mut map, vec![DeltaOp::RemoveNodes(vec!["c2".into()])]);
        let f = follow_moved_regions(&map, &mut legs, &mut index, &mut target, [0.0, 0.0]);
        assert_eq!(
            f,
            Err(FailureReason::Unreachable {
                target: "c2".into()
            })
        );
    }

    #[test]
    fn frontier_waypoints_head_for_the_goal_and_go_around_closed_ones() {
        let map = SemanticMap::new();
        let w = frontier_waypoint(&map, [0.0, 0.0], [30.0, 0.0], &[]).unwrap();
        assert!(dist(w, [FRONTIER_STEP_M, 0.0]) < 1e-9, "{w:?}");
        // Straight ahead is closed: 30° to one side.
        let w = frontier_waypoint(&map, [0.0, 0.0], [30.0, 0.0], &[[8.0, 0.0]]).unwrap();
        assert!((w[1].abs() - 4.0).abs() < 1e-6, "{w:?}");
        // Near the goal: the goal itself.
        assert_eq!(
            frontier_waypoint(&map, [20.0, 0.0], [30.0, 0.0], &[]),
            Some([30.0, 0.0])
        );
        // Every way closed.
        let closed: Vec<[f64; 2]> = (-3..=3)
            .map(|k| {
                let a = k as f64 * PI / 6.0;
                [FRONTIER_STEP_M * a.cos(), FRONTIER_STEP_M * a.sin()]
            })
            .collect();
        assert_eq!(
            frontier_waypoint(&map, [0.0, 0.0], [30.0, 0.0], &closed),
            None
        );
    }
}
