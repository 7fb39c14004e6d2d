//! What a team member is for: the purposes the team text states for what a robot has ("a
//! speaker system to sound an alarm when needed", "a winch to pull stuck vehicles out of the
//! mud", "a front-end system for object detection"), and the two ways the planner uses them.
//! A capability whose purpose matches one of the mission's clauses (by the planner's own
//! scorer) takes that clause's tasks; a carried item whose purpose shares words with the
//! mission goes with its robot to the first object the mission inspects.

use behaviors::{BehaviorCall, Platform, RobotSelector};

use super::understand::Action;
use super::{Draft, RoundInput, Similarity, push, selector_for, task_selector, words};
use crate::team::TeamMember;
use crate::validate::candidates;

/// Least score (the planner's [`Similarity`]) of a purpose and a clause for the purpose's
/// robot to take the clause's tasks: the score at which a phrase names a node. Measured with
/// MiniLM (`cargo test -p basestation --test generalise -- purpose_scores --nocapture`, every
/// stated purpose with every acting clause of the paper's and the evaluation's missions): the
/// clauses that state the need score 0.58 (winch) and 0.51 (floodlight), a relay clause with
/// "establish communication" 0.50–0.57, every other pair 0.00–0.18 — the speaker's "sound an
/// alarm when needed" with "Check the front gate for signs of an intruder" (0.03) and the
/// loudspeaker's "scare animals away" with "drive the sheep out of the orchard" (0.11)
/// included, although those clauses could use them.
pub const PURPOSE_MIN: f64 = 0.5;

/// One purpose a team member's note states for something it has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Purpose {
    /// What it has ("speaker system", "winch").
    pub means: String,
    /// The word that opens the purpose: "to" or "for".
    pub marker: String,
    /// What that is for, without the marker ("sound an alarm when needed").
    pub purpose: String,
}

/// Words after which a note names what a robot has.
const HAVING: [&str; 8] = [
    "has", "have", "with", "carries", "carry", "carrying", "mounts", "holds",
];

/// Words that open a purpose after what is had: an infinitive ("to sound"), "for".
const PURPOSE_MARKERS: [&str; 2] = ["to", "for"];

/// Determiners: after "to" they open a place, not a purpose ("connected to the base"); at the
/// front of the means they are dropped ("a winch" → "winch").
const DETERMINERS: [&str; 10] = [
    "the", "a", "an", "any", "its", "their", "his", "her", "this", "that",
];

/// Words that deny what follows a word of having ("has no winch").
const DENIALS: [&str; 4] = ["no", "not", "never", "without"];

/// The purposes `member`'s notes state: in each note, what follows a word of having
/// ("has", "with", "carries") up to "to" + a verb or "for" is the means, the rest of the note
/// its purpose. A denied having ("has no winch to …") states none.
pub fn stated_purposes(member: &TeamMember) -> Vec<Purpose> {
    member
        .notes
        .iter()
        .filter_map(|note| purpose_in(note))
        .collect()
}

fn purpose_in(note: &str) -> Option<Purpose> {
    let clean = |w: &str| {
        w.trim_matches(|c: char| !c.is_alphanumeric() && c != '-')
            .to_lowercase()
    };
    let written: Vec<&str> = note.split_whitespace().collect();
    let lower: Vec<String> = written.iter().map(|w| clean(w)).collect();
    let have = lower.iter().position(|w| HAVING.contains(&w.as_str()))?;
    if lower
        .get(have + 1)
        .is_some_and(|w| DENIALS.contains(&w.as_str()))
    {
        return None;
    }
    let marker = (have + 2..lower.len()).find(|&i| {
        PURPOSE_MARKERS.contains(&lower[i].as_str())
            && lower.get(i + 1).is_some_and(|next| {
                !DETERMINERS.contains(&next.as_str())
                    && !next.chars().next().is_some_and(|c| c.is_ascii_digit())
            })
    })?;
    let means: Vec<&str> = lower[have + 1..marker]
        .iter()
        .map(String::as_str)
        .skip_while(|w| DETERMINERS.contains(w))
        .collect();
    let purpose = written[marker + 1..]
        .join(" ")
        .trim_end_matches(|c: char| !c.is_alphanumeric())
        .to_string();
    if means.is_empty() || purpose.is_empty() {
        return None;
    }
    Some(Purpose {
        means: means.join(" "),
        marker: lower[marker].clone(),
        purpose,
    })
}

/// Whether `purpose` is that of something the member carries (a containment device): it
/// serves by being brought ([`carried_purpose`]), not by the robot taking tasks.
fn carried(member: &TeamMember, purpose: &Purpose) -> bool {
    member.carries.iter().any(|c| purpose.means.contains(c))
}

/// The score of a purpose and a clause: the planner's scorer on the two texts.
pub fn purpose_score(scorer: &dyn Similarity, purpose: &str, clause: &str) -> f64 {
    scorer.similarity(purpose, clause)
}

/// A claim of one member on one clause's tasks.
struct Claim<'a> {
    member: &'a TeamMember,
    purpose: Purpose,
    clause: usize,
    score: f64,
}

