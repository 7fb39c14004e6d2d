//! The mission-relevant part of the map that a generation call carries: the nodes the mission,
//! the plan, the outcomes and the feedback name; the nodes mission terms ground to (by the
//! planner's similarity scorer: names, labels and descriptions, MiniLM when loaded); the nodes
//! near the mission's coordinates; the robots' places; their neighbourhood; the driving paths
//! from the robots to those nodes; and summaries of everything else (counts per label and per
//! area of the map, the explored extent, dead ends and regions no robot can drive to).

use std::collections::{BTreeMap, BTreeSet};

use semantic_map::render::format_coord;
use semantic_map::{Node, NodeKind, SemanticMap};

use crate::offline::Similarity;

/// A map node that a mission term grounds to.
#[derive(Debug, Clone, PartialEq)]
pub struct Grounding {
    /// The mission's words.
    pub phrase: String,
    /// The node.
    pub node: String,
    /// The scorer's similarity of the words and the node's text, in [0, 1].
    pub score: f64,
}

/// Least similarity for a mission term to ground to a node.
pub const GROUNDING_MIN: f64 = 0.6;

/// English function words, pronouns and auxiliaries: words that never name a place or a
/// thing, so they are not grounded.
const FUNCTION_WORDS: &[&str] = &[
    "a", "about", "above", "across", "after", "again", "all", "also", "am", "an", "and", "any",
    "are", "around", "as", "at", "be", "been", "before", "being", "below", "between", "both",
    "but", "by", "can", "could", "did", "do", "does", "done", "each", "either", "for", "from",
    "get", "got", "had", "has", "have", "he", "her", "here", "him", "his", "how", "i", "if", "in",
    "into", "is", "it", "its", "me", "might", "more", "most", "must", "my", "near", "no", "nor",
    "not", "of", "off", "on", "once", "one", "only", "onto", "or", "other", "our", "out", "over",
    "please", "she", "should", "so", "some", "still", "such", "than", "that", "the", "their",
    "them", "then", "there", "these", "they", "this", "those", "through", "to", "too", "two",
    "under", "until", "up", "us", "was", "we", "were", "what", "when", "where", "whether", "which",
    "while", "who", "why", "will", "with", "would", "you", "your",
];

fn is_function_word(word: &str) -> bool {
    FUNCTION_WORDS.binary_search(&word).is_ok()
}

/// The graph's own words for its node kinds ("regions", "object"): every node is one, so
/// they ground to nothing in particular.
fn is_kind_word(word: &str) -> bool {
    let singular = word.strip_suffix('s').unwrap_or(word);
    ["region", "object", "node"].contains(&singular)
}

/// The text a node is grounded on: its name in words, its label and its description.
pub fn node_text(node: &Node) -> String {
    format!(
        "{} {} {}",
        node.name.replace('_', " "),
        node.label,
        node.description.clone().unwrap_or_default()
    )
    .trim()
    .to_string()
}

/// The mission's terms: every content word (not a function word, not a number, not a robot
/// platform: "the Spot" is a robot, not a place) and every pair of adjacent content words
/// within a clause ("fuel tank", "loading dock").
pub fn mission_terms(mission: &str) -> Vec<String> {
    let mut terms: Vec<String> = Vec::new();
    let mut push = |t: String| {
        if !terms.contains(&t) {
            terms.push(t);
        }
    };
    for clause in mission.split(['.', ',', ';', ':', '!', '?', '(', ')', '"']) {
        let words: Vec<String> = clause
            .split(|c: char| !c.is_alphanumeric() && c != '_' && c != '-')
            .filter(|w| !w.is_empty())
            .map(str::to_lowercase)
            .collect();
        let content = |w: &String| {
            !is_function_word(w)
                && !w.chars().all(|c| c.is_ascii_digit() || c == '-')
                && behaviors::Platform::parse(w).is_none()
                && !is_kind_word(w)
        };
        for (i, w) in words.iter().enumerate() {
            if !content(w) {
                continue;
            }
            push(w.clone());
            if let Some(next) = words.get(i + 1).filter(|n| content(n)) {
                push(format!("{w} {next}"));
            }
        }
    }
    terms
}

