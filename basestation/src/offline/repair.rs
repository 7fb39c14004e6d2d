//! Self-repair: the offline planner's draft checked by the validator the LLM loop uses
//! ([`crate::validate::validate`]), and each infeasible subtask repaired from what the map and
//! the team say before the plan is returned — an unreachable region or object becomes an
//! exploration towards it, an impossible robot choice is chosen again, an object named as a
//! region is inspected (and the reverse); what cannot be repaired is dropped, saying why.

use std::collections::BTreeMap;

use behaviors::{BehaviorCall, RobotSelector};
use semantic_map::{NodeKind, SemanticMap};

use crate::plan::{Plan, find_cycle};
use crate::team::TeamMember;
use crate::validate::{candidates, validate};

/// Passes of validation and repair at most (a repair is itself validated).
const PASSES: usize = 3;

/// Repairs `tasks` (with `deps`, (prior, dependent) indices) until the validator accepts the
/// plan for `team` on `map` (every robot at the map's start, as the planner assumes): returns
/// the repaired tasks, their dependencies and one note per repair or drop.
pub fn repair(
    tasks: Vec<BehaviorCall>,
    deps: Vec<(usize, usize)>,
    team: &[TeamMember],
    map: &SemanticMap,
) -> (Vec<BehaviorCall>, Vec<(usize, usize)>, Vec<String>) {
    let locations = BTreeMap::new();
    let mut tasks: Vec<Option<BehaviorCall>> = tasks.into_iter().map(Some).collect();
    let mut notes = Vec::new();
    for _ in 0..PASSES {
        let plan = Plan {
            tasks: tasks.iter().flatten().cloned().collect(),
            dependencies: Vec::new(),
            mission_answer: None,
        };
        if validate(&plan, team, &locations, map).is_empty() {
            break;
        }
        for slot in tasks.iter_mut() {
            let Some(call) = slot.clone() else { continue };
            let feedback = validate(
                &Plan {
                    tasks: vec![call.clone()],
                    dependencies: Vec::new(),
                    mission_answer: None,
                },
                team,
                &locations,
                map,
            );
            let Some(why) = feedback.first() else {
                continue;
            };
            let fixed = alternatives(&call, team, map)
                .into_iter()
                .find(|alt| feasible(alt, team, map));
            match fixed {
                Some(alt) => {
                    notes.push(format!("repaired {why} → `{alt}`"));
                    *slot = Some(alt);
                }
                None => {
                    notes.push(format!("dropped {why}"));
                    *slot = None;
                }
            }
        }
    }
    // Drop what is still infeasible, then merge repairs that became duplicates.
    for slot in tasks.iter_mut() {
        if let Some(call) = slot.as_ref()
            && !feasible(call, team, map)
        {
            notes.push(format!(
                "dropped `{call}`: still infeasible after {PASSES} repairs"
            ));
            *slot = None;
        }
    }
    let mut out: Vec<BehaviorCall> = Vec::new();
    let mut index: Vec<Option<usize>> = Vec::new();
    for slot in &tasks {
        index.push(
            slot.as_ref()
                .map(|call| match out.iter().position(|t| t == call) {
                    Some(i) => i,
                    None => {
                        out.push(call.clone());
                        out.len() - 1
                    }
                }),
        );
    }
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for (a, b) in deps {
        if let (Some(Some(a)), Some(Some(b))) = (index.get(a), index.get(b))
            && a != b
            && !edges.contains(&(*a, *b))
        {
            edges.push((*a, *b));
        }
    }
    // A merge can close a cycle: its last edge goes.
    while let Some(cycle) = find_cycle(out.len(), &edges) {
        let (a, b) = (cycle[cycle.len() - 2], cycle[cycle.len() - 1]);
        edges.retain(|e| *e != (a, b));
        notes.push(format!(
            "dropped the dependency `{}` -> `{}`: it closed a cycle",
            out[a], out[b]
        ));
    }
    (out, edges, notes)
}

fn feasible(call: &BehaviorCall, team: &[TeamMember], map: &SemanticMap) -> bool {
    !candidates(call, team, &BTreeMap::new(), map).0.is_empty()
}

