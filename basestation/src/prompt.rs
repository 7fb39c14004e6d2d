//! The generation prompt, in our own words: role, team, behaviors (rendered from the
//! catalog), the mapping API, planning rules, the paper's output schema, the mission-relevant
//! part of the map (grounded and named nodes, their neighbourhood, the robots' places and the
//! paths between, summaries of the rest), and what refinement rounds add: the unfinished
//! tasks, the outcomes, the map updates summarised per robot, the validator's feedback. The
//! map section steps down in detail until the call fits [`PROMPT_BUDGET`]. Token counts use
//! tiktoken's `o200k_base` encoding (what current OpenAI-compatible models use) when a server
//! reports none.

use semantic_map::SemanticMap;
use semantic_map::render::format_coord;

mod focus;
mod updates;

pub use focus::{
    DETAILS, Detail, FocusInput, GROUNDING_MIN, Grounding, ground_mission, mission_terms,
    named_nodes, node_text,
};
pub use updates::summarise as summarise_updates;

/// Tokens a generation call's prompt (system and user message) is kept within: the map
/// section steps down through [`DETAILS`] until it fits. What must be there (every node the
/// mission, plan, outcomes and feedback name, the robots' places, the feedback) is never cut.
pub const PROMPT_BUDGET: usize = 2500;

/// Outcome answers of the latest completed tasks that are always quoted in full; older ones
/// are shortened to [`OLD_ANSWER_WORDS`] words when the prompt would exceed its budget.
const RECENT_OUTCOMES: usize = 4;
/// Words an older outcome keeps when the prompt must shrink.
const OLD_ANSWER_WORDS: usize = 20;

/// Everything one generation call says.
#[derive(Clone, Default)]
pub struct PromptInput<'a> {
    /// The user's mission.
    pub mission: &'a str,
    /// The user's team specification.
    pub team: &'a str,
    /// Robot names and where each is now (`jackal_1 at ground_3`).
    pub robots: Vec<String>,
    /// The current map.
    pub map: Option<&'a SemanticMap>,
    /// Where each ground robot is (its region): the map section's paths start here. Empty:
    /// the map's `init_location`.
    pub ground_locations: Vec<String>,
    /// The mission's terms grounded in the map (by the planner's scorer, e.g. MiniLM);
    /// `None`: the builder grounds them by names and descriptions.
    pub grounding: Option<Vec<Grounding>>,
    /// Rendered map updates since the last call (`semantic_map::render`'s in-context format).
    pub updates: Vec<String>,
    /// Outcomes of finished subtasks, one line each.
    pub completed: Vec<String>,
    /// The previous plan's tasks.
    pub previous_tasks: Vec<String>,
    /// Validator feedback on the previous reply.
    pub feedback: Vec<String>,
}

impl std::fmt::Debug for PromptInput<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PromptInput")
            .field("mission", &self.mission)
            .field("robots", &self.robots)
            .field("map_nodes", &self.map.map(SemanticMap::len))
            .field("ground_locations", &self.ground_locations)
            .field("grounding", &self.grounding.as_ref().map(Vec::len))
            .field("updates", &self.updates.len())
            .field("completed", &self.completed.len())
            .field("previous_tasks", &self.previous_tasks.len())
            .field("feedback", &self.feedback)
            .finish()
    }
}

const ROLE: &str = "You allocate tasks to a team of heterogeneous robots. Each round you receive the team, the mission, the semantic graph and updates; you answer with one JSON object (format below). Plans are iterative: after execution you get outcomes and graph changes and extend the plan.";

const RULES: &str = "Rules:
- Ground every mission term in existing graph nodes before tasking; say which node and why. If none fits, explore (ugv_explore_to_coord, uav_explore_to) or map first.
- Only call tasks that are feasible now: the node exists, the robot can reach it, the robot has what the behavior needs. Infeasible tasks come back as feedback: fix or postpone them.
- Specify ugv_type only when the mission needs a platform or a robot's capability (radio, payload, speed, terrain); else omit it.
- Do not call subsumed tasks (inspect and map_region include navigation). Do not repeat finished tasks.
- Put enabling tasks first (comms, clearing access) and express order in dependency_graph as [prior_task, dependent_task] pairs of exact task strings; no cycles.
- Use the UAV for far or unknown areas, not where a ground robot can map.
- Task all robots when useful. Set mission_answer (non-empty) only when the mission is complete, summarising findings.";

