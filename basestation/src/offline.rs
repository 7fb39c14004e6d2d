//! The offline planner: no network, no LLM. It reads the mission and team itself, grounds
//! mission terms in map nodes (names, labels, descriptions; optionally a text embedder), and
//! writes the paper's JSON output for the mission families of the paper's tables: inspect,
//! find, deliver, establish comms, block, report, map, triage and explore a coordinate. Each
//! refinement round extends the plan from outcomes and map updates.

use std::collections::BTreeSet;

use behaviors::{BehaviorCall, Capability, Platform, RobotSelector};
use semantic_map::{NodeKind, SemanticMap};

use crate::plan::PlannerOutput;
use crate::team::TeamMember;
use crate::validate::candidates;

/// Scores how well a mission phrase matches a text (1 = same meaning); an embedding model
/// (MiniLM) plugs in here, the built-in scorer is lexical.
pub trait Similarity {
    /// Similarity of `a` and `b` in [0, 1].
    fn similarity(&self, a: &str, b: &str) -> f64;

    /// `true` when the scorer understands meaning beyond shared words (embeddings): the
    /// planner then also grounds mission nouns outside its entity list.
    fn semantic(&self) -> bool {
        false
    }
}

/// Token overlap with light stemming and synonyms: the built-in, dependency-free scorer.
pub struct LexicalSimilarity;

/// MiniLM sentence embeddings combined with the lexical scorer: the score of a
/// phrase and a node text is the larger of the lexical overlap and the embeddings' cosine
/// similarity mapped from [`EmbeddingSimilarity::COS_FLOOR`, `COS_FULL`] onto [0, 0.95]
/// (a lexical match of 1.0 always ranks first, so name ties stay ties). Embeddings are cached
/// per text; an embedder error falls back to the lexical score (warned once).
pub struct EmbeddingSimilarity {
    embedder: std::sync::Mutex<Box<dyn models::TextEmbedder + Send>>,
    cache: std::sync::Mutex<std::collections::HashMap<String, Vec<f32>>>,
    warned: std::sync::atomic::AtomicBool,
}

impl EmbeddingSimilarity {
    /// Cosine similarity at and below which a pair scores 0 (MiniLM's cosines of short
    /// unrelated texts are 0.1–0.35).
    pub const COS_FLOOR: f64 = 0.30;
    /// Cosine similarity at and above which a pair scores the maximum, 0.95.
    pub const COS_FULL: f64 = 0.65;

    /// A scorer over `embedder`.
    pub fn new(embedder: Box<dyn models::TextEmbedder + Send>) -> Self {
        EmbeddingSimilarity {
            embedder: std::sync::Mutex::new(embedder),
            cache: Default::default(),
            warned: Default::default(),
        }
    }

    /// Loads MiniLM from `dir` (`model_int8.onnx`, `tokenizer.json`), one inference thread.
    pub fn load(dir: &std::path::Path) -> Result<Self, models::ModelError> {
        let opts = models::SessionOptions {
            intra_threads: Some(1),
        };
        let embedder = models::MiniLmEmbedder::from_dir(dir, &opts)?;
        Ok(Self::new(Box::new(embedder)))
    }

    fn vectors(&self, texts: &[&str]) -> Option<Vec<Vec<f32>>> {
        let mut cache = self.cache.lock().ok()?;
        let missing: Vec<&str> = texts
            .iter()
            .copied()
            .filter(|t| !cache.contains_key(*t))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        if !missing.is_empty() {
            let result = self.embedder.lock().ok()?.embed(&missing);
            match result {
                Ok(vs) => {
                    for (t, v) in missing.iter().zip(vs) {
                        cache.insert(t.to_string(), v);
                    }
                }
                Err(e) => {
                    if !self.warned.swap(true, std::sync::atomic::Ordering::Relaxed) {
                        eprintln!(
                            "warning: MiniLM embedding failed ({e}); grounding by names only"
                        );
                    }
                    return None;
                }
            }
        }
        texts.iter().map(|t| cache.get(*t).cloned()).collect()
    }

    /// The embeddings' cosine similarity of `a` and `b` (None when the embedder failed).
    pub fn cosine(&self, a: &str, b: &str) -> Option<f64> {
        let v = self.vectors(&[a, b])?;
        Some(f64::from(models::embed::cosine(&v[0], &v[1])))
    }

    fn calibrated(cos: f64) -> f64 {
        ((cos - Self::COS_FLOOR) / (Self::COS_FULL - Self::COS_FLOOR)).clamp(0.0, 1.0) * 0.95
    }
}

impl Similarity for EmbeddingSimilarity {
    fn similarity(&self, a: &str, b: &str) -> f64 {
        let lexical = LexicalSimilarity.similarity(a, b);
        match self.cosine(a, b) {
            Some(cos) => lexical.max(Self::calibrated(cos)),
            None => lexical,
        }
    }

    fn semantic(&self) -> bool {
        true
    }
}

/// The grounding scorer of the suite's offline planner: MiniLM from `dir` (the binary
/// resolves it) combined with names and descriptions, or names and descriptions only when
/// the model or ONNX Runtime cannot be loaded (one warning per process on stderr).
pub fn similarity_from(dir: &std::path::Path) -> Box<dyn Similarity + Send + Sync> {
    static WARNED: std::sync::Once = std::sync::Once::new();
    match EmbeddingSimilarity::load(dir) {
        Ok(s) => Box::new(s),
        Err(e) => {
            WARNED.call_once(|| {
                eprintln!(
                    "warning: MiniLM text embeddings unavailable ({e}); the offline planner grounds mission terms by names and descriptions only"
                )
            });
            Box::new(LexicalSimilarity)
        }
    }
}

const SYNONYMS: [(&str, &str); 16] = [
    ("people", "person"),
    ("persons", "person"),
    ("human", "person"),
    ("intruder", "person"),
    ("victim", "person"),
    ("automobile", "car"),
    ("vehicle", "car"),
    ("vehicles", "car"),
    ("cars", "car"),
    ("ship", "ship"),
    ("ships", "ship"),
    ("boat", "ship"),
    ("headquarters", "hq"),
    ("drum", "barrel"),
    ("comms", "radio"),
    ("communication", "radio"),
];

fn stem(word: &str) -> String {
    let w = word.to_lowercase();
    if let Some((_, to)) = SYNONYMS.iter().find(|(from, _)| *from == w) {
        return to.to_string();
    }
    let w = w
        .strip_suffix("es")
        .filter(|s| s.ends_with('s') || s.ends_with("ch"))
        .unwrap_or(&w);
    let w = w.strip_suffix('s').filter(|s| s.len() > 2).unwrap_or(w);
    w.to_string()
}