/// Repairs to try for an infeasible call, most faithful first.
fn alternatives(call: &BehaviorCall, team: &[TeamMember], map: &SemanticMap) -> Vec<BehaviorCall> {
    let mut out = Vec::new();
    // The robot choice: any robot of the team that can run it, by the selector a planner
    // writes for that robot.
    let selector = call.selector();
    if selector != RobotSelector::Any {
        let mut any = call.clone();
        set_selector(&mut any, RobotSelector::Any);
        let able = candidates(&any, team, &BTreeMap::new(), map).0;
        if let Some(m) = able.first() {
            let mut rechosen = call.clone();
            set_selector(&mut rechosen, selector_of(m, team));
            out.push(rechosen);
        }
    }
    let explore = |region: &str| BehaviorCall::UgvExploreToNode {
        region_node: region.to_string(),
        ugv_type: selector.clone(),
    };
    let kind = |name: &str| map.node(name).map(|n| n.kind);
    match call {
        BehaviorCall::UgvNavigate { region_node, .. }
        | BehaviorCall::UgvMapRegion { region_node, .. } => match kind(region_node) {
            Some(NodeKind::Region) => out.push(explore(region_node)),
            Some(NodeKind::Object) => {
                out.push(BehaviorCall::UgvInspect {
                    object_node: region_node.clone(),
                    query: "describe what you see".into(),
                    ugv_type: selector.clone(),
                });
                for r in viewpoints(map, region_node) {
                    out.push(BehaviorCall::UgvNavigate {
                        region_node: r.clone(),
                        ugv_type: selector.clone(),
                    });
                    out.push(explore(&r));
                }
            }
            None => {}
        },
        BehaviorCall::UgvInspect { object_node, .. } => match kind(object_node) {
            Some(NodeKind::Region) => out.push(BehaviorCall::UgvMapRegion {
                region_node: object_node.clone(),
                ugv_type: selector.clone(),
            }),
            Some(NodeKind::Object) => {
                let regions = viewpoints(map, object_node);
                for r in &regions {
                    out.push(explore(r));
                }
                if regions.is_empty()
                    && let Some(node) = map.node(object_node)
                {
                    out.push(BehaviorCall::UgvExploreToCoord {
                        x: node.position.x,
                        y: node.position.y,
                        ugv_type: selector.clone(),
                    });
                }
            }
            None => {}
        },
        BehaviorCall::UgvExploreToNode { region_node, .. } => {
            out.push(BehaviorCall::UgvNavigate {
                region_node: region_node.clone(),
                ugv_type: selector.clone(),
            });
        }
        BehaviorCall::UgvExploreToCoord { x, y, .. } => {
            if let Some((near, _)) = map.nearest_region(*x, *y) {
                out.push(BehaviorCall::UgvNavigate {
                    region_node: near.name.clone(),
                    ugv_type: selector.clone(),
                });
            }
        }
        // No UAV that can fly it: a ground robot maps or explores instead.
        BehaviorCall::UavMap { region_node } => out.push(BehaviorCall::UgvMapRegion {
            region_node: region_node.clone(),
            ugv_type: RobotSelector::Any,
        }),
        BehaviorCall::UavExploreTo { x, y } => out.push(BehaviorCall::UgvExploreToCoord {
            x: *x,
            y: *y,
            ugv_type: RobotSelector::Any,
        }),
        _ => {}
    }
    // Each alternative with any robot, too, when the chosen one cannot run it.
    let with_any: Vec<BehaviorCall> = out
        .iter()
        .filter(|c| c.selector() != RobotSelector::Any)
        .map(|c| {
            let mut c = c.clone();
            set_selector(&mut c, RobotSelector::Any);
            c
        })
        .collect();
    out.extend(with_any);
    out.retain(|c| c != call);
    out
}

/// The regions that see an object, nearest the map's start first.
fn viewpoints(map: &SemanticMap, object: &str) -> Vec<String> {
    map.regions_seeing(object)
        .map(|r| r.iter().map(|n| n.name.clone()).collect())
        .unwrap_or_default()
}

/// The selector a plan names `member` by: its platform when it is the team's only one of
/// that platform, else its name.
fn selector_of(member: &TeamMember, team: &[TeamMember]) -> RobotSelector {
    if team
        .iter()
        .filter(|m| m.robot.platform == member.robot.platform)
        .count()
        == 1
    {
        RobotSelector::Platform(member.robot.platform)
    } else {
        RobotSelector::Robot(member.robot.name.clone())
    }
}

fn set_selector(call: &mut BehaviorCall, selector: RobotSelector) {
    match call {
        BehaviorCall::UgvNavigate { ugv_type, .. }
        | BehaviorCall::UgvMapRegion { ugv_type, .. }
        | BehaviorCall::UgvInspect { ugv_type, .. }
        | BehaviorCall::UgvExploreToNode { ugv_type, .. }
        | BehaviorCall::UgvExploreToCoord { ugv_type, .. } => *ugv_type = selector,
        _ => {}
    }
}