/// Node names a text names: a word that is a node's name (`ground_3`), or a word and a number
/// that are (`terrain 1` → `terrain_1`).
pub fn named_nodes(text: &str, map: &SemanticMap) -> Vec<String> {
    let words: Vec<String> = text
        .split(|c: char| !c.is_alphanumeric() && c != '_')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect();
    let mut out: Vec<String> = Vec::new();
    for (i, w) in words.iter().enumerate() {
        let mut candidates = vec![w.clone()];
        if let Some(n) = words.get(i + 1).filter(|n| n.parse::<u32>().is_ok()) {
            candidates.push(format!("{w}_{n}"));
        }
        for c in candidates {
            if map.contains(&c) && !out.contains(&c) {
                out.push(c);
            }
        }
    }
    out
}

/// The `(x, y)` pairs a text gives ("around (45, 100)").
pub fn coordinates(text: &str) -> Vec<(f64, f64)> {
    text.split('(')
        .skip(1)
        .filter_map(|rest| {
            let (inner, _) = rest.split_once(')')?;
            let (x, y) = inner.split_once(',')?;
            Some((x.trim().parse().ok()?, y.trim().parse().ok()?))
        })
        .filter(|(x, y): &(f64, f64)| x.is_finite() && y.is_finite())
        .collect()
}

/// Every node a mission term grounds to with at least [`GROUNDING_MIN`], each with its best
/// term, best first (ties by name).
pub fn ground_mission(mission: &str, map: &SemanticMap, scorer: &dyn Similarity) -> Vec<Grounding> {
    let terms = mission_terms(mission);
    let mut out: Vec<Grounding> = map
        .nodes()
        .filter_map(|n| {
            let text = node_text(n);
            terms
                .iter()
                .map(|t| (t, scorer.similarity(t, &text)))
                .filter(|(_, s)| *s >= GROUNDING_MIN)
                // Equal scores: the longer (more specific) term.
                .max_by(|a, b| a.1.total_cmp(&b.1).then(a.0.len().cmp(&b.0.len())))
                .map(|(t, s)| Grounding {
                    phrase: t.clone(),
                    node: n.name.clone(),
                    score: s,
                })
        })
        .collect();
    out.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.node.cmp(&b.node)));
    out
}

/// How much of the map a prompt carries beyond what must be there (named nodes, the robots'
/// places): the builder steps down until the prompt fits its budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detail {
    /// Whether every node of the map is shown (a small map fits whole).
    pub all_nodes: bool,
    /// Nodes shown per mission term.
    pub per_term: usize,
    /// Nodes shown for all mission terms together (the best scores).
    pub grounded: usize,
    /// Least grounding score shown.
    pub min_score: f64,
    /// Neighbours named per node line.
    pub neighbours: usize,
    /// Whether the neighbours of what the mission is about (the regions an object is seen
    /// from, the objects a region sees) get node lines of their own.
    pub neighbourhood: bool,
    /// Path lines.
    pub paths: usize,
    /// Names listed per summary line.
    pub examples: usize,
    /// Whether each area of the map names a sample region.
    pub area_samples: bool,
}