fn words(text: &str) -> BTreeSet<String> {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty() && !STOP.contains(&w.to_lowercase().as_str()))
        .map(stem)
        .collect()
}

const STOP: [&str; 24] = [
    "the", "a", "an", "of", "at", "to", "and", "or", "in", "on", "near", "around", "from", "uav",
    "is", "are", "there", "for", "with", "go", "report", "any", "some", "that",
];

impl Similarity for LexicalSimilarity {
    fn similarity(&self, a: &str, b: &str) -> f64 {
        let (wa, wb) = (words(a), words(b));
        if wa.is_empty() || wb.is_empty() {
            return 0.0;
        }
        let shared = wa.intersection(&wb).count() as f64;
        shared / wa.len().min(wb.len()) as f64
    }
}

/// What the planner knows between rounds.
#[derive(Debug, Clone, Default)]
pub struct PlanningState {
    /// Call strings already planned (executed or running), cumulative.
    pub planned: Vec<String>,
    /// Outcome lines of finished subtasks.
    pub outcomes: Vec<String>,
    /// Answers gathered (VLM answers, descriptions).
    pub answers: Vec<String>,
    /// Refinement round (0 = first plan).
    pub round: usize,
    /// Call strings of subtasks that failed.
    pub failed: Vec<String>,
    /// Subtasks still pending or running: the mission is not complete while there are any.
    pub running: usize,
    /// Robots presumed failed (their subtask failed for silence and they have not been heard
    /// from since): no new work is planned for them, and failed work is retried elsewhere.
    pub unavailable: Vec<String>,
}

/// `true` for a region of rough terrain (described so, or named `terrain…` as in the
/// paper's prior map): only robots with [`Capability::RoughTerrain`] get there.
fn rough_region(map: &SemanticMap, name: &str) -> bool {
    map.node(name).is_some_and(|n| {
        n.kind == NodeKind::Region
            && (n.description.as_deref().unwrap_or("").contains("rough")
                || n.name.contains("terrain"))
    })
}

/// Entity words the mission families care about.
const ENTITIES: [&str; 18] = [
    "barrel",
    "chemical",
    "spill",
    "person",
    "ambulance",
    "car",
    "ship",
    "dock",
    "factory",
    "office",
    "hq",
    "gate",
    "container",
    "overpass",
    "site",
    "package",
    "intruder",
    "traffic",
];

fn mentions(mission: &str, word: &str) -> bool {
    words(mission).contains(&stem(word))
}

/// The mission's (x, y) coordinates, e.g. "around (45, 100)".
pub fn coordinates(mission: &str) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut rest = mission;
    while let Some(open) = rest.find('(') {
        let Some(close) = rest[open..].find(')') else {
            break;
        };
        let inner = &rest[open + 1..open + close];
        let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
        if parts.len() == 2
            && let (Ok(x), Ok(y)) = (parts[0].parse::<f64>(), parts[1].parse::<f64>())
        {
            out.push((x, y));
        }
        rest = &rest[open + close..];
    }
    out
}

/// Nodes matching a phrase, best first, with scores (≥ 0.5).
pub fn ground(
    phrase: &str,
    map: &SemanticMap,
    scorer: &dyn Similarity,
    kind: Option<NodeKind>,
) -> Vec<(String, f64)> {
    let mut scored: Vec<(String, f64)> = map
        .nodes()
        .filter(|n| kind.is_none_or(|k| n.kind == k))
        .map(|n| {
            let text = format!(
                "{} {} {}",
                n.name.replace('_', " "),
                n.label,
                n.description.clone().unwrap_or_default()
            );
            (n.name.clone(), scorer.similarity(phrase, &text))
        })
        .filter(|(_, s)| *s >= 0.5)
        .collect();
    scored.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    scored
}

/// "terrain 1" in a mission → node `terrain_1` when it exists.
fn named_nodes(mission: &str, map: &SemanticMap) -> Vec<String> {
    let tokens: Vec<String> = mission
        .split(|c: char| !c.is_alphanumeric() && c != '_')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect();
    let mut out = Vec::new();
    for (i, t) in tokens.iter().enumerate() {
        if map.contains(t) && !out.contains(t) {
            out.push(t.clone());
        }
        if let Some(n) = tokens.get(i + 1).filter(|n| n.parse::<u32>().is_ok()) {
            let name = format!("{t}_{n}");
            if map.contains(&name) && !out.contains(&name) {
                out.push(name);
            }
        }
    }
    out
}

fn selector_for(member: &TeamMember, team: &[TeamMember]) -> RobotSelector {
    let same_platform = team
        .iter()
        .filter(|m| m.robot.platform == member.robot.platform)
        .count();
    if same_platform == 1 {
        RobotSelector::Platform(member.robot.platform)
    } else {
        RobotSelector::Robot(member.robot.name.clone())
    }
}

/// A "central northern" region: among regions in the north third of the map that lie in its
/// middle third east–west, the northernmost (else the one closest to the centre line).
fn central_north(map: &SemanticMap) -> Option<String> {
    let regions: Vec<&semantic_map::Node> = map.regions().collect();
    if regions.is_empty() {
        return None;
    }
    let (min_y, max_y) = regions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), n| {
            (lo.min(n.position.y), hi.max(n.position.y))
        });
    let mid_x = regions.iter().map(|n| n.position.x).sum::<f64>() / regions.len() as f64;
    let cut = max_y - (max_y - min_y) / 3.0;
    let (min_x, max_x) = regions
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), n| {
            (lo.min(n.position.x), hi.max(n.position.x))
        });
    let band = (max_x - min_x) / 3.0;
    let north: Vec<&&semantic_map::Node> = regions.iter().filter(|n| n.position.y >= cut).collect();
    north
        .iter()
        .filter(|n| (n.position.x - mid_x).abs() <= band)
        .max_by(|a, b| a.position.y.total_cmp(&b.position.y))
        .or_else(|| {
            north.iter().min_by(|a, b| {
                (a.position.x - mid_x)
                    .abs()
                    .total_cmp(&(b.position.x - mid_x).abs())
            })
        })
        .map(|n| n.name.clone())
}

/// The offline planner.
pub struct OfflinePlanner {
    scorer: Box<dyn Similarity + Send + Sync>,
}

impl Default for OfflinePlanner {
    fn default() -> Self {
        OfflinePlanner {
            scorer: Box::new(LexicalSimilarity),
        }
    }
}

impl OfflinePlanner {
    /// A planner grounding with `scorer` (e.g. MiniLM embeddings).
    pub fn with_similarity(scorer: Box<dyn Similarity + Send + Sync>) -> Self {
        OfflinePlanner { scorer }
    }

