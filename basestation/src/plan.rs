//! The planner's output (the paper's JSON schema) parsed into typed subtasks and a dependency
//! DAG; every problem becomes feedback text for the next generation call.

use std::collections::BTreeMap;

use behaviors::BehaviorCall;
use serde::{Deserialize, Serialize};

/// The paper's output schema (listing "Planning instructions"), all fields.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlannerOutput {
    /// 3–7 planning steps.
    #[serde(default)]
    pub conceptual_checklist: Vec<String>,
    /// Summary of robots and abilities.
    #[serde(default)]
    pub robot_team: String,
    /// Rationale.
    #[serde(default)]
    pub reasoning: String,
    /// Mission-relevant regions, most relevant first.
    #[serde(default)]
    pub relevant_regions: Vec<String>,
    /// How mission terms were grounded to nodes.
    #[serde(default)]
    pub grounding_explanation: String,
    /// Why robots were tasked so (the paper's spelling).
    #[serde(default, alias = "tasking_explanation")]
    pub tasking_explaination: String,
    /// Relevant portions of the graph.
    #[serde(default)]
    pub relevant_graph: serde_json::Value,
    /// Final answer; non-empty ends the mission.
    #[serde(default)]
    pub mission_answer: String,
    /// Call strings.
    #[serde(default)]
    pub tasks: Vec<String>,
    /// Why the dependencies.
    #[serde(default)]
    pub dependency_reasoning: String,
    /// ["prior_task", "dependent_task"] pairs of task strings.
    #[serde(default)]
    pub dependency_graph: Vec<Vec<String>>,
    /// Whether the plan extends the previous one.
    #[serde(default)]
    pub is_extended: bool,
}

/// A parsed plan: subtasks and edges between them (indices into `tasks`).
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The subtasks, in the planner's order.
    pub tasks: Vec<BehaviorCall>,
    /// (prior, dependent) pairs.
    pub dependencies: Vec<(usize, usize)>,
    /// The mission answer, if the planner gave one.
    pub mission_answer: Option<String>,
}

impl Plan {
    /// Subtasks whose prerequisites are all in `done`, and not done themselves.
    pub fn ready(&self, done: &[bool]) -> Vec<usize> {
        (0..self.tasks.len())
            .filter(|&t| !done.get(t).copied().unwrap_or(false))
            .filter(|&t| {
                self.dependencies
                    .iter()
                    .filter(|(_, d)| *d == t)
                    .all(|(p, _)| done.get(*p).copied().unwrap_or(false))
            })
            .collect()
    }

    /// The canonical call strings.
    pub fn task_strings(&self) -> Vec<String> {
        self.tasks.iter().map(ToString::to_string).collect()
    }
}

/// The JSON text of a model reply: the inside of its first fenced block that holds JSON
/// (```` ```json ```` or a bare fence around an object), else the whole reply.
fn fenced_json(reply: &str) -> &str {
    let mut rest = reply;
    while let Some(open) = rest.find("```") {
        let after = &rest[open + 3..];
        let body = after
            .strip_prefix("json")
            .or_else(|| after.strip_prefix("JSON"))
            .unwrap_or(after);
        let body = match body.find("```") {
            Some(close) => &body[..close],
            None => body,
        };
        if body.trim_start().starts_with(['{', '[']) {
            return body;
        }
        match after.find("```") {
            Some(close) => rest = &after[close + 3..],
            None => break,
        }
    }
    reply
}

/// The first complete JSON value of `text`, from its first `{` or `[` to where that value
/// ends (prose after it, braces included, is not read). `Ok(None)`: no `{` or `[` at all.
fn first_json_value(text: &str) -> Result<Option<&str>, serde_json::Error> {
    let Some(start) = text.find(['{', '[']) else {
        return Ok(None);
    };
    let mut values =
        serde_json::Deserializer::from_str(&text[start..]).into_iter::<serde::de::IgnoredAny>();
    match values.next() {
        Some(Ok(_)) => Ok(Some(&text[start..start + values.byte_offset()])),
        Some(Err(e)) => Err(e),
        None => Ok(None),
    }
}