/// The detail levels, most first.
pub const DETAILS: [Detail; 4] = [
    Detail {
        all_nodes: true,
        per_term: 6,
        grounded: 16,
        min_score: 0.6,
        neighbours: 6,
        neighbourhood: true,
        paths: 12,
        examples: 6,
        area_samples: true,
    },
    Detail {
        all_nodes: false,
        per_term: 6,
        grounded: 12,
        min_score: 0.6,
        neighbours: 6,
        neighbourhood: true,
        paths: 12,
        examples: 6,
        area_samples: true,
    },
    Detail {
        all_nodes: false,
        per_term: 3,
        grounded: 8,
        min_score: 0.7,
        neighbours: 4,
        neighbourhood: true,
        paths: 6,
        examples: 4,
        area_samples: true,
    },
    Detail {
        all_nodes: false,
        per_term: 3,
        grounded: 4,
        min_score: 0.8,
        neighbours: 2,
        neighbourhood: false,
        paths: 3,
        examples: 2,
        area_samples: false,
    },
];

/// What a prompt's map section is built from.
#[derive(Debug, Clone, Copy)]
pub struct FocusInput<'a> {
    /// The map.
    pub map: &'a SemanticMap,
    /// Nodes named by the mission, plan, outcomes or feedback (always shown).
    pub named: &'a [String],
    /// Groundings of the mission's terms, best first.
    pub grounded: &'a [Grounding],
    /// The mission's coordinates.
    pub coordinates: &'a [(f64, f64)],
    /// The ground robots' regions (paths start here).
    pub starts: &'a [String],
}

/// Why a node is shown.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum Role {
    Named,
    Grounded,
    NearCoordinate,
    RobotPlace,
    Neighbour,
}

/// The nodes a map section shows, each with its most important reason.
struct Shown<'a> {
    map: &'a SemanticMap,
    roles: BTreeMap<String, Role>,
}

impl Shown<'_> {
    fn add(&mut self, name: &str, role: Role) {
        if !self.map.contains(name) {
            return;
        }
        let entry = self.roles.entry(name.to_string()).or_insert(role.clone());
        if role < *entry {
            *entry = role;
        }
    }

    /// Names with a role in `keep`, most important role first, then by name.
    fn ordered(&self, keep: impl Fn(&Role) -> bool) -> Vec<String> {
        let mut names: Vec<(&Role, &String)> = self
            .roles
            .iter()
            .filter(|(_, r)| keep(r))
            .map(|(n, r)| (r, n))
            .collect();
        names.sort();
        names.into_iter().map(|(_, n)| n.clone()).collect()
    }
}

/// The map section of a prompt at `detail` (see the module documentation).
pub fn render(input: &FocusInput, detail: &Detail) -> String {
    let map = input.map;
    let mut shown = Shown {
        map,
        roles: BTreeMap::new(),
    };
    for n in input.named {
        shown.add(n, Role::Named);
    }
    for s in input.starts {
        shown.add(s, Role::RobotPlace);
    }
    if let Some(init) = map.init_location() {
        shown.add(init, Role::RobotPlace);
    }
    let mut out = String::new();
    out.push_str(&summary_line(map, detail));
    out.push_str(&area_lines(map, detail));
    let (term_lines, grounded) = term_lines(input, detail);
    for g in &grounded {
        shown.add(g, Role::Grounded);
    }
    let mut coordinate_lines = String::new();
    for &(x, y) in input.coordinates {
        let near: Vec<(&Node, f64)> = map
            .k_nearest_nodes(x, y, 3)
            .into_iter()
            .filter(|(_, d)| *d <= 20.0)
            .collect();
        for (n, _) in &near {
            shown.add(&n.name, Role::NearCoordinate);
        }
        coordinate_lines.push_str(&coordinate_line(map, x, y, &near));
    }
    // The neighbourhood of what the mission is about: the regions an object is seen from,
    // the objects a region sees.
    let focus = if detail.neighbourhood {
        shown.ordered(|r| *r != Role::RobotPlace)
    } else {
        Vec::new()
    };
    for name in focus {
        let Some(node) = map.node(&name) else {
            continue;
        };
        let around: Vec<String> = map
            .neighbors(&name)
            .filter(|m| {
                map.node(m)
                    .is_some_and(|m| m.kind != node.kind || node.kind == NodeKind::Object)
            })
            .take(detail.neighbours)
            .map(str::to_string)
            .collect();
        for m in around {
            shown.add(&m, Role::Neighbour);
        }
    }
    if detail.all_nodes {
        for n in map.nodes() {
            shown.add(&n.name, Role::Neighbour);
        }
    }
    if !term_lines.is_empty() {
        out.push_str("mission terms → nodes:\n");
        out.push_str(&term_lines);
    }
    out.push_str(&coordinate_lines);
    out.push_str("nodes:\n");
    for name in shown.ordered(|_| true) {
        if let Some(n) = map.node(&name) {
            out.push_str(&node_line(map, n, detail));
        }
    }
    // Paths to what the mission is about; a place a robot stands at needs none.
    let targets: Vec<String> = shown
        .ordered(|r| matches!(r, Role::Named | Role::Grounded | Role::NearCoordinate))
        .into_iter()
        .filter(|t| !input.starts.contains(t))
        .collect();
    out.push_str(&path_lines(map, input.starts, &targets, detail));
    out.push_str(&frontier_lines(map, input.starts, detail));
    let regions_shown = shown
        .roles
        .keys()
        .filter(|n| map.node(n).is_some_and(|n| n.kind == NodeKind::Region))
        .count();
    let objects_shown = shown.roles.len() - regions_shown;
    let (regions, objects) = (map.regions().count(), map.objects().count());
    if regions + objects > shown.roles.len() {
        out.push_str(&format!(
            "not shown: {} regions, {} objects\n",
            regions - regions_shown,
            objects - objects_shown
        ));
    }
    if let Some(init) = map.init_location() {
        out.push_str(&format!("init_location: {init}\n"));
    }
    out
}