    /// The grounding scorer (the prompt builder grounds mission terms with the same one).
    pub fn similarity(&self) -> &(dyn Similarity + Send + Sync) {
        self.scorer.as_ref()
    }
    /// One planning round in the paper's output format. The first round grounds the
    /// mission (comms, coordinates, named places, entities, deliveries, destinations,
    /// blocks); every round retries failed work; later rounds refine from what was found;
    /// a first round that finds nothing the mission names spreads the robots out.
    pub fn plan(
        &self,
        mission: &str,
        team: &[TeamMember],
        map: &SemanticMap,
        state: &PlanningState,
    ) -> PlannerOutput {
        let cx = RoundInput::new(mission, team, map, state, self.scorer.as_ref());
        let mut d = Draft::default();
        // Rounds after the first only refine; the first round's grounding is not recomputed
        // on a changed map, so enabling tasks are never planned twice.
        if state.round == 0 {
            comms_first(&cx, &mut d);
            coordinates_to_explore(&cx, &mut d);
            // In a comms-only mission ("help reestablish comms") the places are the relay's
            // endpoints, not things to look at.
            let comms_only =
                d.enabling.is_some() && !LOOK_WORDS.iter().any(|w| cx.lower.contains(w));
            named_places(&cx, &mut d, comms_only);
            grounded_entities(&cx, &mut d, comms_only);
            grounded_by_meaning(&cx, &mut d, comms_only);
            deliver_to_found(&cx, &mut d);
            destinations(&cx, &mut d);
            block_road(&cx, &mut d);
        }
        retry_failed(&cx, &mut d);
        if state.round > 0 {
            deliver_found(&cx, &mut d);
            refine(&cx, &mut d);
        }
        spread_out(&cx, &mut d);
        package_pickup(&cx, &mut d);
        start_fallback(&cx, &mut d);
        speaker_at_gate(&cx, &mut d);
        output(&cx, d)
    }
}

/// What one planning round reads: the mission, the team, the map and the state between
/// rounds, with what every step derives from them.
struct RoundInput<'a> {
    mission: &'a str,
    /// The mission, lower case.
    lower: String,
    team: &'a [TeamMember],
    map: &'a SemanticMap,
    state: &'a PlanningState,
    scorer: &'a dyn Similarity,
    ugvs: Vec<&'a TeamMember>,
    uav: Option<&'a TeamMember>,
    /// The robots not presumed failed: new work goes only to them.
    responsive: Vec<TeamMember>,
    /// The mission without the places it names only as where to report or what to block
    /// (destinations, not things to inspect).
    looked_at: String,
}

impl<'a> RoundInput<'a> {
    fn new(
        mission: &'a str,
        team: &'a [TeamMember],
        map: &'a SemanticMap,
        state: &'a PlanningState,
        scorer: &'a dyn Similarity,
    ) -> Self {
        let lower = mission.to_lowercase();
        RoundInput {
            mission,
            looked_at: without_destinations(&lower),
            lower,
            team,
            map,
            state,
            scorer,
            ugvs: team
                .iter()
                .filter(|m| m.robot.platform.is_ground())
                .collect(),
            uav: team.iter().find(|m| m.robot.platform == Platform::Uav),
            responsive: team
                .iter()
                .filter(|m| !state.unavailable.contains(&m.robot.name))
                .cloned()
                .collect(),
        }
    }

    /// Whether some responsive robot can run `call` (by capability; the robots' locations
    /// are not known to the planner).
    fn feasible(&self, call: &BehaviorCall) -> bool {
        !candidates(call, &self.responsive, &Default::default(), self.map)
            .0
            .is_empty()
    }
}

/// The round's plan as it is drafted.
#[derive(Default)]
struct Draft {
    tasks: Vec<BehaviorCall>,
    /// (prior, dependent) indices into `tasks`.
    deps: Vec<(usize, usize)>,
    /// How mission terms were grounded, in words.
    grounding: Vec<String>,
    /// The enabling task (comms) that the inspections wait for.
    enabling: Option<usize>,
    /// Objects the mission's entities were grounded in.
    entity_objects: Vec<String>,
    /// Failed subtasks that no responsive robot can take over (listed in the answer).
    not_reassigned: Vec<String>,
}

/// Adds `call` unless the plan has it, or has the same behavior on the same target (a
/// later, less specific duplicate is dropped); returns its index.
fn push(tasks: &mut Vec<BehaviorCall>, call: BehaviorCall) -> usize {
    if let Some(i) = tasks.iter().position(|t| {
        *t == call
            || t.name() == call.name()
                && t.target_node().is_some()
                && t.target_node() == call.target_node()
    }) {
        return i;
    }
    tasks.push(call);
    tasks.len() - 1
}

/// Refinement for "find … and deliver": once an object the mission is about is in the map
/// (discovered by a look-around, or named in an inspection's answer — "an ambulance is
/// parked at the site gate"), the robot with the package goes to the region that sees it,
/// after its inspection when that is planned in the same round.
fn deliver_found(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        mission,
        lower,
        team,
        map,
        state,
        scorer,
        ..
    } = cx;
    let Draft {
        tasks,
        deps,
        grounding,
        ..
    } = d;
    if !["deliver", "containment", "care package"]
        .iter()
        .any(|w| lower.contains(w))
    {
        return;
    }
    let Some(carrier) = team
        .iter()
        .find(|m| !m.carries.is_empty() || m.robot.has(&Capability::Payload))
    else {
        return;
    };
    let wanted: Vec<&str> = ENTITIES
        .iter()
        .copied()
        .filter(|e| mentions(mission, e) && !["package", "site", "chemical"].contains(e))
        .collect();
    // An object whose own label is what the mission is after…
    let by_label = map.objects().find(|o| {
        wanted.iter().any(|e| {
            scorer.similarity(e, &format!("{} {}", o.label, o.name.replace('_', " "))) >= 0.5
        })
    });
    // …or an inspected object whose answer names it.
    let by_answer = || {
        state.answers.iter().find_map(|a| {
            let (call, answer) = a.split_once(": ")?;
            let call = BehaviorCall::parse(call).ok()?;
            let object = call.target_node()?.to_string();
            let answer = words(answer);
            wanted
                .iter()
                .any(|e| answer.contains(&stem(e)))
                .then_some(object)
        })
    };
    let Some(object) = by_label.map(|o| o.name.clone()).or_else(by_answer) else {
        return;
    };
    let Some(region) = map
        .regions_seeing(&object)
        .ok()
        .and_then(|r| r.first().map(|n| n.name.clone()))
    else {
        return;
    };
    let call = BehaviorCall::UgvNavigate {
        region_node: region.clone(),
        ugv_type: selector_for(carrier, team),
    };
    if state.planned.contains(&call.to_string()) {
        return;
    }
    let inspect = BehaviorCall::UgvInspect {
        object_node: object.clone(),
        query: inspection_query(mission),
        ugv_type: RobotSelector::Any,
    };
    let inspected = state
        .answers
        .iter()
        .any(|a| a.contains(&format!("'{object}'")));
    let i = if inspected || state.planned.contains(&inspect.to_string()) {
        None
    } else {
        tasks.push(inspect);
        Some(tasks.len() - 1)
    };
    tasks.push(call);
    if let Some(i) = i {
        deps.push((i, tasks.len() - 1));
    }
    grounding.push(format!(
        "deliver: {object} is what the mission is after; {} carries the package to {region}",
        carrier.robot.name
    ));
}