/// Parses a planner reply into a plan, or the feedback explaining every problem found.
pub fn parse_reply(reply: &str) -> Result<(PlannerOutput, Plan), Vec<String>> {
    let not_json = |e: serde_json::Error| {
        vec![format!(
            "the reply is not valid JSON for the output format (line {} column {} of its JSON: {e}); return the full JSON object again",
            e.line(),
            e.column()
        )]
    };
    let body = match first_json_value(fenced_json(reply)) {
        Ok(Some(body)) => body,
        Ok(None) => {
            return Err(vec![
                "the reply holds no JSON object; answer with a single JSON object following the output format".to_string(),
            ]);
        }
        Err(e) => return Err(not_json(e)),
    };
    if !body.starts_with('{') {
        return Err(vec![
            "the reply's JSON is an array, not an object; answer with a single JSON object following the output format".to_string(),
        ]);
    }
    let output: PlannerOutput = serde_json::from_str(body).map_err(not_json)?;
    let plan = plan_from_output(&output)?;
    Ok((output, plan))
}

/// Builds the typed plan from the schema fields: parses each task and the dependency pairs,
/// and rejects cycles.
pub fn plan_from_output(output: &PlannerOutput) -> Result<Plan, Vec<String>> {
    let mut feedback = Vec::new();
    let mut tasks = Vec::new();
    let mut index: BTreeMap<String, usize> = BTreeMap::new();
    for (i, text) in output.tasks.iter().enumerate() {
        match BehaviorCall::parse(text) {
            Ok(call) => {
                let canonical = call.to_string();
                if index.contains_key(&canonical) {
                    feedback.push(format!(
                        "tasks[{i}] `{text}` repeats an earlier task; list each task once"
                    ));
                    continue;
                }
                index.insert(text.trim().to_string(), tasks.len());
                index.insert(canonical, tasks.len());
                tasks.push(call);
            }
            Err(e) => feedback.push(format!("tasks[{i}]: {e}")),
        }
    }
    let mut dependencies = Vec::new();
    for (i, pair) in output.dependency_graph.iter().enumerate() {
        if pair.len() != 2 {
            feedback.push(format!("dependency_graph[{i}] must be [\"prior_task\", \"dependent_task\"], found {} strings", pair.len()));
            continue;
        }
        let lookup = |text: &str| {
            index.get(text.trim()).copied().or_else(|| {
                BehaviorCall::parse(text)
                    .ok()
                    .and_then(|c| index.get(&c.to_string()).copied())
            })
        };
        match (lookup(&pair[0]), lookup(&pair[1])) {
            (Some(a), Some(b)) if a == b => feedback.push(format!(
                "dependency_graph[{i}] makes `{}` depend on itself",
                pair[0]
            )),
            (Some(a), Some(b)) => dependencies.push((a, b)),
            (None, _) => feedback.push(format!(
                "dependency_graph[{i}] names `{}`, which is not one of the tasks",
                pair[0]
            )),
            (_, None) => feedback.push(format!(
                "dependency_graph[{i}] names `{}`, which is not one of the tasks",
                pair[1]
            )),
        }
    }
    if let Some(cycle) = find_cycle(tasks.len(), &dependencies) {
        let names: Vec<String> = cycle.iter().map(|&t| tasks[t].to_string()).collect();
        feedback.push(format!(
            "dependency_graph has a cycle: {}; dependencies must form a DAG",
            names.join(" -> ")
        ));
    }
    if !feedback.is_empty() {
        return Err(feedback);
    }
    let answer = output.mission_answer.trim();
    Ok(Plan {
        tasks,
        dependencies,
        mission_answer: (!answer.is_empty()).then(|| answer.to_string()),
    })
}

/// A cycle in the dependency edges, as task indices (first repeated at the end), if any.
pub fn find_cycle(n: usize, edges: &[(usize, usize)]) -> Option<Vec<usize>> {
    let mut next: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in edges {
        next[a].push(b);
    }
    // 0 = unvisited, 1 = on the stack, 2 = done.
    let mut state = vec![0u8; n];
    let mut stack: Vec<usize> = Vec::new();
    fn visit(
        v: usize,
        next: &[Vec<usize>],
        state: &mut [u8],
        stack: &mut Vec<usize>,
    ) -> Option<Vec<usize>> {
        state[v] = 1;
        stack.push(v);
        for &w in &next[v] {
            if state[w] == 1 {
                let from = stack.iter().position(|&x| x == w).expect("on the stack");
                let mut cycle = stack[from..].to_vec();
                cycle.push(w);
                return Some(cycle);
            }
            if state[w] == 0
                && let Some(cycle) = visit(w, next, state, stack)
            {
                return Some(cycle);
            }
        }
        stack.pop();
        state[v] = 2;
        None
    }
    (0..n).find_map(|v| {
        if state[v] == 0 {
            visit(v, &next, &mut state, &mut stack)
        } else {
            None
        }
    })
}