fn examples(names: &[String], n: usize) -> String {
    let mut text = names.iter().take(n).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > n {
        text.push_str(&format!(" (+{})", names.len() - n));
    }
    text
}

/// Counts of the whole map, the objects by label, the explored extent.
fn summary_line(map: &SemanticMap, detail: &Detail) -> String {
    let mut labels: BTreeMap<String, usize> = BTreeMap::new();
    for o in map.objects() {
        let label = if o.label.is_empty() {
            semantic_map::node::label_from_name(&o.name)
        } else {
            o.label.clone()
        };
        *labels.entry(label).or_default() += 1;
    }
    let mut by_count: Vec<(String, usize)> = labels.into_iter().collect();
    by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let label_text: Vec<String> = by_count
        .iter()
        .take(detail.examples * 2)
        .map(|(l, n)| format!("{l} {n}"))
        .collect();
    let mut out = format!(
        "map: {} regions, {} objects{}, {} region and {} object connections",
        map.regions().count(),
        map.objects().count(),
        if label_text.is_empty() {
            String::new()
        } else {
            let more = by_count.len().saturating_sub(label_text.len());
            format!(
                " ({}{})",
                label_text.join(", "),
                if more > 0 {
                    format!(", +{more} labels")
                } else {
                    String::new()
                }
            )
        },
        map.region_connections().count(),
        map.object_connections().count()
    );
    if let Some((lo, hi)) = extent(map) {
        out.push_str(&format!(
            "; regions span x {}..{}, y {}..{}",
            format_coord(lo[0]),
            format_coord(hi[0]),
            format_coord(lo[1]),
            format_coord(hi[1])
        ));
    }
    out.push('\n');
    out
}

fn extent(map: &SemanticMap) -> Option<([f64; 2], [f64; 2])> {
    let mut it = map.regions().map(|n| [n.position.x, n.position.y]);
    let first = it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| {
        (
            [lo[0].min(p[0]), lo[1].min(p[1])],
            [hi[0].max(p[0]), hi[1].max(p[1])],
        )
    }))
}

/// An area's regions, objects, and its region nearest the area's centre (distance, name).
type AreaCount = (usize, usize, Option<(f64, String)>);

