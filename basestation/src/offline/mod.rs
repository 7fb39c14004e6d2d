//! The offline planner: no network, no LLM. It reads the mission clause by clause
//! ([`understand`]: the action each clause asks for, from its verb or question form, its
//! order, the robot and the noun phrases it names), grounds every noun phrase in the map's
//! nodes (names, labels, descriptions, attributes; lexically and, with MiniLM, by meaning),
//! turns each clause into subtasks (inspect objects, map regions, navigate, relay, deliver,
//! the UAV for far coordinates or views from above), says what it could not ground instead of
//! inventing work, and repairs its own plan from the validator's feedback before returning it
//! ([`repair`]). Each refinement round extends the plan from outcomes and map updates.

mod clauses;
pub mod purpose;
pub mod repair;
pub mod understand;

use std::collections::BTreeSet;
use std::path::PathBuf;

use behaviors::{BehaviorCall, Capability, Platform, RobotSelector};
use semantic_map::{NodeKind, SemanticMap};

use crate::plan::PlannerOutput;
use crate::team::TeamMember;
use crate::validate::candidates;

pub use repair::repair;

/// Scores how well a mission phrase matches a text (1 = same meaning); an embedding model
/// (MiniLM) plugs in here, the built-in scorer is lexical.
pub trait Similarity {
    /// Similarity of `a` and `b` in [0, 1].
    fn similarity(&self, a: &str, b: &str) -> f64;

    /// `true` when the scorer understands meaning beyond shared words (embeddings): the
    /// planner then also reads clauses whose verb it does not know by meaning.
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

/// The grounding scorer of the offline planner: MiniLM from `dir` ([`minilm_dir`] in every
/// command) combined with names and descriptions, or names and descriptions only when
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

/// The folder every command loads MiniLM from: `$SPINE_MINILM_DIR`, else the workspace's
/// `../shared/data/models/minilm`.
pub fn minilm_dir() -> PathBuf {
    std::env::var_os("SPINE_MINILM_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/models/minilm")
        })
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

/// `true` for a region of rough terrain (its description says so) or one reached from the
/// start only across rough terrain: only robots with [`Capability::RoughTerrain`] get there.
fn rough_region(map: &SemanticMap, name: &str) -> bool {
    map.node(name).is_some_and(|n| {
        n.kind == NodeKind::Region && (is_rough(n) || rough_only(map).contains(name))
    })
}

