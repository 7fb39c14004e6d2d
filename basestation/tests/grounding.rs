//! MiniLM grounding in the offline planner (`models::MiniLmEmbedder`): mission terms matched to map
//! nodes by embedding similarity combined with names and descriptions, on the paper's missions
//! and on paraphrases of them that share no word with the map. Skips loudly when the model or
//! ONNX Runtime is absent; the fallback (names only, one warning) is tested either way.

mod common;

use std::collections::BTreeMap;

use basestation::offline::{
    EmbeddingSimilarity, LexicalSimilarity, OfflinePlanner, PlanningState, Similarity, ground,
};
use basestation::plan::plan_from_output;
use basestation::team::parse_team;
use basestation::validate::validate;
use semantic_map::NodeKind;

fn prior(path: &str) -> semantic_map::SemanticMap {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    semantic_map::read_prior_map_file(&root.join(path)).unwrap()
}

fn top(phrase: &str, map: &semantic_map::SemanticMap, s: &dyn Similarity) -> Option<String> {
    ground(phrase, map, s, Some(NodeKind::Object))
        .into_iter()
        .next()
        .map(|(n, _)| n)
}

#[test]
fn minilm_grounds_terms_the_names_do_not_share() {
    let Some(s) = common::minilm() else { return };
    let site = prior("maps/sim_site_prior.json");
    let park = prior("maps/triage_prior_barrel.json");
    for phrase in [
        "the big ship",
        "vessels",
        "headquarters",
        "the chemical barrel",
        "cargo box",
        "boats",
        "harbour",
        "pier",
        "the freighter",
        "the cargo ship",
        "manufacturing plant",
        "the plant",
        "the bridge",
        "construction site",
        "storage box",
        "hazardous drum",
        "the entrance gate",
        "the main office",
        "tidal",
        "wave",
        "vessels",
        "broken",
        "tell",
        "cargo",
        "people",
        "vehicles",
        "smoke",
        "workers",
    ] {
        let mut row: Vec<(String, f64)> = site
            .nodes()
            .chain(park.objects())
            .map(|n| {
                let text = format!(
                    "{} {} {}",
                    n.name.replace('_', " "),
                    n.label,
                    n.description.clone().unwrap_or_default()
                );
                (n.name.clone(), s.cosine(phrase, &text).unwrap())
            })
            .collect();
        row.sort_by(|a, b| b.1.total_cmp(&a.1));
        println!(
            "{phrase:>20}: {}",
            row.iter()
                .take(3)
                .map(|(n, c)| format!("{n} {c:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    // Names alone cannot ground these; MiniLM can.
    for (phrase, map, want) in [
        ("the big ship", &site, "ship_1"),
        ("the freighter", &site, "ship_1"),
        ("cargo box", &site, "container"),
        ("manufacturing plant", &site, "factory"),
        ("the chemical barrel", &park, "chemical_barrel_1"),
    ] {
        assert_eq!(top(phrase, map, &s).as_deref(), Some(want), "{phrase}");
    }
    for phrase in ["the freighter", "cargo box", "manufacturing plant"] {
        assert_eq!(top(phrase, &site, &LexicalSimilarity), None, "{phrase}");
    }
    // An exact name still ranks first and ties stay ties (both building sites).
    let sites = ground("site", &site, &s, Some(NodeKind::Object));
    assert_eq!(sites[0].1, sites[1].1, "{sites:?}");
    assert!(sites[..2].iter().all(|(n, _)| n.starts_with("building_")));
}

#[test]
fn a_paraphrased_mission_is_planned_on_the_right_nodes() {
    let Some(s) = common::minilm() else { return };
    let map = prior("maps/sim_site_prior.json");
    let team = parse_team("Warthog (x2)").unwrap();
    let mission =
        "A tidal wave hit the harbour. Look over the freighter and tell me what is broken.";
    let semantic = OfflinePlanner::with_similarity(Box::new(s));
    let out = semantic.plan(mission, &team, &map, &PlanningState::default());
    let tasks = out.tasks.join(" | ");
    println!("MiniLM: {tasks}\n  {}", out.grounding_explanation);
    assert!(
        tasks.contains("ugv_inspect(object_node='ship_1'"),
        "{tasks}"
    );
    let lexical = OfflinePlanner::default().plan(mission, &team, &map, &PlanningState::default());
    println!("names only: {}", lexical.tasks.join(" | "));
    assert!(!lexical.tasks.join(" ").contains("ship_1"));
}

#[test]
fn the_paper_missions_stay_valid_with_minilm() {
    let Some(s) = common::minilm() else { return };
    let planner = OfflinePlanner::with_similarity(Box::new(s));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let suite: serde_json::Value =
        serde_json::from_str(include_str!("../missions/paper_missions.json")).unwrap();
    let mut misses = Vec::new();
    for m in suite["missions"].as_array().unwrap() {
        let name = m["name"].as_str().unwrap();
        let map =
            semantic_map::read_prior_map_file(&root.join(m["prior"].as_str().unwrap())).unwrap();
        let team = parse_team(m["team"].as_str().unwrap()).unwrap();
        let out = planner.plan(
            m["mission"].as_str().unwrap(),
            &team,
            &map,
            &PlanningState::default(),
        );
        let plan = plan_from_output(&out).unwrap_or_else(|f| panic!("{name}: {f:?}"));
        let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
        assert!(feedback.is_empty(), "{name}: {feedback:?}");
        if let Some(phrase) = m["unresolved"].as_str()
            && !out.mission_answer.contains(phrase)
        {
            misses.push(format!(
                "{name}: does not say it could not ground {phrase:?}"
            ));
        }
        let tasks = plan.task_strings().join(" | ");
        println!("{name}: {tasks}\n    {}", out.grounding_explanation);
        for e in m["expect"].as_array().unwrap() {
            if !tasks.contains(e.as_str().unwrap()) {
                misses.push(format!("{name}: missing {e}"));
            }
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

#[test]
fn without_the_model_grounding_falls_back_to_names() {
    let empty = std::env::temp_dir().join(format!("no-minilm-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let err = EmbeddingSimilarity::load(&empty)
        .err()
        .expect("no model there");
    assert!(err.to_string().contains("model_int8.onnx") || err.to_string().contains("tokenizer"));
    let scorer = basestation::offline::similarity_from(&empty);
    assert!(!scorer.semantic(), "falls back to the lexical scorer");
    let map = prior("maps/sim_site_prior.json");
    assert_eq!(
        top("ship", &map, scorer.as_ref()).as_deref(),
        Some("ship_1")
    );
}