const AREAS: [[&str; 3]; 3] = [
    ["south-west", "south", "south-east"],
    ["west", "centre", "east"],
    ["north-west", "north", "north-east"],
];

/// The regions' extent in thirds each way: per area the counts of regions and objects, and
/// (at `detail.area_samples`) the region nearest the area's centre.
fn area_lines(map: &SemanticMap, detail: &Detail) -> String {
    let Some((lo, hi)) = extent(map) else {
        return String::new();
    };
    if map.regions().count() < 6 {
        return String::new();
    }
    let span = [(hi[0] - lo[0]).max(1e-6), (hi[1] - lo[1]).max(1e-6)];
    let cell = |x: f64, y: f64| {
        let cx = (((x - lo[0]) / span[0]) * 3.0).floor().clamp(0.0, 2.0) as usize;
        let cy = (((y - lo[1]) / span[1]) * 3.0).floor().clamp(0.0, 2.0) as usize;
        (cy, cx)
    };
    let mut counts: BTreeMap<(usize, usize), AreaCount> = BTreeMap::new();
    for n in map.nodes() {
        let (cy, cx) = cell(n.position.x, n.position.y);
        let entry = counts.entry((cy, cx)).or_default();
        match n.kind {
            NodeKind::Region => {
                entry.0 += 1;
                let centre = [
                    lo[0] + span[0] * (cx as f64 + 0.5) / 3.0,
                    lo[1] + span[1] * (cy as f64 + 0.5) / 3.0,
                ];
                let d = (n.position.x - centre[0]).hypot(n.position.y - centre[1]);
                if entry.2.as_ref().is_none_or(|(best, _)| d < *best) {
                    entry.2 = Some((d, n.name.clone()));
                }
            }
            NodeKind::Object => entry.1 += 1,
        }
    }
    let mut parts = Vec::new();
    for (cy, row) in AREAS.iter().enumerate().rev() {
        for (cx, area) in row.iter().enumerate() {
            let Some((regions, objects, sample)) = counts.get(&(cy, cx)) else {
                continue;
            };
            let mut part = format!("{area} {regions}r {objects}o");
            if detail.area_samples
                && let Some((_, name)) = sample
                && let Some(n) = map.node(name)
            {
                part.push_str(&format!(
                    " e.g. {name} ({}, {})",
                    format_coord(n.position.x),
                    format_coord(n.position.y)
                ));
            }
            parts.push(part);
        }
    }
    format!("areas (r regions, o objects): {}\n", parts.join("; "))
}

/// One line per mission term with the nodes it grounds to (at most `detail.per_term`, the
/// count of the rest), and the nodes shown.
fn term_lines(input: &FocusInput, detail: &Detail) -> (String, Vec<String>) {
    // Best scores first (the groundings come sorted), at most `per_term` a term and
    // `grounded` in all; the rest is counted per term.
    let mut by_term: Vec<(String, Vec<&Grounding>, usize)> = Vec::new();
    let mut total = 0;
    for g in input.grounded {
        if input.named.contains(&g.node) || g.score < detail.min_score {
            continue;
        }
        let i = match by_term.iter().position(|(t, _, _)| *t == g.phrase) {
            Some(i) => i,
            None => {
                by_term.push((g.phrase.clone(), Vec::new(), 0));
                by_term.len() - 1
            }
        };
        let (_, kept, more) = &mut by_term[i];
        if kept.len() < detail.per_term && total < detail.grounded {
            kept.push(g);
            total += 1;
        } else {
            *more += 1;
        }
    }
    let mut out = String::new();
    let mut shown = Vec::new();
    for (term, kept, more) in &by_term {
        let names: Vec<String> = kept
            .iter()
            .map(|g| {
                if g.score >= 0.95 {
                    g.node.clone()
                } else {
                    format!("{} ({:.2})", g.node, g.score)
                }
            })
            .collect();
        shown.extend(kept.iter().map(|g| g.node.clone()));
        let more = if *more > 0 {
            format!(
                "{}+{more} more alike",
                if kept.is_empty() { "" } else { " " }
            )
        } else {
            String::new()
        };
        out.push_str(&format!("  \"{term}\": {}{more}\n", names.join(", ")));
    }
    (out, shown)
}