/// Capabilities serve their stated purpose: a member whose purpose matches one of the
/// mission's clauses (at [`PURPOSE_MIN`] or more, its best clause) takes that clause's tasks
/// left to any robot, those its platform can run, unless another member's purpose matches
/// the clause as well or better (equally: the purposes do not tell the robots apart, as with
/// two robots "equipped with radio relays used to establish communication"). Nothing changes
/// when no purpose matches.
pub(super) fn capability_purpose(cx: &RoundInput, d: &mut Draft) {
    let clause_score =
        |p: &Purpose, i: usize| purpose_score(cx.scorer, &p.purpose, &cx.clauses[i].text);
    let with_tasks: Vec<usize> = (0..cx.clauses.len())
        .filter(|&i| d.clause_tasks.get(i).is_some_and(|t| !t.is_empty()))
        .collect();
    let mut claims: Vec<Claim> = Vec::new();
    for member in &cx.responsive {
        for purpose in stated_purposes(member)
            .into_iter()
            .filter(|p| !carried(member, p))
        {
            let best = with_tasks
                .iter()
                .map(|&i| (i, clause_score(&purpose, i)))
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
            if let Some((clause, score)) = best.filter(|(_, s)| *s >= PURPOSE_MIN) {
                claims.push(Claim {
                    member,
                    purpose,
                    clause,
                    score,
                });
            }
        }
    }
    for claim in &claims {
        let outmatched = claims.iter().any(|o| {
            o.member.robot.name != claim.member.robot.name
                && o.clause == claim.clause
                && o.score + 1e-9 >= claim.score
        });
        if !outmatched {
            take_clause_tasks(cx, d, claim);
        }
    }
}

/// The claim's member takes its clause's tasks that are left to any robot and that it can run.
fn take_clause_tasks(cx: &RoundInput, d: &mut Draft, claim: &Claim) {
    let member = claim.member;
    let mut taken: Vec<String> = Vec::new();
    for &t in &d.clause_tasks[claim.clause] {
        let task = &mut d.tasks[t];
        let able = !candidates(
            task,
            std::slice::from_ref(member),
            &Default::default(),
            cx.map,
        )
        .0
        .is_empty();
        if task.selector() != RobotSelector::Any || !able {
            continue;
        }
        if let Some(s) = task_selector(task) {
            *s = selector_for(member, cx.team);
            taken.push(format!(
                "the {} task",
                task.target_node().unwrap_or(task.name())
            ));
        }
    }
    if !taken.is_empty() {
        d.grounding.push(format!(
            "{} goes to {}: its {} is {} {} (score {:.2} with \"{}\")",
            taken.join(" and "),
            member.robot.name,
            claim.purpose.means,
            claim.purpose.marker,
            claim.purpose.purpose,
            claim.score,
            cx.clauses[claim.clause].text
        ));
    }
}

/// A carried item whose stated purpose shares a word with the mission ("a containment
/// device to capture any harmful chemicals" and "a chemical spill at the factory") goes with
/// its robot to the first object the mission inspects, unasked (a mission that delivers
/// says where itself).
pub(super) fn carried_purpose(cx: &RoundInput, d: &mut Draft) {
    if cx.clauses.iter().any(|c| c.action == Action::Deliver) {
        return;
    }
    let Some(object) = d.entity_objects.first().cloned() else {
        return;
    };
    let mission = words(&cx.lower);
    for m in cx.team.iter().filter(|m| !m.carries.is_empty()) {
        // Words of five letters or more: "any", "when", "up" say nothing of a purpose.
        let purpose: std::collections::BTreeSet<String> = stated_purposes(m)
            .iter()
            .filter(|p| carried(m, p))
            .flat_map(|p| words(&p.purpose))
            .filter(|w| w.len() >= 5 && Platform::parse(w).is_none())
            .collect();
        let shared: Vec<&String> = purpose.intersection(&mission).collect();
        if shared.is_empty() {
            continue;
        }
        let Some(region) = super::clauses::seeing(cx.map, &object) else {
            continue;
        };
        let call = BehaviorCall::UgvNavigate {
            region_node: region.clone(),
            ugv_type: selector_for(m, cx.team),
        };
        let inspect = d
            .tasks
            .iter()
            .position(|t| t.name() == "ugv_inspect" && t.target_node() == Some(object.as_str()));
        let i = push(&mut d.tasks, call);
        if let Some(p) = inspect
            && p != i
        {
            d.deps.push((p, i));
        }
        d.grounding.push(format!(
            "{} brings its {} to {region}: the team says it is for {}",
            m.robot.name,
            m.carries.join(", "),
            shared
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ));
        break;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use behaviors::Robot;

    fn member(note: &str) -> TeamMember {
        TeamMember {
            robot: Robot::new("husky_1", Platform::Husky),
            speed_factor: 1.0,
            radio_range_m: None,
            carries: Vec::new(),
            notes: vec![note.to_string()],
        }
    }

    fn read(note: &str) -> Vec<(String, String, String)> {
        stated_purposes(&member(note))
            .into_iter()
            .map(|p| (p.means, p.marker, p.purpose))
            .collect()
    }

    #[test]
    fn purposes_are_read_after_what_is_had() {
        assert_eq!(
            read("One Warthog has a speaker system to sound an alarm when needed."),
            [(
                "speaker system".to_string(),
                "to".to_string(),
                "sound an alarm when needed".to_string()
            )]
        );
        assert_eq!(
            read(
                "Only one of them is equipped with a capable front-end system for object detection"
            ),
            [(
                "capable front-end system".to_string(),
                "for".to_string(),
                "object detection".to_string()
            )]
        );
    }

    #[test]
    fn no_purpose_without_one_stated_or_when_denied() {
        assert!(read("The Husky has no winch to tow vehicles").is_empty());
        assert!(read("The Husky has a radio connected to the base").is_empty());
        assert!(read("Warthog 3 is equipped with a radio capable of communicating within a 30 meter radius").is_empty());
        assert!(read("One Warthog carries a heavy care package and hence moves slower").is_empty());
        assert!(read("The Spot is the fastest robot on the team").is_empty());
        assert!(read("").is_empty());
        assert!(read("has to").is_empty());
    }
}
