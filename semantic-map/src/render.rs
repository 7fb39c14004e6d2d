//! Text rendering of deltas in the paper's in-context update format, for the planner prompt:
//!
//! ```text
//! jackal_1 updates:
//!   add_nodes({name: discovered_person_0, type: object, coords: [-3.2, 24.2]}),
//!   add_connections([discovered_person_0, ground_2]),
//!   update_robot_location(ground_3)
//! ```

use std::fmt::Write;

use crate::delta::{DeltaBatch, DeltaOp};
use crate::node::{Node, label_from_name};

/// A coordinate rounded to 0.1 m, without a trailing `.0` (`-3.2`, `123`).
pub fn format_coord(x: f64) -> String {
    let rounded = (x * 10.0).round() / 10.0;
    let text = format!("{rounded:.1}");
    let text = text.strip_suffix(".0").unwrap_or(&text).to_string();
    if text == "-0" { "0".to_string() } else { text }
}

fn node_text(node: &Node) -> String {
    let mut out = format!(
        "{{name: {}, type: {}, coords: [{}, {}]",
        node.name,
        node.kind,
        format_coord(node.position.x),
        format_coord(node.position.y)
    );
    if node.label != label_from_name(&node.name) {
        let _ = write!(out, ", label: {}", node.label);
    }
    if let Some(d) = &node.description {
        let _ = write!(out, ", description: {d}");
    }
    for (key, value) in &node.attributes {
        let _ = write!(out, ", {key}: {}", value_text(value));
    }
    out.push('}');
    out
}

fn value_text(value: &serde_json::Value) -> String {
    match value {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One operation as a call (`add_connections([a, b], [c, d])`).
pub fn render_op(op: &DeltaOp) -> String {
    let args: Vec<String> = match op {
        DeltaOp::AddNodes(nodes) => nodes.iter().map(node_text).collect(),
        DeltaOp::RemoveNodes(names) => names.clone(),
        DeltaOp::AddConnections(cs) => cs.iter().map(|c| format!("[{}, {}]", c.a, c.b)).collect(),
        DeltaOp::RemoveConnections(pairs) => {
            pairs.iter().map(|(a, b)| format!("[{a}, {b}]")).collect()
        }
        DeltaOp::UpdateRobotLocation { robot, region } => {
            let mut arg = region.clone().unwrap_or_else(|| "unknown".to_string());
            if let Some(robot) = robot {
                arg = format!("{arg}, robot: {robot}");
            }
            vec![arg]
        }
        DeltaOp::UpdateNodeAttributes(updates) => updates
            .iter()
            .map(|u| {
                let mut parts = vec![format!("name: {}", u.name)];
                if let Some(p) = u.position {
                    parts.push(format!(
                        "coords: [{}, {}]",
                        format_coord(p.x),
                        format_coord(p.y)
                    ));
                }
                if let Some(l) = &u.label {
                    parts.push(format!("label: {l}"));
                }
                if let Some(d) = &u.description {
                    parts.push(format!("description: {d}"));
                }
                if let Some(c) = u.confidence {
                    parts.push(format!("confidence: {c:.2}"));
                }
                for (key, value) in &u.attributes {
                    let text = value.as_ref().map_or("null".to_string(), value_text);
                    parts.push(format!("{key}: {text}"));
                }
                format!("{{{}}}", parts.join(", "))
            })
            .collect(),
        DeltaOp::NoUpdates => Vec::new(),
    };
    format!("{}({})", op.verb(), args.join(", "))
}

/// A batch as `robot updates:` followed by one indented call per operation.
pub fn render_batch(batch: &DeltaBatch) -> String {
    let calls: Vec<String> = batch.ops.iter().map(render_op).collect();
    let body = if calls.is_empty() {
        "no_updates()".to_string()
    } else {
        calls.join(",\n  ")
    };
    format!("{} updates:\n  {body}", batch.robot)
}

/// Several batches, one block each, separated by blank lines.
pub fn render_batches(batches: &[DeltaBatch]) -> String {
    batches
        .iter()
        .map(render_batch)
        .collect::<Vec<_>>()
        .join("\n\n")
}