fn coordinate_line(map: &SemanticMap, x: f64, y: f64, near: &[(&Node, f64)]) -> String {
    let within: Vec<String> = near
        .iter()
        .filter(|(_, d)| *d <= 10.0)
        .map(|(n, d)| format!("{} {d:.0} m", n.name))
        .collect();
    let nearest = map
        .nearest_region(x, y)
        .map(|(n, d)| format!("nearest region {} {d:.0} m", n.name))
        .unwrap_or_else(|| "no regions".to_string());
    format!(
        "coordinate ({}, {}): {}\n",
        format_coord(x),
        format_coord(y),
        if within.is_empty() {
            format!("{nearest}; no node within 10 m (explore to it)")
        } else {
            format!("within 10 m: {}", within.join(", "))
        }
    )
}

/// A node: name, kind, position, label (when not the name's), description, attributes, and
/// its drivable neighbours (regions) and visibility partners.
/// A node's attributes as ` key=value` pairs (strings unquoted).
pub fn attributes_text(n: &Node) -> String {
    n.attributes
        .iter()
        .map(|(key, value)| {
            let text = value
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| value.to_string());
            format!(" {key}={text}")
        })
        .collect()
}

fn node_line(map: &SemanticMap, n: &Node, detail: &Detail) -> String {
    let mut line = format!(
        "  {} {} ({}, {})",
        n.name,
        n.kind,
        format_coord(n.position.x),
        format_coord(n.position.y)
    );
    if !n.label.is_empty() && n.label != semantic_map::node::label_from_name(&n.name) {
        line.push_str(&format!(" label={}", n.label));
    }
    if let Some(d) = &n.description {
        line.push_str(&format!(" \"{d}\""));
    }
    // A region's attributes are its mapper's bookkeeping (observations, road kind): shown at
    // full detail only. An object's (condition, size) always.
    if n.kind == NodeKind::Object || detail.all_nodes {
        line.push_str(&attributes_text(n));
    }
    let (mut regions, mut objects) = (Vec::new(), Vec::new());
    for m in map.neighbors(&n.name) {
        match map.node(m).map(|m| m.kind) {
            Some(NodeKind::Region) => regions.push(m.to_string()),
            Some(NodeKind::Object) => objects.push(m.to_string()),
            None => {}
        }
    }
    match n.kind {
        NodeKind::Region => {
            if !regions.is_empty() {
                line.push_str(&format!("; to {}", examples(&regions, detail.neighbours)));
            }
            if !objects.is_empty() {
                line.push_str(&format!("; sees {}", examples(&objects, detail.neighbours)));
            }
        }
        NodeKind::Object => {
            line.push_str(&if regions.is_empty() {
                "; seen from no region".to_string()
            } else {
                format!("; seen from {}", examples(&regions, detail.neighbours))
            });
        }
    }
    line.push('\n');
    line
}

/// The region a robot drives to for a node: the node itself, or for an object the region it
/// is seen from that is nearest by path to any of `starts`.
fn goal_region(map: &SemanticMap, starts: &BTreeSet<&String>, node: &Node) -> Option<String> {
    match node.kind {
        NodeKind::Region => Some(node.name.clone()),
        NodeKind::Object => map
            .neighbors(&node.name)
            .filter(|m| map.node(m).is_some_and(|m| m.kind == NodeKind::Region))
            .min_by(|a, b| {
                let len = |r: &str| {
                    starts
                        .iter()
                        .filter_map(|s| map.shortest_path(s, r).ok().flatten())
                        .map(|p| p.length)
                        .fold(f64::INFINITY, f64::min)
                };
                len(a).total_cmp(&len(b)).then(a.cmp(b))
            })
            .map(str::to_string),
    }
}

