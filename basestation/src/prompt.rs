//! The generation prompt, in our own words: role, team, behaviors (rendered from the
//! catalog), the mapping API, planning rules, the paper's output schema, a compact map, and
//! the in-context updates and feedback of refinement rounds. Token counts use tiktoken's
//! `o200k_base` encoding (what current OpenAI-compatible models use) when a server reports none.

use semantic_map::SemanticMap;
use semantic_map::render::format_coord;

/// Everything one generation call says.
#[derive(Debug, Clone, Default)]
pub struct PromptInput<'a> {
    /// The user's mission.
    pub mission: &'a str,
    /// The user's team specification.
    pub team: &'a str,
    /// Robot names and where each is now (`jackal_1 at ground_3`).
    pub robots: Vec<String>,
    /// The current map.
    pub map: Option<&'a SemanticMap>,
    /// Rendered map updates since the last call (`semantic_map::render`'s in-context format).
    pub updates: Vec<String>,
    /// Outcomes of finished subtasks, one line each.
    pub completed: Vec<String>,
    /// The previous plan's tasks.
    pub previous_tasks: Vec<String>,
    /// Validator feedback on the previous reply.
    pub feedback: Vec<String>,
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

const MAPPING_API: &str = "Graph updates arrive as calls: add_nodes({name, type, coords, ...}), remove_nodes(names), add_connections([a, b]), remove_connections([a, b]), update_robot_location(region), update_node_attributes({name, ...}), no_updates(). region-region edges are drivable paths; object-region edges mean the object is visible from the region.";

const OUTPUT: &str = r#"Answer with exactly one JSON object with these fields, in this order:
{"conceptual_checklist": [str], "robot_team": str, "reasoning": str, "relevant_regions": [str], "grounding_explanation": str, "tasking_explaination": str, "relevant_graph": str, "mission_answer": str ("" while planning), "tasks": [call strings, e.g. "ugv_navigate(region_node='ground_3', ugv_type='jackal')"], "dependency_reasoning": str, "dependency_graph": [[prior_task, dependent_task]], "is_extended": bool}"#;

/// The map in a compact text form: one line per node with coordinates rounded to 0.1 m,
/// then the edges. About a third of the tokens of the paper's JSON.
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
        for (key, value) in &n.attributes {
            let text = value
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| value.to_string());
            line.push_str(&format!(" {key}={text}"));
        }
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

/// The system and user messages of one generation call.
pub fn build(input: &PromptInput) -> (String, String) {
    let system = format!(
        "{ROLE}\n\n## Robot behaviors\n{}\n\n## Semantic graph\n{MAPPING_API}\n\n{RULES}\n\n{OUTPUT}",
        behaviors::render_behaviors()
    );
    let mut user = format!(
        "<team specification>\n{}\n\n<mission specification>\n{}\n",
        input.team, input.mission
    );
    if !input.robots.is_empty() {
        user.push_str(&format!("\n<robots>\n{}\n", input.robots.join("\n")));
    }
    if let Some(map) = input.map {
        user.push_str(&format!("\n<semantic graph>\n{}", compact_map(map)));
    }
    for (title, lines) in [
        ("previous plan", &input.previous_tasks),
        ("completed tasks", &input.completed),
        ("updates", &input.updates),
        ("feedback on your last answer", &input.feedback),
    ] {
        if !lines.is_empty() {
            user.push_str(&format!("\n<{title}>\n{}\n", lines.join("\n")));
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