const MAPPING_API: &str = "The map section is the graph's part relevant to the mission: node lines (`to`: drivable neighbours, `sees`: objects visible from a region, `seen from`: an object's regions), driving paths from the ground robots, counts of the rest. Map updates since the last round come per robot.";

const OUTPUT: &str = r#"Answer with exactly one JSON object with these fields, in this order:
{"conceptual_checklist": [str], "robot_team": str, "reasoning": str, "relevant_regions": [str], "grounding_explanation": str, "tasking_explaination": str, "relevant_graph": str, "mission_answer": str ("" while planning), "tasks": [call strings, e.g. "ugv_navigate(region_node='ground_3', ugv_type='jackal')"], "dependency_reasoning": str, "dependency_graph": [[prior_task, dependent_task]], "is_extended": bool}"#;

/// The whole map in a compact text form: one line per node with coordinates rounded to
/// 0.1 m, then the edges. The generation prompt carries [`focused_map`] instead.
pub fn compact_map(map: &SemanticMap) -> String {
    let mut out = String::new();
    let node_line = |n: &semantic_map::Node| {
        let mut line = format!(
            "{} ({}, {})",
            n.name,
            format_coord(n.position.x),
            format_coord(n.position.y)
        );
        if let Some(d) = &n.description {
            line.push_str(&format!(" \"{d}\""));
        }
        line.push_str(&focus::attributes_text(n));
        line
    };
    let regions: Vec<String> = map.regions().map(node_line).collect();
    let objects: Vec<String> = map.objects().map(node_line).collect();
    out.push_str(&format!("regions: {}\n", regions.join("; ")));
    out.push_str(&format!(
        "objects: {}\n",
        if objects.is_empty() {
            "none".to_string()
        } else {
            objects.join("; ")
        }
    ));
    let edges: Vec<String> = map
        .region_connections()
        .map(|(k, _)| format!("{}-{}", k.0, k.1))
        .collect();
    out.push_str(&format!("region_connections: {}\n", edges.join(", ")));
    let seen: Vec<String> = map
        .object_connections()
        .map(|(k, _)| format!("{}-{}", k.0, k.1))
        .collect();
    out.push_str(&format!(
        "object_connections: {}\n",
        if seen.is_empty() {
            "none".to_string()
        } else {
            seen.join(", ")
        }
    ));
    if let Some(init) = map.init_location() {
        out.push_str(&format!("init_location: {init}\n"));
    }
    out
}

/// Every node the call's texts name: the mission, the previous plan, the outcomes and the
/// feedback.
fn named_in(input: &PromptInput, map: &SemanticMap) -> Vec<String> {
    let mut named = Vec::new();
    let texts = std::iter::once(input.mission)
        .chain(input.previous_tasks.iter().map(String::as_str))
        .chain(input.completed.iter().map(String::as_str))
        .chain(input.feedback.iter().map(String::as_str));
    for text in texts {
        for n in named_nodes(text, map) {
            if !named.contains(&n) {
                named.push(n);
            }
        }
    }
    named
}

/// What the map section is built around, worked out once per call.
struct Focus {
    named: Vec<String>,
    grounded: Vec<Grounding>,
    coordinates: Vec<(f64, f64)>,
    starts: Vec<String>,
}

impl Focus {
    fn of(input: &PromptInput, map: &SemanticMap) -> Focus {
        Focus {
            named: named_in(input, map),
            grounded: match &input.grounding {
                Some(g) => g.clone(),
                None => ground_mission(input.mission, map, &crate::offline::LexicalSimilarity),
            },
            coordinates: focus::coordinates(input.mission),
            starts: if input.ground_locations.is_empty() {
                map.init_location()
                    .map(str::to_string)
                    .into_iter()
                    .collect()
            } else {
                input.ground_locations.clone()
            },
        }
    }

    fn render(&self, map: &SemanticMap, detail: &Detail) -> String {
        focus::render(
            &FocusInput {
                map,
                named: &self.named,
                grounded: &self.grounded,
                coordinates: &self.coordinates,
                starts: &self.starts,
            },
            detail,
        )
    }
}

/// The mission-relevant part of the map at `detail`: the nodes the mission, plan, outcomes and
/// feedback name, what the mission's terms ground to, the nodes near its coordinates, the
/// robots' places, their neighbourhood, paths and summaries.
pub fn focused_map(input: &PromptInput, map: &SemanticMap, detail: &Detail) -> String {
    Focus::of(input, map).render(map, detail)
}