/// Comms first: the radio robot to a central (northern) location.
fn comms_first(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        mission,
        lower,
        team,
        map,
        scorer,
        ugvs,
        ..
    } = cx;
    let Draft {
        tasks,
        grounding,
        enabling,
        ..
    } = d;
    let comms = ["comms", "communication", "radio"]
        .iter()
        .any(|w| lower.contains(w));
    if comms {
        // The radio robot with the longest stated range ("can communicate farther").
        let radio = team
            .iter()
            .filter(|m| m.robot.has(&Capability::Radio))
            .fold(None::<&TeamMember>, |best, m| match best {
                Some(b) if b.radio_range_m.unwrap_or(0.0) >= m.radio_range_m.unwrap_or(0.0) => {
                    Some(b)
                }
                _ => Some(m),
            })
            .or(ugvs.first().copied());
        // "between the factory and HQ": the region nearest the places' centroid;
        // otherwise a central northern region (the paper's triage wording).
        let places: Vec<semantic_map::Position> = ENTITIES
            .iter()
            .filter(|e| mentions(mission, e))
            .filter_map(|e| {
                ground(e, map, *scorer, Some(NodeKind::Object))
                    .into_iter()
                    .next()
            })
            .filter_map(|(n, _)| map.node(&n).map(|n| n.position))
            .collect();
        let target = if places.len() >= 2 {
            let (x, y) = places
                .iter()
                .fold((0.0, 0.0), |(x, y), p| (x + p.x, y + p.y));
            let n = places.len() as f64;
            map.nearest_region(x / n, y / n)
                .map(|(r, _)| r.name.clone())
        } else {
            central_north(map)
        };
        if let (Some(radio), Some(target)) = (radio, target) {
            grounding.push(format!(
                "comms: {} (radio) relays from {target}",
                radio.robot.name
            ));
            let call = BehaviorCall::UgvNavigate {
                region_node: target,
                ugv_type: selector_for(radio, team),
            };
            if cx.feasible(&call) {
                *enabling = Some(push(tasks, call));
            }
        }
    }
}

/// Coordinates: the UAV maps far coordinates; ground robots explore near ones.
fn coordinates_to_explore(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        mission, map, uav, ..
    } = cx;
    let Draft {
        tasks, grounding, ..
    } = d;
    for (x, y) in coordinates(mission) {
        let near = map
            .nearest_region(x, y)
            .filter(|(_, d)| *d <= 10.0)
            .map(|(n, _)| n.name.clone());
        match (near, uav) {
            (Some(region), _) => {
                grounding.push(format!("({x}, {y}) is within 10 m of {region}"));
                push(
                    tasks,
                    BehaviorCall::UgvMapRegion {
                        region_node: region,
                        ugv_type: RobotSelector::Any,
                    },
                );
            }
            (None, Some(_)) => {
                grounding.push(format!(
                    "({x}, {y}) is far from every node: the UAV maps it"
                ));
                push(tasks, BehaviorCall::UavExploreTo { x, y });
            }
            (None, None) => {
                push(
                    tasks,
                    BehaviorCall::UgvExploreToCoord {
                        x,
                        y,
                        ugv_type: RobotSelector::Any,
                    },
                );
            }
        }
    }
}

/// Named regions ("terrain 1"): map them, rough terrain with a rugged robot.
/// In a comms-only mission ("help reestablish comms") the places are the relay's
/// endpoints, not things to look at.
fn named_places(cx: &RoundInput, d: &mut Draft, comms_only: bool) {
    let RoundInput {
        mission,
        team,
        map,
        looked_at,
        ..
    } = cx;
    let Draft {
        tasks, grounding, ..
    } = d;
    for region in named_nodes(looked_at, map)
        .into_iter()
        .filter(|_| !comms_only)
    {
        let Some(node) = map.node(&region) else {
            continue;
        };
        let rough = node.description.as_deref().unwrap_or("").contains("rough")
            || region.contains("terrain");
        let rugged = |m: &&TeamMember| m.robot.has(&Capability::RoughTerrain);
        let robot = if rough {
            team.iter()
                .filter(rugged)
                .find(|m| m.robot.platform == Platform::Husky)
                .or_else(|| team.iter().find(rugged))
        } else {
            None
        };
        grounding.push(format!(
            "\"{region}\" is named in the mission{}",
            if rough { " and is rough terrain" } else { "" }
        ));
        let call = if node.kind == NodeKind::Object {
            BehaviorCall::UgvInspect {
                object_node: region.clone(),
                query: inspection_query(mission),
                ugv_type: RobotSelector::Any,
            }
        } else {
            BehaviorCall::UgvMapRegion {
                region_node: region.clone(),
                ugv_type: robot
                    .map(|m| selector_for(m, team))
                    .unwrap_or(RobotSelector::Any),
            }
        };
        if cx.feasible(&call) {
            push(tasks, call);
        }
    }
}

/// Entities of the mission grounded in map nodes: inspect objects, map regions.
fn grounded_entities(cx: &RoundInput, d: &mut Draft, comms_only: bool) {
    let RoundInput {
        mission,
        map,
        scorer,
        looked_at,
        ..
    } = cx;
    let Draft {
        tasks,
        deps,
        grounding,
        enabling,
        entity_objects,
        ..
    } = d;
    for entity in ENTITIES
        .iter()
        .filter(|e| mentions(looked_at, e) && !comms_only)
    {
        let matches = ground(entity, map, *scorer, None);
        let best = matches
            .first()
            .map(|(n, s)| (map.node(n).map(|n| n.kind), *s));
        let ties = matches.into_iter().filter(|(n, s)| {
            best.is_some_and(|(kind, top)| {
                (*s - top).abs() < 1e-9 && map.node(n).map(|n| n.kind) == kind
            })
        });
        for (name, score) in ties.take(3) {
            let node = map.node(&name).expect("grounded nodes exist");
            grounding.push(format!("\"{entity}\" → {name} (score {score:.2})"));
            let call = match node.kind {
                NodeKind::Object => {
                    entity_objects.push(name.clone());
                    BehaviorCall::UgvInspect {
                        object_node: name,
                        query: inspection_query(mission),
                        ugv_type: RobotSelector::Any,
                    }
                }
                NodeKind::Region => BehaviorCall::UgvMapRegion {
                    region_node: name,
                    ugv_type: RobotSelector::Any,
                },
            };
            if cx.feasible(&call) {
                let i = push(tasks, call);
                if let Some(e) = *enabling
                    && e != i
                {
                    deps.push((e, i));
                }
            }
        }
    }
}

