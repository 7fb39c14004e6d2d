//! Subtask assignment (the paper's §III-B): the ready set of the plan's DAG is assigned to
//! robots by linear assignment. Cost is travel time along the map from each robot's region
//! (path length / robot speed) plus the task's own travel; robots that fail the preconditions
//! or the capability argument get a forbidden cost; robots left over get idle tasks; subtasks
//! left over wait for the next round. Spatial constraints the mission states (a radio range)
//! are honoured here rather than left to the LLM.

use std::collections::BTreeMap;

use behaviors::{BehaviorCall, check};
use semantic_map::SemanticMap;

use crate::team::TeamMember;
use mapping::assignment::{AssignmentError, solve};

/// One subtask → robot decision of a round.
#[derive(Debug, Clone, PartialEq)]
pub struct Dispatch {
    /// Index of the subtask in the plan.
    pub task: usize,
    /// The robot.
    pub robot: String,
    /// Estimated travel time, seconds.
    pub cost_s: f64,
}

/// A round's result.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Round {
    /// Subtasks sent out.
    pub dispatched: Vec<Dispatch>,
    /// Robots with nothing to do this round.
    pub idle: Vec<String>,
    /// Ready subtasks no free robot can take now (they wait).
    pub waiting: Vec<usize>,
}

/// A radio constraint from the mission ("relays communicate within 30 m"): a robot sent to a
/// comms position must end within `range_m` of `anchor` (a node), else the pair is forbidden.
#[derive(Debug, Clone, PartialEq)]
pub struct RadioConstraint {
    /// The node the relay must stay in reach of (the basestation's or another relay's region).
    pub anchor: String,
    /// Range, metres.
    pub range_m: f64,
}

/// Where a call sends the robot, if known from the map.
fn goal_region(call: &BehaviorCall, map: &SemanticMap) -> Option<String> {
    match call {
        BehaviorCall::UgvInspect { object_node, .. } => map
            .regions_seeing(object_node)
            .ok()
            .and_then(|r| r.first().map(|n| n.name.clone())),
        BehaviorCall::UgvExploreToCoord { x, y, .. } | BehaviorCall::UavExploreTo { x, y } => {
            map.nearest_region(*x, *y).map(|(n, _)| n.name.clone())
        }
        other => other.target_node().map(str::to_string),
    }
}

/// Travel time in seconds for `member` from `from` to the call's goal (straight line for the
/// UAV and for unknown paths; along the region graph for ground robots).
fn travel_time(
    member: &TeamMember,
    from: Option<&str>,
    call: &BehaviorCall,
    map: &SemanticMap,
) -> f64 {
    let speed = member.speed().max(0.05);
    let goal = goal_region(call, map);
    let (Some(from), Some(goal)) = (from, goal.as_deref()) else {
        return 0.0;
    };
    let straight = || match (map.node(from), map.node(goal)) {
        (Some(a), Some(b)) => a.position.distance_xy(&b.position),
        _ => 0.0,
    };
    let metres = if member.robot.platform.is_ground() {
        match map.shortest_path(from, goal) {
            Ok(Some(path)) => path.length,
            _ => straight() * 1.5,
        }
    } else {
        straight()
    };
    let mut seconds = metres / speed;
    // Coordinates beyond the goal region.
    if let (Some((x, y)), Some(node)) = (call.target_coord(), map.node(goal)) {
        seconds += ((node.position.x - x).hypot(node.position.y - y)) / speed;
    }
    seconds
}

/// Assigns `ready` subtasks of `tasks` to the `free` robots (names) optimally.
pub fn assign_round(
    tasks: &[BehaviorCall],
    ready: &[usize],
    team: &[TeamMember],
    free: &[String],
    locations: &BTreeMap<String, String>,
    map: &SemanticMap,
    radio: Option<&RadioConstraint>,
) -> Result<Round, AssignmentError> {
    let robots: Vec<&TeamMember> = free
        .iter()
        .filter_map(|name| team.iter().find(|m| &m.robot.name == name))
        .collect();
    let location = |m: &TeamMember| {
        locations
            .get(&m.robot.name)
            .map(String::as_str)
            .or_else(|| map.init_location())
    };
    let costs: Vec<Vec<f64>> = robots
        .iter()
        .map(|member| {
            ready
                .iter()
                .map(|&t| {
                    let call = &tasks[t];
                    if check(call, &member.robot, location(member), map).is_err() {
                        return f64::INFINITY;
                    }
                    if let Some(limit) = radio
                        && call.name() == "ugv_navigate"
                        && member.robot.has(&behaviors::Capability::Radio)
                        && let (Some(goal), Some(anchor)) = (
                            goal_region(call, map).and_then(|g| map.node(&g).cloned()),
                            map.node(&limit.anchor),
                        )
                        && goal.position.distance_xy(&anchor.position)
                            > member.radio_range_m.unwrap_or(limit.range_m)
                    {
                        return f64::INFINITY;
                    }
                    travel_time(member, location(member), call, map)
                })
                .collect()
        })
        .collect();
    let solved = solve(&costs)?;
    let mut round = Round::default();
    let mut taken = vec![false; ready.len()];
    for (r, col) in solved.row_to_col.iter().enumerate() {
        match col {
            Some(c) => {
                taken[*c] = true;
                round.dispatched.push(Dispatch {
                    task: ready[*c],
                    robot: robots[r].robot.name.clone(),
                    cost_s: costs[r][*c],
                });
            }
            None => round.idle.push(robots[r].robot.name.clone()),
        }
    }
    round.waiting = ready
        .iter()
        .zip(&taken)
        .filter(|(_, t)| !**t)
        .map(|(&i, _)| i)
        .collect();
    Ok(round)
}