/// A call by its behavior and target (`ugv_inspect(barrel_1)`): what an outcome line needs to
/// say which task finished (its robot is on the line; the query was the planner's own).
fn short_call(call: &behaviors::BehaviorCall) -> String {
    match (call.target_node(), call.target_coord()) {
        (Some(node), _) => format!("{}({node})", call.name()),
        (None, Some((x, y))) => {
            format!("{}({}, {})", call.name(), format_coord(x), format_coord(y))
        }
        (None, None) => call.to_string(),
    }
}

/// An outcome line (`robot call: succeeded; answer: …`) with its call shortened; a line in
/// another form as it is.
fn compact_outcome(line: &str) -> String {
    let Some((robot, rest)) = line.split_once(' ') else {
        return line.to_string();
    };
    let Some(end) = rest.find("): ") else {
        return line.to_string();
    };
    let (call, tail) = rest.split_at(end + 1);
    match behaviors::BehaviorCall::parse(call) {
        Ok(c) => format!("{robot} {}{tail}", short_call(&c)),
        Err(_) => line.to_string(),
    }
}

/// The first `n` words of `text`, with `…` when it had more.
fn first_words(text: &str, n: usize) -> String {
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.len() <= n {
        text.to_string()
    } else {
        format!("{} …", words[..n].join(" "))
    }
}

/// The system message: role, behaviors, the mapping API, rules, the output schema.
fn system_message() -> String {
    format!(
        "{ROLE}\n\n## Robot behaviors\n{}\n\n## Semantic graph\n{MAPPING_API}\n\n{RULES}\n\n{OUTPUT}",
        behaviors::render_behaviors()
    )
}

/// The user message at `detail`; `shorten` cuts the answers of older outcomes.
fn user_message(
    input: &PromptInput,
    focus: Option<&Focus>,
    detail: &Detail,
    shorten: bool,
) -> String {
    let mut user = format!(
        "<team specification>\n{}\n\n<mission specification>\n{}\n",
        input.team, input.mission
    );
    if !input.robots.is_empty() {
        user.push_str(&format!("\n<robots>\n{}\n", input.robots.join("\n")));
    }
    if let (Some(map), Some(focus)) = (input.map, focus) {
        user.push_str(&format!(
            "\n<semantic graph: the part relevant to the mission>\n{}",
            focus.render(map, detail)
        ));
    }
    // A task with an outcome is listed with it; the previous plan lists the rest.
    let open: Vec<String> = input
        .previous_tasks
        .iter()
        .filter(|t| !input.completed.iter().any(|c| c.contains(t.as_str())))
        .cloned()
        .collect();
    let keep_from = input.completed.len().saturating_sub(RECENT_OUTCOMES);
    let completed: Vec<String> = input
        .completed
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let c = compact_outcome(c);
            if shorten && i < keep_from {
                first_words(&c, OLD_ANSWER_WORDS)
            } else {
                c
            }
        })
        .collect();
    let updates = summarise_updates(&input.updates, detail.examples);
    for (title, lines) in [
        ("previous plan: tasks not finished yet", &open),
        ("completed tasks", &completed),
        ("map updates since the last round", &updates),
        ("feedback on your last answer", &input.feedback),
    ] {
        if !lines.is_empty() {
            user.push_str(&format!("\n<{title}>\n{}\n", lines.join("\n")));
        }
    }
    user
}

/// The system and user messages of one generation call, the user message at the most detail
/// that keeps the call within [`PROMPT_BUDGET`] tokens (the least detail when none does).
pub fn build(input: &PromptInput) -> (String, String) {
    let system = system_message();
    let system_tokens = count_tokens(&system);
    let focus = input.map.map(|map| Focus::of(input, map));
    let mut user = String::new();
    for shorten in [false, true] {
        for detail in &DETAILS {
            user = user_message(input, focus.as_ref(), detail, shorten);
            if system_tokens + count_tokens(&user) <= PROMPT_BUDGET {
                return (system, user);
            }
        }
    }
    (system, user)
}

/// Tokens of a text in the `o200k_base` encoding.
pub fn count_tokens(text: &str) -> usize {
    tiktoken_rs::o200k_base_singleton()
        .encode_ordinary(text)
        .len()
}