/// With embeddings: mission nouns outside the entity list ("the vessels", "the
/// harbour") grounded in objects by meaning.
fn grounded_by_meaning(cx: &RoundInput, d: &mut Draft, comms_only: bool) {
    let RoundInput {
        mission,
        map,
        scorer,
        looked_at,
        ..
    } = cx;
    let Draft {
        tasks,
        deps,
        grounding,
        enabling,
        entity_objects,
        ..
    } = d;
    if scorer.semantic() && !comms_only && entity_objects.is_empty() {
        for term in semantic_terms(looked_at) {
            let Some((name, score)) = ground(&term, map, *scorer, Some(NodeKind::Object))
                .into_iter()
                .next()
                .filter(|(_, s)| *s >= SEMANTIC_MIN)
            else {
                continue;
            };
            if entity_objects.contains(&name) {
                continue;
            }
            grounding.push(format!(
                "\"{term}\" → {name} (by meaning, score {score:.2})"
            ));
            let call = BehaviorCall::UgvInspect {
                object_node: name.clone(),
                query: inspection_query(mission),
                ugv_type: RobotSelector::Any,
            };
            if cx.feasible(&call) {
                entity_objects.push(name);
                let i = push(tasks, call);
                if let Some(e) = *enabling
                    && e != i
                {
                    deps.push((e, i));
                }
            }
        }
    }
}

/// Deliver: the payload robot goes to the found object's region after it is found.
/// A containment device in the team goes to a chemical spill unasked.
fn deliver_to_found(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower, team, map, ..
    } = cx;
    let Draft {
        tasks,
        deps,
        grounding,
        entity_objects,
        ..
    } = d;
    let containment = team
        .iter()
        .any(|m| m.carries.iter().any(|c| c.contains("containment")))
        && (lower.contains("spill") || lower.contains("chemical"));
    if (["deliver", "package", "containment"]
        .iter()
        .any(|w| lower.contains(w))
        || containment)
        && let Some(carrier) = team
            .iter()
            .find(|m| !m.carries.is_empty() || m.robot.has(&Capability::Payload))
        && let Some(object) = entity_objects.first()
        && !(lower.contains("one of the") && entity_objects.len() > 1)
        && let Ok(regions) = map.regions_seeing(object)
        && let Some(region) = regions.first()
    {
        let call = BehaviorCall::UgvNavigate {
            region_node: region.name.clone(),
            ugv_type: selector_for(carrier, team),
        };
        let inspect = tasks
            .iter()
            .position(|t| t.target_node() == Some(object.as_str()));
        let i = push(tasks, call);
        if let Some(p) = inspect
            && p != i
        {
            deps.push((p, i));
        }
        grounding.push(format!(
            "deliver: {} carries the package",
            carrier.robot.name
        ));
    }
}

/// "report the situation to HQ" / "at the office": a robot goes to that place;
/// "block the front of the factory": a robot to the region in front of it.
fn destinations(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower, map, scorer, ..
    } = cx;
    let Draft {
        tasks, grounding, ..
    } = d;
    for (marker, phrase_len) in [
        ("report the situation to ", 3),
        ("report the situation at ", 3),
        ("report to ", 3),
        ("front of the ", 2),
    ] {
        let Some(at) = lower.find(marker) else {
            continue;
        };
        let phrase: String = lower[at + marker.len()..]
            .split(['.', ','])
            .next()
            .unwrap_or("")
            .split(" and ")
            .next()
            .unwrap_or("")
            .split_whitespace()
            .filter(|w| !["the", "and", "for", "safety"].contains(w))
            .take(phrase_len)
            .collect::<Vec<_>>()
            .join(" ");
        let query = if marker.starts_with("front") {
            format!("front {phrase}")
        } else {
            phrase.clone()
        };
        let region = ground(&query, map, *scorer, Some(NodeKind::Region))
            .into_iter()
            .next()
            .map(|(n, _)| n)
            .or_else(|| {
                let object = ground(&phrase, map, *scorer, Some(NodeKind::Object))
                    .into_iter()
                    .next()?
                    .0;
                map.regions_seeing(&object)
                    .ok()?
                    .first()
                    .map(|n| n.name.clone())
            });
        if let Some(region) = region {
            grounding.push(format!("\"{}{phrase}\" → {region}", marker.trim_start()));
            push(
                tasks,
                BehaviorCall::UgvNavigate {
                    region_node: region,
                    ugv_type: RobotSelector::Any,
                },
            );
        }
    }
}

/// Block: a robot to the grounded gate/road region.
/// ("Block the front of the factory" is a destination, see [`destinations`]; "blockade" is no block.)
fn block_road(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower, map, scorer, ..
    } = cx;
    let Draft { tasks, .. } = d;
    if (words(lower).contains("block") || lower.contains("oncoming traffic"))
        && !lower.contains("block the front of")
    {
        let target = ground("gate", map, *scorer, Some(NodeKind::Region))
            .into_iter()
            .chain(ground("road", map, *scorer, Some(NodeKind::Region)))
            .next();
        if let Some((region, _)) = target {
            push(
                tasks,
                BehaviorCall::UgvNavigate {
                    region_node: region,
                    ugv_type: RobotSelector::Any,
                },
            );
        }
    }
}