/// The text a phrase is grounded against: a node's name, label, description and attributes.
pub fn node_text(n: &semantic_map::Node) -> String {
    let mut text = format!(
        "{} {} {}",
        n.name.replace('_', " "),
        n.label,
        n.description.clone().unwrap_or_default()
    );
    for (key, value) in n.attributes.iter() {
        let value = match value {
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        text.push_str(&format!(" {key} {value}"));
    }
    text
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
        .map(|n| (n.name.clone(), scorer.similarity(phrase, &node_text(n))))
        .filter(|(_, s)| *s >= 0.5)
        .collect();
    scored.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    scored
}

/// A region the compass words name: "north" the northernmost of the regions in the middle
/// third across (else the one nearest the middle among the northern third), "central" alone
/// the region nearest the centre of all regions (not the start); south, east and west alike.
/// `None` without compass words or regions.
fn compass_region(map: &SemanticMap, compass: &[&str]) -> Option<String> {
    let start = map.init_location();
    let regions: Vec<&semantic_map::Node> = map.regions().collect();
    if regions.is_empty() || compass.is_empty() {
        return None;
    }
    let n = regions.len() as f64;
    let (cx, cy) = regions.iter().fold((0.0, 0.0), |(x, y), r| {
        (x + r.position.x / n, y + r.position.y / n)
    });
    let Some(side) = compass.iter().copied().find(|c| *c != "central") else {
        let from_centre = |r: &semantic_map::Node| (r.position.x - cx).hypot(r.position.y - cy);
        return regions
            .iter()
            .copied()
            .filter(|r| Some(r.name.as_str()) != start)
            .min_by(|a, b| from_centre(a).total_cmp(&from_centre(b)))
            .map(|r| r.name.clone());
    };
    // (along the side's axis, across it) for each region: north is +y, east +x.
    let axis = |r: &semantic_map::Node| -> (f64, f64) {
        match side {
            "north" => (r.position.y, r.position.x - cx),
            "south" => (-r.position.y, r.position.x - cx),
            "east" => (r.position.x, r.position.y - cy),
            _ => (-r.position.x, r.position.y - cy),
        }
    };
    let along: Vec<(&semantic_map::Node, f64, f64)> = regions
        .iter()
        .copied()
        .map(|r| {
            let (a, b) = axis(r);
            (r, a, b)
        })
        .collect();
    let lo = along.iter().map(|t| t.1).fold(f64::INFINITY, f64::min);
    let hi = along.iter().map(|t| t.1).fold(f64::NEG_INFINITY, f64::max);
    let span = along.iter().map(|t| t.2).fold(f64::NEG_INFINITY, f64::max)
        - along.iter().map(|t| t.2).fold(f64::INFINITY, f64::min);
    let cut = hi - (hi - lo) / 3.0;
    let band: Vec<&(&semantic_map::Node, f64, f64)> = along.iter().filter(|t| t.1 >= cut).collect();
    band.iter()
        .filter(|t| t.2.abs() <= span / 3.0 + 1e-9)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .or_else(|| {
            band.iter()
                .min_by(|a, b| a.2.abs().total_cmp(&b.2.abs()).then(b.1.total_cmp(&a.1)))
        })
        .map(|t| t.0.name.clone())
}

/// The offline planner.
pub struct OfflinePlanner {
    scorer: Box<dyn Similarity + Send + Sync>,
}

impl Default for OfflinePlanner {
    /// Grounding by names, labels, descriptions and attributes only (no text embedder).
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

    /// The planner every command plans with (`plan`, `run`, `demo`, `suite`): MiniLM from
    /// [`minilm_dir`] combined with names and descriptions, or names and descriptions only,
    /// with one warning on stderr, when the model or ONNX Runtime cannot be loaded.
    pub fn grounded() -> Self {
        Self::with_similarity(similarity_from(&minilm_dir()))
    }

    /// The grounding scorer (the prompt builder grounds mission terms with the same one).
    pub fn similarity(&self) -> &(dyn Similarity + Send + Sync) {
        self.scorer.as_ref()
    }

    /// Whether grounding reads meaning (MiniLM loaded) or names only.
    pub fn semantic(&self) -> bool {
        self.scorer.semantic()
    }

    /// One planning round in the paper's output format. The first round plans what the
    /// mission's clauses ask (coordinates to explore, inspections, surveys, posts, relays,
    /// deliveries); every round retries failed work; later rounds refine from what was found.
    /// The round's plan is validated and repaired before it is returned.
    pub fn plan(
        &self,
        mission: &str,
        team: &[TeamMember],
        map: &SemanticMap,
        state: &PlanningState,
    ) -> PlannerOutput {
        let cx = RoundInput::new(mission, team, map, state, self.scorer.as_ref());
        let mut d = Draft::default();
        // Rounds after the first only refine; the first round's subtasks are not planned
        // again on a changed map, so enabling tasks are never planned twice.
        if state.round == 0 {
            coordinates_to_explore(&cx, &mut d);
            clauses::plan_clauses(&cx, &mut d);
            purpose::carried_purpose(&cx, &mut d);
            purpose::capability_purpose(&cx, &mut d);
        }
        retry_failed(&cx, &mut d);
        if state.round > 0 {
            deliver_found(&cx, &mut d);
            refine(&cx, &mut d);
        }
        keep_posts(&cx, &mut d);
        let (tasks, deps, notes) = repair(
            std::mem::take(&mut d.tasks),
            std::mem::take(&mut d.deps),
            &cx.responsive,
            map,
        );
        d.tasks = tasks;
        d.deps = deps;
        d.grounding.extend(notes);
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
    /// The mission read clause by clause.
    clauses: Vec<understand::Clause>,
    /// The mission's context sentences as written (for inspection queries).
    context: String,
}

impl<'a> RoundInput<'a> {
    fn new(
        mission: &'a str,
        team: &'a [TeamMember],
        map: &'a SemanticMap,
        state: &'a PlanningState,
        scorer: &'a dyn Similarity,
    ) -> Self {
        let names: Vec<String> = team.iter().map(|m| m.robot.name.clone()).collect();
        let clauses = understand::read(mission, &names, scorer);
        let context = clauses
            .iter()
            .filter(|c| c.action == understand::Action::Context && !c.phrases.is_empty())
            .map(|c| c.text.clone())
            .collect::<Vec<_>>()
            .join("; ");
        RoundInput {
            mission,
            lower: mission.to_lowercase(),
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
            clauses,
            context,
        }
    }

    /// Whether some responsive robot can run `call` (by capability; the robots' locations
    /// are not known to the planner).
    fn feasible(&self, call: &BehaviorCall) -> bool {
        !candidates(call, &self.responsive, &Default::default(), self.map)
            .0
            .is_empty()
    }

    /// The team member a clause names ("spot_1", "the Spot"), if any.
    fn named_robot(&self, word: &str) -> Option<&'a TeamMember> {
        self.team.iter().find(|m| m.robot.name == word).or_else(|| {
            let platform = Platform::parse(word)
                .or_else(|| word.strip_suffix('s').and_then(Platform::parse))?;
            self.team.iter().find(|m| m.robot.platform == platform)
        })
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
    /// Objects the mission asks to inspect, in order.
    entity_objects: Vec<String>,
    /// Failed subtasks that no responsive robot can take over (listed in the answer).
    not_reassigned: Vec<String>,
    /// What the mission names that no node matches, in words.
    unresolved: Vec<String>,
    /// Indices of tasks that are posts: a robot goes there and stays (block, wait, relay,
    /// report to).
    posts: Vec<usize>,
    /// Task indices of each of the mission's clauses (as `RoundInput::clauses`), first round.
    clause_tasks: Vec<Vec<usize>>,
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

/// The member that carries something (a package, a containment device) or has the payload
/// capacity.
fn carrier(team: &[TeamMember]) -> Option<&TeamMember> {
    team.iter()
        .find(|m| !m.carries.is_empty())
        .or_else(|| team.iter().find(|m| m.robot.has(&Capability::Payload)))
}

/// Refinement for a delivery whose destination was not known in the first round: once an
/// object the mission is after is in the map (discovered by a look-around, or named in an
/// inspection's answer — "an ambulance is parked at the site gate"), the robot with the
/// package goes to the region that sees it, after its inspection when that is planned in the
/// same round.
fn deliver_found(cx: &RoundInput, d: &mut Draft) {
    let RoundInput {
        team, map, state, ..
    } = cx;
    if !cx
        .clauses
        .iter()
        .any(|c| c.action == understand::Action::Deliver)
    {
        return;
    }
    let Some(carrier) = carrier(team) else {
        return;
    };
    let wanted = clauses::sought(cx);
    // An object whose own label is what the mission is after…
    let by_label = map
        .objects()
        .find(|o| wanted.iter().any(|w| clauses::names_object(w, o)));
    // …or an inspected object whose answer names it.
    let by_answer = || {
        state.answers.iter().find_map(|a| {
            let (call, answer) = a.split_once(": ")?;
            let call = BehaviorCall::parse(call).ok()?;
            let object = call.target_node()?.to_string();
            let answer = words(answer);
            wanted
                .iter()
                .any(|w| !words(w).is_empty() && words(w).is_subset(&answer))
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
        query: clauses::query(cx, None),
        ugv_type: RobotSelector::Any,
    };
    let inspected = state
        .answers
        .iter()
        .any(|a| a.contains(&format!("'{object}'")));
    let i = if inspected
        || state
            .planned
            .iter()
            .any(|p| p.starts_with(&format!("ugv_inspect(object_node='{object}'")))
    {
        None
    } else {
        d.tasks.push(inspect);
        Some(d.tasks.len() - 1)
    };
    d.tasks.push(call);
    if let Some(i) = i {
        d.deps.push((i, d.tasks.len() - 1));
    }
    d.grounding.push(format!(
        "deliver: {object} is what the mission is after; {} carries the package to {region}",
        carrier.robot.name
    ));
}

/// Refinement: objects discovered since (not in the plan yet) that the mission is about get
/// inspected; the regions the UAV found are explored by the robot a clause names for them
/// ("Use the Spot to map UAV-discovered regions").
fn refine(cx: &RoundInput, d: &mut Draft) {
    let RoundInput { map, .. } = cx;
    let uav_follower = cx
        .clauses
        .iter()
        .filter(|c| c.about_uav_findings())
        .find_map(|c| c.robot.as_deref().and_then(|r| cx.named_robot(r)))
        .map(|m| m.robot.platform);
    let wanted = clauses::sought(cx);
    let looks = cx.clauses.iter().any(|c| {
        matches!(
            c.action,
            understand::Action::Inspect
                | understand::Action::Find
                | understand::Action::Survey
                | understand::Action::Deliver
        )
    });
    let planned = |name: &str| {
        let prefix = format!("ugv_inspect(object_node='{name}'");
        cx.state.planned.iter().any(|p| p.starts_with(&prefix))
    };
    for object in map.objects().filter(|o| looks && !planned(&o.name)) {
        // A looser match than a delivery's: sharing what the mission is after ("a chemical
        // spill" and a discovered `chemical barrel`) is reason enough to look.
        let relevant = wanted
            .iter()
            .any(|w| clauses::names_object(w, object) || clauses::overlaps(w, object));
        if relevant
            && !map
                .regions_seeing(&object.name)
                .unwrap_or_default()
                .is_empty()
        {
            let inspect = |ugv_type: RobotSelector| BehaviorCall::UgvInspect {
                object_node: object.name.clone(),
                query: clauses::query(cx, None),
                ugv_type,
            };
            let call = uav_follower
                .filter(|_| object.name.contains("from_uav"))
                .map(|p| inspect(RobotSelector::Platform(p)))
                .filter(|c| cx.feasible(c))
                .unwrap_or_else(|| inspect(RobotSelector::Any));
            if cx.feasible(&call) {
                push(&mut d.tasks, call);
            }
        }
    }
    if let Some(platform) = uav_follower {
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
                push(&mut d.tasks, call);
            }
        }
    }
}

/// Posts keep their robots: each navigation a robot must hold (a block, a relay, a report
/// point) left to any robot goes to a different ground robot than the other posts and the
/// robots other subtasks name; work left to any robot goes to the one robot without a post
/// that can do it, when there is exactly one, so that no post is left for it.
fn keep_posts(cx: &RoundInput, d: &mut Draft) {
    if cx.state.round > 0 || d.posts.is_empty() {
        return;
    }
    let named = |s: &RobotSelector, m: &TeamMember| *s != RobotSelector::Any && s.admits(&m.robot);
    let mut taken: Vec<String> = Vec::new();
    for t in &d.tasks {
        for m in &cx.responsive {
            let s = t.selector();
            let only = cx.responsive.iter().filter(|o| named(&s, o)).count() == 1;
            if named(&s, m) && only && !taken.contains(&m.robot.name) {
                taken.push(m.robot.name.clone());
            }
        }
    }
    let posts = d.posts.clone();
    for &i in &posts {
        if d.tasks[i].selector() != RobotSelector::Any {
            continue;
        }
        let free = cx.responsive.iter().find(|m| {
            m.robot.platform.is_ground()
                && !taken.contains(&m.robot.name)
                && !candidates(
                    &d.tasks[i],
                    std::slice::from_ref(*m),
                    &Default::default(),
                    cx.map,
                )
                .0
                .is_empty()
        });
        if let Some(m) = free {
            taken.push(m.robot.name.clone());
            let selector = selector_for(m, cx.team);
            if let Some(s) = task_selector(&mut d.tasks[i]) {
                *s = selector;
            }
            d.grounding.push(format!(
                "{} holds the post at {}",
                m.robot.name,
                d.tasks[i].target_node().unwrap_or("its place")
            ));
        }
    }
    for i in 0..d.tasks.len() {
        if posts.contains(&i) || d.tasks[i].selector() != RobotSelector::Any {
            continue;
        }
        let able: Vec<&TeamMember> = cx
            .responsive
            .iter()
            .filter(|m| !taken.contains(&m.robot.name))
            .filter(|m| {
                !candidates(
                    &d.tasks[i],
                    std::slice::from_ref(*m),
                    &Default::default(),
                    cx.map,
                )
                .0
                .is_empty()
            })
            .collect();
        // The one robot without a post that can do it; else, for an inspection, the robot
        // whose post sees the object (it is going there anyway).
        let pick = match able.as_slice() {
            [only] => Some(*only),
            _ => match &d.tasks[i] {
                BehaviorCall::UgvInspect { object_node, .. } => {
                    let seen_from: Vec<String> = cx
                        .map
                        .regions_seeing(object_node)
                        .map(|r| r.iter().map(|n| n.name.clone()).collect())
                        .unwrap_or_default();
                    d.tasks
                        .iter()
                        .filter(|t| {
                            t.name() == "ugv_navigate"
                                && t.target_node()
                                    .is_some_and(|n| seen_from.iter().any(|s| s == n))
                        })
                        .find_map(|t| {
                            let s = t.selector();
                            let mut admitted = cx.responsive.iter().filter(|m| named(&s, m));
                            match (admitted.next(), admitted.next()) {
                                (Some(m), None) => Some(m),
                                _ => None,
                            }
                        })
                        .filter(|m| {
                            !candidates(
                                &d.tasks[i],
                                std::slice::from_ref(*m),
                                &Default::default(),
                                cx.map,
                            )
                            .0
                            .is_empty()
                        })
                }
                _ => None,
            },
        };
        if let Some(m) = pick {
            let selector = selector_for(m, cx.team);
            if let Some(s) = task_selector(&mut d.tasks[i]) {
                *s = selector;
            }
        }
    }
}

/// The round's output in the paper's format: the tasks not planned in earlier rounds (the
/// plan is cumulative), their dependencies, and the mission answer once nothing is left — or
/// at once, saying what could not be grounded, when the first round finds nothing to do.
fn output(cx: &RoundInput, d: Draft) -> PlannerOutput {
    let RoundInput { team, state, .. } = cx;
    let Draft {
        tasks,
        deps,
        mut grounding,
        not_reassigned,
        unresolved,
        ..
    } = d;
    // Drop tasks already planned in earlier rounds (the plan is cumulative).
    let already: BTreeSet<&str> = state.planned.iter().map(String::as_str).collect();
    let strings: Vec<String> = tasks.iter().map(|t| t.to_string()).collect();
    let fresh: Vec<usize> = (0..tasks.len())
        .filter(|&i| !already.contains(strings[i].as_str()))
        .collect();
    if !unresolved.is_empty() {
        grounding.push(format!("could not ground: {}", unresolved.join("; ")));
    }
    let finished = state.round > 0 && fresh.is_empty() && state.running == 0;
    // An answer names objects the map does not show yet (their map update is on its way):
    // the mission is not over until the planner has seen them, for a few rounds at most.
    let unseen = unseen_objects(state, cx.map, team);
    if finished && !unseen.is_empty() && state.round < WAIT_ROUNDS {
        grounding.push(format!(
            "waiting for the map to show {} (named in an answer)",
            unseen.join(", ")
        ));
    }
    let finished = finished && (unseen.is_empty() || state.round >= WAIT_ROUNDS);
    let mission_answer = if finished {
        final_answer(state, &not_reassigned)
    } else if state.round == 0 && fresh.is_empty() {
        if unresolved.is_empty() {
            "Nothing to plan: the mission asks for nothing the planner can do on this map."
                .to_string()
        } else {
            format!(
                "Nothing planned: the map holds nothing that matches what the mission names ({}).",
                unresolved.join("; ")
            )
        }
    } else {
        String::new()
    };
    let dependency_graph = deps
        .iter()
        .filter(|(a, b)| fresh.contains(a) && fresh.contains(b))
        .map(|(a, b)| vec![strings[*a].clone(), strings[*b].clone()])
        .collect();
    let reading: Vec<String> = cx
        .clauses
        .iter()
        .map(|c| format!("\"{}\": {} ({})", c.text, c.action.as_str(), c.why))
        .collect();
    PlannerOutput {
        conceptual_checklist: vec![
            "Read the mission clause by clause: action, order, robot, noun phrases".into(),
            "Ground every noun phrase in the map's nodes".into(),
            "Schedule enabling tasks (comms) first".into(),
            "Send the UAV to far coordinates, ground robots to nearby regions".into(),
            "Match robots to capabilities (terrain, payload, radio, camera)".into(),
            "Validate and repair the plan; refine from outcomes; answer when done".into(),
        ],
        robot_team: team
            .iter()
            .map(|m| format!("{} ({})", m.robot.name, m.robot.platform))
            .collect::<Vec<_>>()
            .join(", "),
        reasoning: format!(
            "offline planner, round {}; the mission read as {}",
            state.round,
            reading.join("; ")
        ),
        relevant_regions: tasks
            .iter()
            .filter_map(|t| t.target_node().map(str::to_string))
            .collect(),
        grounding_explanation: grounding.join("; "),
        tasking_explaination: "robots chosen by stated capability; posts kept by their robots; the rest by assignment cost"
            .into(),
        relevant_graph: serde_json::Value::String(String::new()),
        mission_answer,
        tasks: fresh.iter().map(|&i| strings[i].clone()).collect(),
        dependency_reasoning: "comms before dependent work; clause order (then, after, once); find before deliver".into(),
        dependency_graph,
        is_extended: state.round > 0,
    }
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

/// Planning rounds up to which the planner waits for objects an answer names to reach the
/// map before it ends the mission.
const WAIT_ROUNDS: usize = 6;

/// Node names an answer mentions ("in view: spot_1_b1_chemical_barrel_0 (chemical barrel)")
/// that the map does not hold (robot names aside).
fn unseen_objects(state: &PlanningState, map: &SemanticMap, team: &[TeamMember]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for answer in &state.answers {
        let text = answer.split_once(": ").map_or(answer.as_str(), |(_, a)| a);
        for w in text.split(|c: char| !(c.is_alphanumeric() || c == '_')) {
            let name_like = w.contains('_') && w.chars().any(|c| c.is_ascii_digit());
            if name_like
                && !map.contains(w)
                && !team.iter().any(|m| m.robot.name == w)
                && !out.iter().any(|o| o == w)
            {
                out.push(w.to_string());
            }
        }
    }
    out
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

/// A region in rough terrain: its description says so.
fn is_rough(n: &semantic_map::Node) -> bool {
    n.description.as_deref().unwrap_or("").contains("rough")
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

/// The regions reached from the start (`None` without a start region): with `smooth`, only
/// across regions that are not rough terrain.
fn reach(map: &SemanticMap, smooth: bool) -> Option<BTreeSet<String>> {
    let start = map.init_location()?;
    let mut seen: BTreeSet<String> = BTreeSet::from([start.to_string()]);
    let mut todo = vec![start.to_string()];
    while let Some(at) = todo.pop() {
        for next in map.neighbors(&at) {
            let region = map
                .node(next)
                .is_some_and(|n| n.kind == NodeKind::Region && !(smooth && is_rough(n)));
            if region && seen.insert(next.to_string()) {
                todo.push(next.to_string());
            }
        }
    }
    Some(seen)
}

/// The regions reached only across rough terrain.
fn rough_only(map: &SemanticMap) -> BTreeSet<String> {
    match (reach(map, false), reach(map, true)) {
        (Some(all), Some(smooth)) => all.difference(&smooth).cloned().collect(),
        _ => BTreeSet::new(),
    }
}

/// `count` regions spread over the map: farthest-first traversal from the start (or, for
/// "north", starting from the northernmost region).
fn spread_regions(map: &SemanticMap, count: usize, north: bool, rough_ok: bool) -> Vec<String> {
    let rough = rough_only(map);
    let regions: Vec<&semantic_map::Node> = map
        .regions()
        .filter(|n| rough_ok || !(is_rough(n) || rough.contains(&n.name)))
        .collect();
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
