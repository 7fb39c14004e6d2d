//! Preconditions of behavior calls against the current map and a robot, with feedback text a
//! planner can act on (the paper's validator: "closest reachable node … try explore_to_node").

use semantic_map::{NodeKind, SemanticMap};

use crate::call::BehaviorCall;
use crate::catalog::spec;
use crate::team::Robot;

/// Tolerance of coordinate behaviors, metres (the paper's "about 10 meters of error").
pub const COORD_TOLERANCE_M: f64 = 10.0;

/// Why a call is not feasible for a robot now: the feedback sentence for the planner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Infeasible {
    /// The feedback text.
    pub feedback: String,
    /// `true` when no robot of this kind could ever do it (capability or platform), as opposed
    /// to the map not allowing it yet.
    pub capability: bool,
}

impl std::fmt::Display for Infeasible {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.feedback)
    }
}

fn map_says(feedback: String) -> Infeasible {
    Infeasible {
        feedback,
        capability: false,
    }
}

/// Names in the map most similar to `name` (edit distance), for "did you mean" feedback.
pub fn similar_names(
    map: &SemanticMap,
    name: &str,
    kind: Option<NodeKind>,
    count: usize,
) -> Vec<String> {
    let mut scored: Vec<(usize, String)> = map
        .nodes()
        .filter(|n| kind.is_none_or(|k| n.kind == k))
        .map(|n| (edit_distance(&n.name, name), n.name.clone()))
        .collect();
    scored.sort();
    scored.into_iter().take(count).map(|(_, n)| n).collect()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

fn unknown(map: &SemanticMap, name: &str, kind: NodeKind) -> Infeasible {
    let similar = similar_names(map, name, Some(kind), 3);
    let hint = if similar.is_empty() {
        String::new()
    } else {
        format!(
            "; existing {kind}s with similar names: {}",
            similar.join(", ")
        )
    };
    map_says(format!(
        "\"{name}\" is not a node of the semantic graph{hint}"
    ))
}

/// Checks `call` for `robot`, standing at `location` (its region, when known): the robot
/// first (selector, ground, capabilities), then the call's target in the map.
pub fn check(
    call: &BehaviorCall,
    robot: &Robot,
    location: Option<&str>,
    map: &SemanticMap,
) -> Result<(), Infeasible> {
    check_robot(call, robot)?;
    let at = Place {
        robot,
        location,
        map,
    };
    match call {
        BehaviorCall::UgvNavigate { region_node, .. }
        | BehaviorCall::UgvMapRegion { region_node, .. } => {
            at.region(region_node)?;
            at.reach(region_node)
        }
        BehaviorCall::UgvExploreToNode { region_node, .. } => {
            at.region(region_node)?;
            if let Some(from) = location
                && map.contains(from)
                && map.path_exists(from, region_node).unwrap_or(false)
            {
                return Err(map_says(format!(
                    "a path from {}'s location ({from}) to {region_node} already exists; use ugv_navigate(region_node='{region_node}') instead",
                    robot.name
                )));
            }
            Ok(())
        }
        BehaviorCall::UgvInspect { object_node, .. } => at.inspectable(object_node),
        BehaviorCall::UgvExploreToCoord { x, y, .. } => {
            if let Some((near, distance)) = map.nearest_region(*x, *y)
                && distance <= COORD_TOLERANCE_M
                && at.reach(&near.name).is_ok()
            {
                return Err(map_says(format!(
                    "({x}, {y}) is within {COORD_TOLERANCE_M:.0} m of {} ({distance:.1} m away), which is reachable; use ugv_navigate(region_node='{}')",
                    near.name, near.name
                )));
            }
            Ok(())
        }
        BehaviorCall::UavMap { region_node } => {
            if !map.contains(region_node) {
                return Err(unknown(map, region_node, NodeKind::Region));
            }
            Ok(())
        }
        BehaviorCall::UavExploreTo { .. } => Ok(()),
        BehaviorCall::SetLabels { labels, .. } => {
            if labels.is_empty() {
                return Err(map_says("set_labels needs at least one label".to_string()));
            }
            Ok(())
        }
    }
}

/// Whether `robot` may run `call` at all: the call's selector admits it, a ground behavior
/// gets a ground robot, and it has every capability the catalog requires.
fn check_robot(call: &BehaviorCall, robot: &Robot) -> Result<(), Infeasible> {
    let behavior = call.name();
    let catalog_entry = spec(behavior).expect("every call has a catalog entry");
    if !call.selector().admits(robot) {
        return Err(Infeasible {
            feedback: format!(
                "{} ({}) is not {} as the call asks",
                robot.name,
                robot.platform,
                call.selector()
            ),
            capability: true,
        });
    }
    if catalog_entry.ground && !robot.platform.is_ground() {
        return Err(Infeasible {
            feedback: format!("{} is a UAV; {behavior} needs a ground robot", robot.name),
            capability: true,
        });
    }
    for requirement in &catalog_entry.requires {
        if !requirement.met_by(&robot.capabilities) {
            return Err(Infeasible {
                feedback: format!(
                    "{} ({}) cannot run {behavior}: it has no {}",
                    robot.name,
                    robot.platform,
                    requirement.describe()
                ),
                capability: true,
            });
        }
    }
    Ok(())
}

/// A robot where it stands in a map, for the checks of a call's target.
struct Place<'a> {
    robot: &'a Robot,
    location: Option<&'a str>,
    map: &'a SemanticMap,
}