/// Failed subtasks are retried once on another variant: a navigation (its path on
/// the graph blocked) as an exploration to the same region by the same robot, which
/// finds its own way around; the others, when they named a robot, with any capable
/// robot. Work in rough terrain keeps needing a rugged robot: it goes to a rugged
/// robot that is still responsive (another one than the failed subtask named, when
/// there is one). Presumed-failed robots get nothing; a failed subtask no
/// responsive robot can take is reported as not reassigned.
fn retry_failed(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        team,
        map,
        state,
        responsive,
        ..
    } = cx;
    let Draft {
        tasks,
        grounding,
        not_reassigned,
        ..
    } = d;
    for failed in &state.failed {
        let Ok(call) = BehaviorCall::parse(failed) else {
            continue;
        };
        let rough = match &call {
            BehaviorCall::UgvNavigate { region_node, .. }
            | BehaviorCall::UgvMapRegion { region_node, .. }
            | BehaviorCall::UgvExploreToNode { region_node, .. } => rough_region(map, region_node),
            _ => false,
        };
        let original = call.selector();
        let mut retry = match call {
            BehaviorCall::UgvNavigate {
                region_node,
                ugv_type,
            } => Some(BehaviorCall::UgvExploreToNode {
                region_node,
                ugv_type,
            }),
            BehaviorCall::UgvMapRegion {
                region_node,
                ugv_type,
            } if ugv_type != RobotSelector::Any || rough => Some(BehaviorCall::UgvMapRegion {
                region_node,
                ugv_type: RobotSelector::Any,
            }),
            BehaviorCall::UgvInspect {
                object_node,
                query,
                ugv_type,
            } if ugv_type != RobotSelector::Any => Some(BehaviorCall::UgvInspect {
                object_node,
                query,
                ugv_type: RobotSelector::Any,
            }),
            _ => None,
        };
        let Some(call) = retry.as_mut() else {
            continue;
        };
        let same_robot = matches!(call, BehaviorCall::UgvExploreToNode { .. });
        let admitted = |m: &TeamMember| original != RobotSelector::Any && original.admits(&m.robot);
        if rough {
            let rugged: Vec<&TeamMember> = responsive
                .iter()
                .filter(|m| m.robot.has(&Capability::RoughTerrain))
                .collect();
            // An exploration stays with its robot; other work prefers another robot.
            let pick = rugged
                .iter()
                .find(|m| admitted(m) == same_robot)
                .or(rugged.first());
            match pick {
                Some(m) => {
                    if let Some(s) = task_selector(call) {
                        *s = selector_for(m, team);
                    }
                }
                None => {
                    let silent: Vec<&str> = team
                        .iter()
                        .filter(|m| {
                            m.robot.has(&Capability::RoughTerrain)
                                && state.unavailable.contains(&m.robot.name)
                        })
                        .map(|m| m.robot.name.as_str())
                        .collect();
                    not_reassigned.push(format!(
                        "`{failed}`: no responsive robot can traverse the rough terrain of {}{}",
                        call.target_node().unwrap_or("its target"),
                        if silent.is_empty() {
                            String::new()
                        } else {
                            format!(" ({} presumed failed)", silent.join(", "))
                        }
                    ));
                    continue;
                }
            }
        } else if let Some(s) = task_selector(call)
            && !responsive.iter().any(|m| s.admits(&m.robot))
        {
            // The named robot is presumed failed: any capable robot explores instead.
            *s = RobotSelector::Any;
        }
        let text = call.to_string();
        if &text != failed && state.failed.contains(&text) {
            // Its retry was planned before and failed too.
            not_reassigned.push(format!("`{failed}`: its retry `{text}` failed as well"));
        } else if cx.feasible(call) {
            grounding.push(format!("retrying `{failed}` as `{call}`"));
            push(tasks, call.clone());
        } else {
            not_reassigned.push(format!("`{failed}`: no responsive robot can run it"));
        }
    }
}

/// Refinement: objects discovered since (not in the plan yet) that the mission is
/// about get inspected; UAV regions get explored by the named robot ("Use the Spot…").
fn refine(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        mission,
        lower,
        map,
        scorer,
        looked_at,
        ..
    } = cx;
    let Draft { tasks, .. } = d;
    let relaying_only = ["comms", "communication", "radio"]
        .iter()
        .any(|w| lower.contains(w))
        && !LOOK_WORDS.iter().any(|w| lower.contains(w));
    // Only what the mission asks to look at (not its report/block destinations), and
    // only close matches: a loose semantic one ("container" ~ "dock") is no reason.
    // "Use the Spot to map UAV-discovered regions": what the UAV found is the Spot's.
    let uav_platform = Platform::ALL
        .into_iter()
        .find(|p| lower.contains(&format!("use the {p} to map uav")));
    for object in map.objects().filter(|_| !relaying_only) {
        let relevant = ENTITIES.iter().any(|e| {
            mentions(looked_at, e)
                && scorer.similarity(
                    e,
                    &format!("{} {}", object.label, object.name.replace('_', " ")),
                ) >= 0.75
        });
        if relevant
            && !map
                .regions_seeing(&object.name)
                .unwrap_or_default()
                .is_empty()
        {
            let inspect = |ugv_type: RobotSelector| BehaviorCall::UgvInspect {
                object_node: object.name.clone(),
                query: inspection_query(mission),
                ugv_type,
            };
            let call = uav_platform
                .filter(|_| object.name.contains("from_uav"))
                .map(|p| inspect(RobotSelector::Platform(p)))
                .filter(|c| cx.feasible(c))
                .unwrap_or_else(|| inspect(RobotSelector::Any));
            if cx.feasible(&call) {
                push(tasks, call);
            }
        }
    }
    if let Some(platform) = uav_platform {
        for region in map
            .regions()
            .filter(|n| n.name.contains("from_uav") || n.description.as_deref() == Some("from_uav"))
            .take(1)
        {
            let call = BehaviorCall::UgvExploreToNode {
                region_node: region.name.clone(),
                ugv_type: RobotSelector::Platform(platform),
            };
            if cx.feasible(&call) {
                push(tasks, call);
            }
        }
    }
}

