//! Map updates since the last round, one line per robot: the prompt's map section already
//! holds the current map's relevant part, so the updates say what changed — how many
//! regions, objects and connections each robot added, which objects it found, which nodes
//! and connections it removed (blocked ways), which nodes it changed, and where it is now.
//!
//! The input is `semantic_map::render`'s in-context format (`robot updates:` followed by one
//! call a line), which is what the mission hands the planner.

use std::collections::BTreeMap;

/// What one robot's batches changed.
#[derive(Debug, Clone, Default, PartialEq)]
struct RobotChanges {
    regions: usize,
    /// Objects added, `name (label)` where a label was given.
    objects: Vec<String>,
    connections: usize,
    removed_nodes: Vec<String>,
    removed_connections: Vec<String>,
    changed: Vec<String>,
    location: Option<String>,
    batches: usize,
}

/// The text after `key: ` up to the next `,` or `}`.
fn field<'a>(entry: &'a str, key: &str) -> Option<&'a str> {
    let start = entry.find(&format!("{key}: "))? + key.len() + 2;
    let rest = &entry[start..];
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest[..end].trim())
}

/// The `{...}` entries of a call's arguments.
fn entries(args: &str) -> Vec<&str> {
    args.split("{name: ")
        .skip(1)
        .map(|e| e.split_once('}').map_or(e, |(inside, _)| inside))
        .collect()
}

/// The `[a, b]` pairs of a call's arguments.
fn pairs(args: &str) -> Vec<String> {
    args.split('[')
        .skip(1)
        .filter_map(|p| {
            p.split_once(']')
                .map(|(inside, _)| inside.replace(", ", "-"))
        })
        .collect()
}

fn read_call(call: &str, changes: &mut RobotChanges) {
    let call = call.trim().trim_end_matches(',');
    let Some((verb, args)) = call.split_once('(') else {
        return;
    };
    let args = args.strip_suffix(')').unwrap_or(args);
    match verb {
        "add_nodes" => {
            for e in entries(args) {
                let name = e.split(',').next().unwrap_or(e).trim();
                if field(e, "type") == Some("object") {
                    changes.objects.push(match field(e, "label") {
                        Some(label) => format!("{name} ({label})"),
                        None => name.to_string(),
                    });
                } else {
                    changes.regions += 1;
                }
            }
        }
        "add_connections" => changes.connections += pairs(args).len(),
        "remove_nodes" => changes.removed_nodes.extend(
            args.split(", ")
                .filter(|s| !s.is_empty())
                .map(str::to_string),
        ),
        "remove_connections" => changes.removed_connections.extend(pairs(args)),
        "update_node_attributes" => changes.changed.extend(
            args.split("{name: ")
                .skip(1)
                .map(|e| e.split([',', '}']).next().unwrap_or(e).trim().to_string()),
        ),
        "update_robot_location" => {
            let region = args.split(", robot:").next().unwrap_or(args).trim();
            changes.location = Some(region.to_string());
        }
        _ => {}
    }
}

fn list(names: &[String], n: usize) -> String {
    let mut unique: Vec<&String> = Vec::new();
    for name in names {
        if !unique.contains(&name) {
            unique.push(name);
        }
    }
    let mut text = unique
        .iter()
        .take(n)
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    if unique.len() > n {
        text.push_str(&format!(" (+{})", unique.len() - n));
    }
    text
}

/// The rendered batches summarised per robot (in order of first appearance), naming at most
/// `examples` nodes per kind of change.
pub fn summarise(batches: &[String], examples: usize) -> Vec<String> {
    let mut order: Vec<String> = Vec::new();
    let mut by_robot: BTreeMap<String, RobotChanges> = BTreeMap::new();
    for batch in batches {
        let mut lines = batch.lines();
        let Some(header) = lines.next() else { continue };
        let robot = header
            .strip_suffix(" updates:")
            .unwrap_or(header)
            .to_string();
        if !order.contains(&robot) {
            order.push(robot.clone());
        }
        let changes = by_robot.entry(robot).or_default();
        changes.batches += 1;
        for line in lines {
            read_call(line, changes);
        }
    }
    order
        .iter()
        .filter_map(|robot| {
            let c = by_robot.get(robot)?;
            let mut parts = Vec::new();
            if c.regions > 0 {
                parts.push(format!("+{} regions", c.regions));
            }
            if !c.objects.is_empty() {
                parts.push(format!(
                    "+{} objects: {}",
                    c.objects.len(),
                    list(&c.objects, examples)
                ));
            }
            if c.connections > 0 {
                parts.push(format!("+{} connections", c.connections));
            }
            if !c.removed_nodes.is_empty() {
                parts.push(format!("removed {}", list(&c.removed_nodes, examples)));
            }
            if !c.removed_connections.is_empty() {
                parts.push(format!(
                    "removed connections {}",
                    list(&c.removed_connections, examples)
                ));
            }
            if !c.changed.is_empty() {
                parts.push(format!("updated {}", list(&c.changed, examples)));
            }
            if let Some(at) = &c.location {
                parts.push(format!("now at {at}"));
            }
            if parts.is_empty() {
                parts.push("no changes".into());
            }
            Some(format!(
                "{robot} ({} batches): {}",
                c.batches,
                parts.join("; ")
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use semantic_map::{Connection, DeltaBatch, DeltaOp, Node, render::render_batch};

    #[test]
    fn batches_are_summarised_per_robot() {
        let mut person = Node::object("discovered_person_0", -3.2, 24.2);
        person.label = "injured person".into();
        let a = DeltaBatch::new("jackal_1", 1, 0.0)
            .with(DeltaOp::AddNodes(vec![
                Node::region("ground_9", 1.0, 2.0),
                person,
            ]))
            .with(DeltaOp::AddConnections(vec![
                Connection::new("discovered_person_0", "ground_9"),
                Connection::new("ground_9", "ground_2"),
            ]))
            .with(DeltaOp::RemoveConnections(vec![(
                "ground_2".into(),
                "ground_3".into(),
            )]))
            .with(DeltaOp::UpdateRobotLocation {
                robot: Some("jackal_1".into()),
                region: Some("ground_9".into()),
            });
        let b = DeltaBatch::new("uav_1", 1, 0.0).with(DeltaOp::AddNodes(vec![
            Node::region("road_1", 5.0, 5.0),
            Node::region("road_2", 9.0, 5.0),
        ]));
        let c = DeltaBatch::new("jackal_1", 2, 0.0).with(DeltaOp::NoUpdates);
        let lines = summarise(&[render_batch(&a), render_batch(&b), render_batch(&c)], 4);
        assert_eq!(
            lines,
            [
                "jackal_1 (2 batches): +1 regions; +1 objects: discovered_person_0 (injured person); +2 connections; removed connections ground_2-ground_3; now at ground_9",
                "uav_1 (1 batches): +2 regions",
            ]
        );
    }
}