/// One line per target: the driving distance and hops from each robot place to it (for an
/// object, to the region it is seen from nearest by path), or that no drivable path exists.
fn path_lines(map: &SemanticMap, starts: &[String], targets: &[String], detail: &Detail) -> String {
    let starts: BTreeSet<&String> = starts
        .iter()
        .filter(|s| map.node(s).is_some_and(|n| n.kind == NodeKind::Region))
        .collect();
    if starts.is_empty() {
        return String::new();
    }
    let mut lines = Vec::new();
    for t in targets {
        let Some(node) = map.node(t) else { continue };
        let Some(goal) = goal_region(map, &starts, node) else {
            continue;
        };
        let parts: Vec<String> = starts
            .iter()
            .filter(|s| ***s != goal)
            .map(
                |start| match map.shortest_path(start, &goal).ok().flatten() {
                    Some(p) => format!("{start} {:.0} m/{} hops", p.length, p.regions.len() - 1),
                    None => format!("{start} no path"),
                },
            )
            .collect();
        if !parts.is_empty() {
            let via = if goal == *t {
                String::new()
            } else {
                format!(" (at {goal})")
            };
            lines.push(format!("  {t}{via}: {}\n", parts.join("; ")));
        }
    }
    if lines.is_empty() {
        return String::new();
    }
    let mut out = String::from(
        "paths from the ground robots' places (no path: explore to it, or the UAV):\n",
    );
    let more = lines.len().saturating_sub(detail.paths);
    for l in lines.into_iter().take(detail.paths) {
        out.push_str(&l);
    }
    if more > 0 {
        out.push_str(&format!("  (+{more} more targets)\n"));
    }
    out
}

/// What is unexplored: regions at dead ends of the drivable graph (where mapping can extend
/// it) and regions no ground robot can drive to from where it is.
fn frontier_lines(map: &SemanticMap, starts: &[String], detail: &Detail) -> String {
    let regions: Vec<&Node> = map.regions().collect();
    if regions.len() < 3 {
        return String::new();
    }
    let degree = |name: &str| {
        map.neighbors(name)
            .filter(|m| map.node(m).is_some_and(|m| m.kind == NodeKind::Region))
            .count()
    };
    let dead_ends: Vec<String> = regions
        .iter()
        .filter(|n| degree(&n.name) == 1)
        .map(|n| n.name.clone())
        .collect();
    let starts: Vec<&String> = starts
        .iter()
        .filter(|s| map.node(s).is_some_and(|n| n.kind == NodeKind::Region))
        .collect();
    let cut_off: Vec<String> = if starts.is_empty() {
        Vec::new()
    } else {
        regions
            .iter()
            .filter(|n| {
                starts
                    .iter()
                    .all(|s| !map.path_exists(s, &n.name).unwrap_or(false))
            })
            .map(|n| n.name.clone())
            .collect()
    };
    let mut out = String::new();
    if !dead_ends.is_empty() {
        out.push_str(&format!(
            "frontier (dead ends of the mapped graph): {} regions: {}\n",
            dead_ends.len(),
            examples(&dead_ends, detail.examples)
        ));
    }
    if !cut_off.is_empty() {
        out.push_str(&format!(
            "not drivable from the robots' places: {} regions: {}\n",
            cut_off.len(),
            examples(&cut_off, detail.examples)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn function_words_are_sorted_for_the_binary_search() {
        let mut sorted = FUNCTION_WORDS.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted, FUNCTION_WORDS);
    }

    #[test]
    fn terms_are_content_words_and_their_pairs() {
        let terms = mission_terms("Check the fuel tank for a leak, then go to terrain 1.");
        assert_eq!(
            terms,
            [
                "check",
                "fuel",
                "fuel tank",
                "tank",
                "leak",
                "go",
                "terrain"
            ]
        );
    }
}