/// Nothing the mission names is in the map yet: spread out and look. The UAV maps
/// the farthest region; each ground robot maps a different region, farthest-first
/// from the start (rough terrain to the rugged robot); "north" missions take the
/// northernmost regions; "traffic"/"block road" sends one robot to watch the far
/// end of the road network.
fn spread_out(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower,
        team,
        map,
        state,
        ugvs,
        uav,
        ..
    } = cx;
    let Draft {
        tasks,
        grounding,
        entity_objects,
        ..
    } = d;
    let searching = entity_objects.is_empty()
        && [
            "find",
            "map",
            "triage",
            "inspect",
            "survey",
            "explore",
            "watch",
            "package",
            "infrastructure",
            "scene",
        ]
        .iter()
        .any(|w| lower.contains(w));
    if searching && state.round == 0 {
        let north = lower.contains("north");
        let ground_tasks = tasks
            .iter()
            .filter(|t| !t.name().starts_with("uav"))
            .count();
        let uav_tasked = tasks.iter().any(|t| t.name().starts_with("uav"));
        let wanted = number_in(lower)
            .unwrap_or(ugvs.len())
            .max(1)
            .saturating_sub(ground_tasks);
        let targeted: Vec<String> = tasks
            .iter()
            .filter_map(|t| t.target_node().map(str::to_string))
            .collect();
        let regions: Vec<String> = spread_regions(
            map,
            wanted.max(ugvs.len()) + targeted.len(),
            north,
            ugvs.iter().any(|m| m.robot.has(&Capability::RoughTerrain)),
        )
        .into_iter()
        .filter(|r| !targeted.contains(r))
        .collect();
        if let Some(far) = regions.first()
            && uav.is_some()
            && !uav_tasked
            && ["map", "triage", "find", "scene", "survey", "explore"]
                .iter()
                .any(|w| lower.contains(w))
        {
            push(
                tasks,
                BehaviorCall::UavMap {
                    region_node: far.clone(),
                },
            );
        }
        let watch = lower.contains("traffic") || lower.contains("block") || lower.contains("cars");
        // "Obtain the package and watch for traffic" looks for nothing: no mapping.
        let looking = [
            "find",
            "map",
            "triage",
            "inspect",
            "survey",
            "explore",
            "infrastructure",
            "scene",
        ]
        .iter()
        .any(|w| lower.contains(w));
        let mapped = if looking { wanted.min(ugvs.len()) } else { 0 };
        for region in regions.iter().take(mapped) {
            let rough = map.node(region).is_some_and(|n| {
                n.description.as_deref().unwrap_or("").contains("rough")
                    || n.name.contains("terrain")
            });
            let rugged = if rough {
                ugvs.iter().find(|m| m.robot.has(&Capability::RoughTerrain))
            } else {
                None
            };
            let selector = match rugged {
                Some(m) => selector_for(m, team),
                None => RobotSelector::Any,
            };
            push(
                tasks,
                BehaviorCall::UgvMapRegion {
                    region_node: region.clone(),
                    ugv_type: selector,
                },
            );
        }
        if watch && let Some(end) = regions.first() {
            push(
                tasks,
                BehaviorCall::UgvNavigate {
                    region_node: end.clone(),
                    ugv_type: RobotSelector::Any,
                },
            );
        }
        grounding.push(format!(
            "nothing the mission names is in the map: spreading out over {}",
            regions.join(", ")
        ));
    }
}

fn package_pickup(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower, team, map, ..
    } = cx;
    let Draft {
        tasks,
        grounding,
        entity_objects,
        ..
    } = d;
    if lower.contains("package")
        && entity_objects.is_empty()
        && let Some(carrier) = team
            .iter()
            .find(|m| !m.carries.is_empty() || m.robot.has(&Capability::Payload))
        && let Some(start) = map.init_location()
        && (lower.contains("obtain") || lower.contains("pick"))
    {
        push(
            tasks,
            BehaviorCall::UgvNavigate {
                region_node: start.to_string(),
                ugv_type: selector_for(carrier, team),
            },
        );
        grounding.push(format!(
            "the package is picked up at the start by {}, which has the payload",
            carrier.robot.name
        ));
    }
}

fn start_fallback(cx: &RoundInput, d: &mut Draft) {
    let RoundInput { map, state, .. } = cx;
    let Draft { tasks, .. } = d;
    if tasks.is_empty()
        && state.round == 0
        && let Some(start) = map.init_location()
    {
        push(
            tasks,
            BehaviorCall::UgvMapRegion {
                region_node: start.to_string(),
                ugv_type: RobotSelector::Any,
            },
        );
    }
}

/// Intruder missions: the robot with the speaker (to sound the alarm) takes the tasks
/// at the gate.
fn speaker_at_gate(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        lower,
        team,
        map,
        scorer,
        ..
    } = cx;
    let Draft {
        tasks, grounding, ..
    } = d;
    if (lower.contains("intruder") || lower.contains("alarm"))
        && let Some(speaker) = team.iter().find(|m| m.robot.has(&Capability::Speaker))
    {
        let gate: Vec<String> = ground("gate", map, *scorer, None)
            .into_iter()
            .map(|(n, _)| n)
            .collect();
        for task in tasks.iter_mut() {
            if task
                .target_node()
                .is_some_and(|t| gate.iter().any(|g| g == t))
            {
                let selector = selector_for(speaker, team);
                if let Some(s) = task_selector(task) {
                    *s = selector;
                }
            }
        }
        if !gate.is_empty() {
            grounding.push(format!(
                "the gate tasks go to {}, which has the speaker",
                speaker.robot.name
            ));
        }
    }
}

/// The round's output in the paper's format: the tasks not planned in earlier rounds (the
/// plan is cumulative), their dependencies, and the mission answer once nothing is left.
fn output(cx: &RoundInput, d: Draft) -> PlannerOutput {
    let RoundInput { team, state, .. } = cx;
    let Draft {
        tasks,
        deps,
        grounding,
        not_reassigned,
        ..
    } = d;
    // Drop tasks already planned in earlier rounds (the plan is cumulative).
    let already: BTreeSet<&str> = state.planned.iter().map(String::as_str).collect();
    let strings: Vec<String> = tasks.iter().map(|t| t.to_string()).collect();
    let fresh: Vec<usize> = (0..tasks.len())
        .filter(|&i| !already.contains(strings[i].as_str()))
        .collect();
    let finished = state.round > 0 && fresh.is_empty() && state.running == 0;
    let mission_answer = if finished {
        final_answer(state, &not_reassigned)
    } else {
        String::new()
    };
    let dependency_graph = deps
        .iter()
        .filter(|(a, b)| fresh.contains(a) && fresh.contains(b))
        .map(|(a, b)| vec![strings[*a].clone(), strings[*b].clone()])
        .collect();
    PlannerOutput {
        conceptual_checklist: vec![
            "Ground mission terms in graph nodes".into(),
            "Schedule enabling tasks (comms) first".into(),
            "Send the UAV to far coordinates, ground robots to nearby regions".into(),
            "Match robots to capabilities (terrain, payload, radio, camera)".into(),
            "Refine from outcomes; answer when done".into(),
        ],
        robot_team: team
            .iter()
            .map(|m| format!("{} ({})", m.robot.name, m.robot.platform))
            .collect::<Vec<_>>()
            .join(", "),
        reasoning: format!("offline planner, round {}", state.round),
        relevant_regions: tasks
            .iter()
            .filter_map(|t| t.target_node().map(str::to_string))
            .collect(),
        grounding_explanation: grounding.join("; "),
        tasking_explaination: "robots chosen by stated capability; the rest by assignment cost"
            .into(),
        relevant_graph: serde_json::Value::String(String::new()),
        mission_answer,
        tasks: fresh.iter().map(|&i| strings[i].clone()).collect(),
        dependency_reasoning: "comms before dependent work; find before deliver".into(),
        dependency_graph,
        is_extended: state.round > 0,
    }
}