impl Place<'_> {
    /// A ground robot with a known location has a path to `target` (anything else is not
    /// checked here); the feedback names the closest reachable pair and the exploration.
    fn reach(&self, target: &str) -> Result<(), Infeasible> {
        let (robot, map) = (self.robot, self.map);
        let Some(from) = self.location.filter(|_| robot.platform.is_ground()) else {
            return Ok(());
        };
        if !map.contains(from) {
            // The robot reported a region whose delta has not arrived: no path can be
            // checked yet, so it waits like any robot the map cannot route yet.
            return Err(map_says(format!(
                "{}'s location ({from}) is not in the map yet; its map update has not arrived",
                robot.name
            )));
        }
        if map.path_exists(from, target).unwrap_or(true) {
            return Ok(());
        }
        let pair = map.closest_reachable(from, target).ok().flatten();
        let closest = pair
            .map(|p| {
                format!(
                    "; the closest reachable pair is {}–{} ({:.1} m apart)",
                    p.from, p.to, p.distance
                )
            })
            .unwrap_or_default();
        Err(map_says(format!(
            "{target} is unreachable from {}'s location ({from}){closest}; try ugv_explore_to_node(region_node='{target}')",
            robot.name
        )))
    }

    /// `object` is an object of the map seen from a region, and one of those regions is
    /// reachable (else the first unreachable one is reported).
    fn inspectable(&self, object: &str) -> Result<(), Infeasible> {
        let map = self.map;
        match map.node(object) {
            None => return Err(unknown(map, object, NodeKind::Object)),
            Some(node) if node.kind == NodeKind::Region => {
                return Err(map_says(format!(
                    "{object} is a region, not an object; use ugv_map_region(region_node='{object}') to describe a place"
                )));
            }
            Some(_) => {}
        }
        let viewpoints = map.regions_seeing(object).unwrap_or_default();
        if viewpoints.is_empty() {
            return Err(map_says(format!(
                "{object} is not connected to any region; map the area around it first (ugv_map_region or ugv_explore_to_coord)"
            )));
        }
        // Feasible when any viewpoint is reachable; report the nearest one otherwise.
        let mut first_error = None;
        for viewpoint in &viewpoints {
            match self.reach(&viewpoint.name) {
                Ok(()) => return Ok(()),
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.expect("at least one viewpoint"))
    }

    /// `name` is a region of the map (an object gets the regions connected to it named).
    fn region(&self, name: &str) -> Result<(), Infeasible> {
        let map = self.map;
        match map.node(name) {
            None => Err(unknown(map, name, NodeKind::Region)),
            Some(node) if node.kind == NodeKind::Object => {
                let viewpoints: Vec<String> = map
                    .regions_seeing(name)
                    .map(|r| r.iter().map(|n| n.name.clone()).collect())
                    .unwrap_or_default();
                let around = if viewpoints.is_empty() {
                    String::new()
                } else {
                    format!("; regions connected to it: {}", viewpoints.join(", "))
                };
                Err(map_says(format!(
                    "{name} is an object, not a region{around}; use ugv_inspect for objects"
                )))
            }
            Some(_) => Ok(()),
        }
    }
}
