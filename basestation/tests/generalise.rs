//! The offline planner beyond the paper's wording: ten paraphrases of paper missions, ten
//! missions on a farm site of ours and four farm missions whose team states what a robot's
//! equipment is for (`basestation/missions/generalise.json`, written before the planner was
//! run on them). Every first round must validate; each is right when it holds
//! what the expert's first round holds (docs/offline_planner.md lists them, right or wrong).

mod common;

use std::collections::BTreeMap;

use basestation::offline::understand::{Action, read};
use basestation::offline::{LexicalSimilarity, OfflinePlanner, PlanningState};
use basestation::plan::{PlannerOutput, plan_from_output};
use basestation::team::parse_team;
use basestation::validate::validate;
use serde_json::Value;

/// One mission's first round, judged.
struct Judged {
    name: String,
    valid: bool,
    right: bool,
    tasks: Vec<String>,
    why: Vec<String>,
}

fn judge(m: &Value, planner: &OfflinePlanner) -> Judged {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let name = m["name"].as_str().unwrap().to_string();
    let map = semantic_map::read_prior_map_file(&root.join(m["prior"].as_str().unwrap()))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let team = parse_team(m["team"].as_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let out: PlannerOutput = planner.plan(
        m["mission"].as_str().unwrap(),
        &team,
        &map,
        &PlanningState::default(),
    );
    let mut why = Vec::new();
    let (valid, tasks) = match plan_from_output(&out) {
        Ok(plan) => {
            let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
            why.extend(feedback.iter().cloned());
            (feedback.is_empty(), plan.task_strings())
        }
        Err(f) => {
            why.extend(f);
            (false, out.tasks.clone())
        }
    };
    let has = |s: &str| tasks.iter().any(|t| t.contains(s));
    for e in m["expect"].as_array().unwrap() {
        let ok = match e {
            Value::String(s) => has(s),
            Value::Array(any) => any.iter().any(|s| has(s.as_str().unwrap())),
            _ => panic!("{name}: an expect entry is a string or an array of strings"),
        };
        if !ok {
            why.push(format!("missing {e}"));
        }
    }
    for pair in m["order"].as_array().into_iter().flatten() {
        let (a, b) = (pair[0].as_str().unwrap(), pair[1].as_str().unwrap());
        if !out
            .dependency_graph
            .iter()
            .any(|d| d[0].contains(a) && d[1].contains(b))
        {
            why.push(format!("no dependency {a} -> {b}"));
        }
    }
    if m["no_purpose"].as_bool() == Some(true) && out.grounding_explanation.contains(": its ") {
        why.push(format!(
            "a task went to a robot for its equipment's purpose: {}",
            out.grounding_explanation
        ));
    }
    if m["no_tasks"].as_bool() == Some(true) {
        if !tasks.is_empty() {
            why.push("plans tasks although the map holds nothing the mission names".into());
        }
        let said = format!(
            "{} {} {}",
            out.mission_answer, out.grounding_explanation, out.reasoning
        );
        let unresolved = m["unresolved"].as_str().unwrap();
        if !said.contains(unresolved) {
            why.push(format!(
                "does not say that {unresolved:?} could not be grounded"
            ));
        }
    }
    println!(
        "{name}: {} | {}\n    {}",
        if why.is_empty() { "right" } else { "WRONG" },
        tasks.join(" | "),
        out.grounding_explanation
    );
    Judged {
        name,
        valid,
        right: why.is_empty(),
        tasks,
        why,
    }
}

fn missions() -> Vec<Value> {
    let v: Value = serde_json::from_str(include_str!("../missions/generalise.json")).unwrap();
    v["missions"].as_array().unwrap().clone()
}

fn run(planner: &OfflinePlanner) -> Vec<Judged> {
    let judged: Vec<Judged> = missions().iter().map(|m| judge(m, planner)).collect();
    let right = judged.iter().filter(|j| j.right).count();
    println!("{right} of {} first rounds right", judged.len());
    for j in judged.iter().filter(|j| !j.right) {
        println!("  {}: {:?} (tasks {:?})", j.name, j.why, j.tasks);
    }
    judged
}

#[test]
fn the_evaluation_missions_are_twenty_four() {
    let ms = missions();
    assert_eq!(ms.len(), 24);
    assert_eq!(ms.iter().filter(|m| m["set"] == "paraphrase").count(), 10);
    assert_eq!(ms.iter().filter(|m| m["set"] == "farm").count(), 10);
    assert_eq!(ms.iter().filter(|m| m["set"] == "purpose").count(), 4);
}

/// First rounds right, as measured (docs/offline_planner.md lists them): names only misses
/// the floodlight and the loudspeaker missions (no shared words with the clause that needs
/// them), MiniLM the loudspeaker one ("scare animals away" and "drive the sheep out of the
/// orchard" score 0.11).
const RIGHT_NAMES_ONLY: usize = 22;
const RIGHT_MINILM: usize = 23;

fn assert_judged(judged: &[Judged], right: usize) {
    let invalid: Vec<&str> = judged
        .iter()
        .filter(|j| !j.valid)
        .map(|j| j.name.as_str())
        .collect();
    assert!(
        invalid.is_empty(),
        "plans that do not validate: {invalid:?}"
    );
    let wrong: Vec<(&str, &Vec<String>)> = judged
        .iter()
        .filter(|j| !j.right)
        .map(|j| (j.name.as_str(), &j.why))
        .collect();
    assert_eq!(judged.len() - wrong.len(), right, "wrong: {wrong:?}");
}

#[test]
fn names_only_first_rounds() {
    assert_judged(&run(&OfflinePlanner::default()), RIGHT_NAMES_ONLY);
}

#[test]
fn clauses_are_read_by_verb_question_and_order() {
    let clauses = read(
        "Workers smelled diesel near the loading dock. Inspect the forklift in the yard for damage, then check the tractor. Is the water pump still running? After that, go to the gate and have spot_1 wait there.",
        &["spot_1".to_string()],
        &LexicalSimilarity,
    );
    let actions: Vec<Action> = clauses.iter().map(|c| c.action).collect();
    assert_eq!(
        actions,
        [
            Action::Context,
            Action::Inspect,
            Action::Inspect,
            Action::Inspect,
            Action::Navigate,
            Action::Navigate
        ],
        "{clauses:#?}"
    );
    let after: Vec<bool> = clauses.iter().map(|c| c.after_previous).collect();
    assert_eq!(after, [false, false, true, false, true, false]);
    assert!(clauses[3].question);
    assert_eq!(clauses[5].robot.as_deref(), Some("spot_1"));
    let phrases: Vec<&str> = clauses[1].phrases.iter().map(|p| p.text.as_str()).collect();
    assert_eq!(phrases, ["forklift", "yard", "damage"]);
    assert_eq!(clauses[1].phrases[1].prep.as_deref(), Some("in"));
    assert!(
        clauses[5].phrases.iter().any(|p| p.pronoun),
        "{:?}",
        clauses[5]
    );
}

#[test]
fn minilm_first_rounds() {
    let Some(scorer) = common::minilm() else {
        return;
    };
    assert_judged(
        &run(&OfflinePlanner::with_similarity(Box::new(scorer))),
        RIGHT_MINILM,
    );
}

/// The team texts' stated purposes scored against every acting clause of their missions (the
/// paper's and the evaluation's), with the scorer each planner grounds with: the figures that
/// set `purpose::PURPOSE_MIN`. The purposes the paper's team texts state are read.
#[test]
fn purpose_scores() {
    use basestation::offline::Similarity;
    use basestation::offline::purpose::{PURPOSE_MIN, purpose_score, stated_purposes};
    let paper: Value =
        serde_json::from_str(include_str!("../missions/paper_missions.json")).unwrap();
    let all: Vec<Value> = paper["missions"]
        .as_array()
        .unwrap()
        .iter()
        .chain(missions().iter())
        .cloned()
        .collect();
    let minilm = common::minilm();
    let mut stated: Vec<(String, String)> = Vec::new();
    println!(
        "threshold {PURPOSE_MIN}; names-only | MiniLM | mission: robot's means, purpose ~ clause"
    );
    for m in &all {
        let name = m["name"].as_str().unwrap();
        let team = parse_team(m["team"].as_str().unwrap()).unwrap();
        let robots: Vec<String> = team.iter().map(|t| t.robot.name.clone()).collect();
        let reader: &dyn Similarity = match &minilm {
            Some(s) => s,
            None => &LexicalSimilarity,
        };
        let clauses = read(m["mission"].as_str().unwrap(), &robots, reader);
        for member in &team {
            for p in stated_purposes(member) {
                stated.push((p.means.clone(), p.purpose.clone()));
                for c in clauses.iter().filter(|c| c.action != Action::Context) {
                    let lexical = purpose_score(&LexicalSimilarity, &p.purpose, &c.text);
                    let semantic = minilm
                        .as_ref()
                        .map(|s| {
                            format!(
                                "{:.2}",
                                purpose_score(s as &dyn Similarity, &p.purpose, &c.text)
                            )
                        })
                        .unwrap_or_else(|| "-".into());
                    assert!((0.0..=1.0).contains(&lexical));
                    println!(
                        "{lexical:.2} | {semantic} | {name}: {} {} \"{}\" ~ \"{}\"",
                        member.robot.name, p.means, p.purpose, c.text
                    );
                }
            }
        }
    }
    for (means, purpose) in [
        ("speaker system", "sound an alarm when needed"),
        ("containment device", "capture any harmful chemicals"),
        ("radio relays used", "establish communication"),
        (
            "capable front-end system",
            "object detection and scene understanding",
        ),
        ("winch", "pull stuck vehicles out of the mud"),
        ("floodlight", "light up dark work areas at night"),
        ("loudspeaker", "scare animals away"),
    ] {
        assert!(
            stated.iter().any(|(m, p)| m == means && p == purpose),
            "{means} / {purpose} not read: {stated:?}"
        );
    }
}