/// The mission answer once nothing is left to do: the answers gathered (or that there are
/// none), the outcomes, and the failed work no responsive robot could take over.
fn final_answer(state: &PlanningState, not_reassigned: &[String]) -> String {
    let mut answer = if state.answers.is_empty() {
        if not_reassigned.is_empty() {
            "Mission complete; no further findings.".to_string()
        } else {
            "Mission ended without findings.".to_string()
        }
    } else {
        state.answers.join(" ")
    };
    if !state.outcomes.is_empty() {
        answer.push_str(&format!(" Outcomes: {}", state.outcomes.join("; ")));
    }
    if !not_reassigned.is_empty() {
        answer.push_str(&format!(
            " Not done (cannot be reassigned): {}.",
            not_reassigned.join("; ")
        ));
    }
    answer
}

/// Least score for grounding a mission noun outside the entity list by meaning alone.
const SEMANTIC_MIN: f64 = 0.6;

/// Words that are never things to look for (verbs, generic nouns of the paper's missions).
const NOT_TERMS: &[&str] = &[
    "report",
    "reports",
    "reported",
    "survey",
    "check",
    "inspect",
    "investigate",
    "find",
    "deliver",
    "delivered",
    "block",
    "establish",
    "reestablish",
    "help",
    "ensure",
    "needs",
    "need",
    "important",
    "going",
    "what",
    "there",
    "been",
    "have",
    "struck",
    "area",
    "situation",
    "safety",
    "front",
    "back",
    "signs",
    "also",
    "sighted",
    "last",
    "entered",
    "true",
    "whether",
    "mission",
    "look",
    "over",
    "tell",
    "broken",
    "damage",
    "damages",
    "about",
    "into",
    "from",
    "that",
    "this",
    "with",
    "where",
    "when",
    "building",
    "status",
    "anything",
    "unusual",
    "condition",
    "reports",
    "their",
    "them",
    "emergency",
    "triage",
    "communications",
];

/// Mission words that may name things to look at, for grounding by meaning: at least four
/// letters, not stop words, verbs or generic nouns, and not already an entity word.
fn semantic_terms(lower: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for w in lower.split(|c: char| !c.is_alphabetic()) {
        if w.len() < 4 || STOP.contains(&w) || NOT_TERMS.contains(&w) {
            continue;
        }
        if ENTITIES.contains(&stem(w).as_str()) || out.iter().any(|o| o == w) {
            continue;
        }
        out.push(w.to_string());
    }
    out
}

/// Words that ask for looking at things (a comms mission without them only places relays).
const LOOK_WORDS: [&str; 8] = [
    "report",
    "inspect",
    "check",
    "investigate",
    "survey",
    "find",
    "map",
    "triage",
];

/// A region in rough terrain (its description says so, or its name is `terrain_*`).
fn is_rough(n: &semantic_map::Node) -> bool {
    n.description.as_deref().unwrap_or("").contains("rough") || n.name.starts_with("terrain")
}

/// The robot selector of a ground behavior call, to set.
fn task_selector(call: &mut BehaviorCall) -> Option<&mut RobotSelector> {
    match call {
        BehaviorCall::UgvNavigate { ugv_type, .. }
        | BehaviorCall::UgvMapRegion { ugv_type, .. }
        | BehaviorCall::UgvInspect { ugv_type, .. }
        | BehaviorCall::UgvExploreToNode { ugv_type, .. }
        | BehaviorCall::UgvExploreToCoord { ugv_type, .. } => Some(ugv_type),
        _ => None,
    }
}

/// The mission text without the places it names only as destinations: what follows "report
/// the situation to/at", "report to", "go report" and "block" up to the end of the clause.
fn without_destinations(lower: &str) -> String {
    let mut out = String::new();
    let mut rest = lower;
    let markers = [
        "report the situation to ",
        "report the situation at ",
        "report to ",
        "block the ",
        "block ",
    ];
    loop {
        let next = markers
            .iter()
            .filter_map(|m| rest.find(m).map(|i| (i, m.len())))
            .min();
        let Some((at, len)) = next else {
            out.push_str(rest);
            return out;
        };
        out.push_str(&rest[..at]);
        let tail = &rest[at + len..];
        let end = tail.find(['.', ',']).unwrap_or(tail.len());
        let clause = &tail[..end];
        // "block the front of the factory": the factory is looked at elsewhere if at all.
        let end = clause.find(" and ").map_or(end, |i| i);
        rest = &tail[end..];
    }
}

/// The VLM query for inspections, from the mission's wording.
fn inspection_query(mission: &str) -> String {
    let lower = mission.to_lowercase();
    if lower.contains("chemical") || lower.contains("spill") {
        "signs of chemical leakage, spills or people in distress".into()
    } else if lower.contains("intruder") {
        "signs of an intruder".into()
    } else if lower.contains("damage") || lower.contains("tsunami") {
        "visible damage".into()
    } else if lower.contains("missing person") || lower.contains("person") {
        "is a person present, and are they injured".into()
    } else {
        "describe its condition and anything unusual".into()
    }
}

/// A count word in the mission ("Inspect two regions" → 2).
fn number_in(lower: &str) -> Option<usize> {
    let words = ["one", "two", "three", "four", "five"];
    lower.split(|c: char| !c.is_alphanumeric()).find_map(|w| {
        words
            .iter()
            .position(|n| *n == w)
            .map(|i| i + 1)
            .or_else(|| w.parse().ok().filter(|n| *n > 0 && *n < 20))
    })
}

/// `count` regions spread over the map: farthest-first traversal from the start (or, for
/// "north", starting from the northernmost region).
fn spread_regions(map: &SemanticMap, count: usize, north: bool, rough_ok: bool) -> Vec<String> {
    let regions: Vec<&semantic_map::Node> =
        map.regions().filter(|n| rough_ok || !is_rough(n)).collect();
    if regions.is_empty() {
        return Vec::new();
    }
    let start = map
        .init_location()
        .and_then(|s| map.node(s))
        .map(|n| n.position)
        .unwrap_or(regions[0].position);
    let mut chosen: Vec<&semantic_map::Node> = Vec::new();
    while chosen.len() < count.min(regions.len()) {
        let next = regions
            .iter()
            .filter(|r| !chosen.iter().any(|c| c.name == r.name))
            .max_by(|a, b| {
                let score = |n: &semantic_map::Node| {
                    if north && chosen.is_empty() {
                        return n.position.y;
                    }
                    let from_start = n.position.distance_xy(&start);
                    let from_chosen = chosen
                        .iter()
                        .map(|c| c.position.distance_xy(&n.position))
                        .fold(f64::INFINITY, f64::min);
                    if north {
                        n.position.y + from_chosen.min(from_start) * 0.5
                    } else {
                        from_chosen.min(from_start)
                    }
                };
                score(a)
                    .total_cmp(&score(b))
                    .then_with(|| b.name.cmp(&a.name))
            });
        match next {
            Some(n) => chosen.push(n),
            None => break,
        }
    }
    chosen.into_iter().map(|n| n.name.clone()).collect()
}
