//! Validation (assume-guarantee): every subtask of a plan against the current map and the
//! team's capabilities, with the feedback the planner gets when it fails.

use std::collections::BTreeMap;

use behaviors::{BehaviorCall, Infeasible, check};
use semantic_map::SemanticMap;

use crate::plan::Plan;
use crate::team::TeamMember;

/// Robots able to run `call` now, with the first reason against each of the others.
pub fn candidates<'a>(
    call: &BehaviorCall,
    team: &'a [TeamMember],
    locations: &BTreeMap<String, String>,
    map: &SemanticMap,
) -> (Vec<&'a TeamMember>, Vec<Infeasible>) {
    let mut able = Vec::new();
    let mut reasons = Vec::new();
    for member in team {
        let location = locations
            .get(&member.robot.name)
            .map(String::as_str)
            .or_else(|| map.init_location());
        match check(call, &member.robot, location, map) {
            Ok(()) => able.push(member),
            Err(reason) => reasons.push(reason),
        }
    }
    (able, reasons)
}

/// Feedback for every infeasible subtask (empty when the plan is valid).
pub fn validate(
    plan: &Plan,
    team: &[TeamMember],
    locations: &BTreeMap<String, String>,
    map: &SemanticMap,
) -> Vec<String> {
    let mut feedback = Vec::new();
    for call in &plan.tasks {
        let (able, reasons) = candidates(call, team, locations, map);
        if !able.is_empty() {
            continue;
        }
        // Prefer what the map says over capability mismatches of robots the call did not
        // mean; with only capability reasons, say that no robot qualifies.
        let map_reason = reasons.iter().find(|r| !r.capability);
        let text = match map_reason {
            Some(reason) => reason.feedback.clone(),
            None => {
                let selected: Vec<&Infeasible> = reasons
                    .iter()
                    .zip(team)
                    .filter(|(_, m)| call.selector().admits(&m.robot))
                    .map(|(r, _)| r)
                    .collect();
                match selected.first() {
                    Some(reason) => reason.feedback.clone(),
                    None => format!("no robot of the team is {}", call.selector()),
                }
            }
        };
        feedback.push(format!("`{call}` is infeasible: {text}"));
    }
    feedback
}
