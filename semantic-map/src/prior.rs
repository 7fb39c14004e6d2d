//! Prior-map JSON in the paper's format (`objects`, `regions`, `object_connections`,
//! `region_connections`, `init_location`), read leniently as real deployments wrote it and
//! written back in the same format. This is also the project's map file format: extra node
//! fields (`label`, `description`, `attributes`, `robot`, times, `confidence`), a third
//! element on connections for edge attributes, and `robot_locations` extend it.

use serde_json::{Map, Value, json};
use thiserror::Error;

use crate::delta::Connection;
use crate::error::MapError;
use crate::map::{EdgeKind, SemanticMap};
use crate::node::{Attributes, Node, NodeKind, Position, label_from_name};

/// Why a prior-map file was refused, naming the entry (`region_connections[3]: unknown node
/// "sidewalk_9"`). A refused file yields no map.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{path}: {message}")]
pub struct PriorMapError {
    /// Where in the document (`regions[2].coords[1]`, or `(file)`).
    pub path: String,
    /// What is wrong there.
    pub message: String,
}

fn err(path: impl Into<String>, message: impl Into<String>) -> PriorMapError {
    PriorMapError {
        path: path.into(),
        message: message.into(),
    }
}

/// Top-level keys of a prior-map file; `about` is a note for people (where the map comes
/// from, what was added to it) and is not read into the map.
const TOP_KEYS: [&str; 9] = [
    "about",
    "objects",
    "regions",
    "object_connections",
    "region_connections",
    "init_location",
    "current_location",
    "robot_location",
    "robot_locations",
];

const NODE_KEYS: [&str; 10] = [
    "name",
    "confidence",
    "coords",
    "type",
    "label",
    "description",
    "attributes",
    "robot",
    "first_seen",
    "last_seen",
];

/// Parses prior-map JSON text.
pub fn parse_prior_map(text: &str) -> Result<SemanticMap, PriorMapError> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        err(
            "(file)",
            format!(
                "not valid JSON at line {} column {}: {e}",
                e.line(),
                e.column()
            ),
        )
    })?;
    prior_map_from_value(&value)
}

/// Builds a map from a parsed prior-map JSON value.
pub fn prior_map_from_value(value: &Value) -> Result<SemanticMap, PriorMapError> {
    let top = value.as_object().ok_or_else(|| {
        err(
            "(file)",
            format!("expected a JSON object, found {}", type_name(value)),
        )
    })?;
    for key in top.keys() {
        if !TOP_KEYS.contains(&key.as_str()) {
            return Err(err(
                key.as_str(),
                format!("unknown key (expected one of {})", TOP_KEYS.join(", ")),
            ));
        }
    }
    if !top.contains_key("regions") {
        return Err(err("(file)", "missing \"regions\""));
    }
    let mut map = SemanticMap::new();
    for (field, kind) in [("regions", NodeKind::Region), ("objects", NodeKind::Object)] {
        for (i, entry) in list(top, field)?.iter().enumerate() {
            let path = format!("{field}[{i}]");
            let node = parse_node(entry, kind, &path)?;
            map.insert_prior_node(node)
                .map_err(|e| err(&path, map_error_text(e)))?;
        }
    }
    for field in ["region_connections", "object_connections"] {
        let mut seen = std::collections::BTreeMap::new();
        for (i, entry) in list(top, field)?.iter().enumerate() {
            let path = format!("{field}[{i}]");
            let connection = parse_connection(entry, &path)?;
            for name in [&connection.a, &connection.b] {
                if !map.contains(name) {
                    return Err(err(&path, format!("unknown node \"{name}\"")));
                }
            }
            let (key, kind) = map
                .edge_key(&connection.a, &connection.b)
                .map_err(|e| err(&path, map_error_text(e)))?;
            let expected = if field == "region_connections" {
                EdgeKind::Traversable
            } else {
                EdgeKind::Visibility
            };
            if kind != expected {
                let message = match expected {
                    EdgeKind::Traversable => format!(
                        "\"{}\"–\"{}\" joins an object and a region; it belongs in object_connections",
                        connection.a, connection.b
                    ),
                    EdgeKind::Visibility => format!(
                        "\"{}\"–\"{}\" joins two regions; it belongs in region_connections",
                        connection.a, connection.b
                    ),
                };
                return Err(err(&path, message));
            }
            if let Some(first) = seen.insert(key, i) {
                return Err(err(
                    &path,
                    format!(
                        "connection \"{}\"–\"{}\" is listed twice (also {field}[{first}])",
                        connection.a, connection.b
                    ),
                ));
            }
            map.insert_prior_edge(&connection)
                .map_err(|e| err(&path, map_error_text(e)))?;
        }
    }
    let mut init = None;
    for key in ["init_location", "current_location", "robot_location"] {
        let Some(value) = top.get(key) else { continue };
        if value.is_null() {
            continue;
        }
        let region = value.as_str().ok_or_else(|| {
            err(
                key,
                format!("expected a region name, found {}", type_name(value)),
            )
        })?;
        if let Some((other, previous)) = &init
            && previous != region
        {
            return Err(err(
                key,
                format!("\"{region}\" disagrees with {other} \"{previous}\""),
            ));
        }
        map.set_init_location(Some(region))
            .map_err(|e| err(key, map_error_text(e)))?;
        init = Some((key, region.to_string()));
    }
    if let Some(value) = top.get("robot_locations") {
        let robots = value.as_object().ok_or_else(|| {
            err(
                "robot_locations",
                format!("expected an object, found {}", type_name(value)),
            )
        })?;
        for (robot, region) in robots {
            let path = format!("robot_locations.{robot}");
            let region = region.as_str().ok_or_else(|| {
                err(
                    &path,
                    format!("expected a region name, found {}", type_name(region)),
                )
            })?;
            map.insert_prior_robot_location(robot, region)
                .map_err(|e| err(&path, map_error_text(e)))?;
        }
    }
    Ok(map)
}

fn map_error_text(error: MapError) -> String {
    error.to_string()
}

fn list<'a>(top: &'a Map<String, Value>, field: &str) -> Result<&'a [Value], PriorMapError> {
    match top.get(field) {
        None | Some(Value::Null) => Ok(&[]),
        Some(Value::Array(items)) => Ok(items),
        Some(other) => Err(err(
            field,
            format!("expected a list, found {}", type_name(other)),
        )),
    }
}

fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// A number, or a string holding one (real files write `"-3"`); must be finite.
fn number(value: &Value, path: &str) -> Result<f64, PriorMapError> {
    let x = match value {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
    .ok_or_else(|| {
        err(
            path,
            format!("expected a number, found {}", describe(value)),
        )
    })?;
    if !x.is_finite() {
        return Err(err(path, format!("{x} is not a finite number")));
    }
    Ok(x)
}

fn describe(value: &Value) -> String {
    match value {
        Value::String(s) => format!("the string {s:?}"),
        other => type_name(other).to_string(),
    }
}

fn optional_number(
    entry: &Map<String, Value>,
    key: &str,
    path: &str,
) -> Result<Option<f64>, PriorMapError> {
    match entry.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => number(v, &format!("{path}.{key}")).map(Some),
    }
}

fn optional_string(
    entry: &Map<String, Value>,
    key: &str,
    path: &str,
) -> Result<Option<String>, PriorMapError> {
    match entry.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(other) => Err(err(
            format!("{path}.{key}"),
            format!("expected a string, found {}", type_name(other)),
        )),
    }
}

fn parse_node(entry: &Value, kind: NodeKind, path: &str) -> Result<Node, PriorMapError> {
    let entry = entry.as_object().ok_or_else(|| {
        err(
            path,
            format!("expected an object, found {}", type_name(entry)),
        )
    })?;
    let name = match entry.get("name") {
        Some(Value::String(s)) => s.clone(),
        Some(other) => {
            return Err(err(
                format!("{path}.name"),
                format!("expected a string, found {}", type_name(other)),
            ));
        }
        None => return Err(err(path, "missing \"name\"")),
    };
    let coords = match entry.get("coords") {
        Some(Value::Array(items)) => items,
        Some(other) => {
            return Err(err(
                format!("{path}.coords"),
                format!("expected [x, y] or [x, y, z], found {}", type_name(other)),
            ));
        }
        None => return Err(err(path, format!("node \"{name}\": missing \"coords\""))),
    };
    if !(2..=3).contains(&coords.len()) {
        return Err(err(
            format!("{path}.coords"),
            format!(
                "expected [x, y] or [x, y, z], found {} numbers",
                coords.len()
            ),
        ));
    }
    let c = |i: usize| number(&coords[i], &format!("{path}.coords[{i}]"));
    let position = Position {
        x: c(0)?,
        y: c(1)?,
        z: if coords.len() == 3 { Some(c(2)?) } else { None },
    };
    if let Some(t) = entry.get("type")
        && t.as_str() != Some(kind.as_str())
    {
        return Err(err(
            format!("{path}.type"),
            format!(
                "node \"{name}\" is listed as {} but has type {t}",
                kind.as_str()
            ),
        ));
    }
    let mut attributes = match entry.get("attributes") {
        None | Some(Value::Null) => Attributes::new(),
        Some(Value::Object(m)) => m.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
        Some(other) => {
            return Err(err(
                format!("{path}.attributes"),
                format!("expected an object, found {}", type_name(other)),
            ));
        }
    };
    // Fields this format does not name are kept as attributes rather than dropped.
    for (key, value) in entry {
        if !NODE_KEYS.contains(&key.as_str()) {
            attributes.insert(key.clone(), value.clone());
        }
    }
    let mut node = Node::new(name, kind, position);
    if let Some(label) = optional_string(entry, "label", path)? {
        node.label = label;
    }
    node.description = optional_string(entry, "description", path)?;
    node.robot = optional_string(entry, "robot", path)?;
    node.first_seen = optional_number(entry, "first_seen", path)?;
    node.last_seen = optional_number(entry, "last_seen", path)?;
    node.confidence = optional_number(entry, "confidence", path)?;
    node.attributes = attributes;
    node.validate().map_err(|e| err(path, e.to_string()))?;
    Ok(node)
}

fn parse_connection(entry: &Value, path: &str) -> Result<Connection, PriorMapError> {
    let items = entry.as_array().ok_or_else(|| {
        err(
            path,
            format!(
                "expected [\"node_a\", \"node_b\"], found {}",
                type_name(entry)
            ),
        )
    })?;
    if !(2..=3).contains(&items.len()) {
        return Err(err(
            path,
            format!(
                "expected [\"node_a\", \"node_b\"], found {} elements",
                items.len()
            ),
        ));
    }
    let name = |i: usize| {
        items[i].as_str().map(str::to_string).ok_or_else(|| {
            err(
                format!("{path}[{i}]"),
                format!("expected a node name, found {}", type_name(&items[i])),
            )
        })
    };
    let mut connection = Connection::new(name(0)?, name(1)?);
    if let Some(attrs) = items.get(2) {
        let attrs = attrs.as_object().ok_or_else(|| {
            err(
                format!("{path}[2]"),
                format!("expected edge attributes, found {}", type_name(attrs)),
            )
        })?;
        let attr_path = format!("{path}[2]");
        connection.length = optional_number(attrs, "length", &attr_path)?;
        connection.cost = optional_number(attrs, "cost", &attr_path)?;
        connection.terrain = optional_string(attrs, "terrain", &attr_path)?;
        for (field, value) in [("length", connection.length), ("cost", connection.cost)] {
            if value.is_some_and(|x| x < 0.0) {
                return Err(err(format!("{attr_path}.{field}"), "must not be negative"));
            }
        }
    }
    Ok(connection)
}

/// The map as prior-map JSON (paper format plus this project's extensions).
pub fn prior_map_to_value(map: &SemanticMap) -> Value {
    let node_json = |node: &Node| {
        let mut out = Map::new();
        out.insert("name".into(), json!(node.name));
        let mut coords = vec![json!(node.position.x), json!(node.position.y)];
        if let Some(z) = node.position.z {
            coords.push(json!(z));
        }
        out.insert("coords".into(), Value::Array(coords));
        if node.label != label_from_name(&node.name) {
            out.insert("label".into(), json!(node.label));
        }
        if let Some(d) = &node.description {
            out.insert("description".into(), json!(d));
        }
        if !node.attributes.is_empty() {
            out.insert("attributes".into(), json!(node.attributes));
        }
        if let Some(r) = &node.robot {
            out.insert("robot".into(), json!(r));
        }
        for (key, value) in [
            ("first_seen", node.first_seen),
            ("last_seen", node.last_seen),
            ("confidence", node.confidence),
        ] {
            if let Some(v) = value {
                out.insert(key.into(), json!(v));
            }
        }
        Value::Object(out)
    };
    let edge_json = |key: &(String, String), edge: &crate::map::Edge| {
        let mut pair = vec![json!(key.0), json!(key.1)];
        let mut attrs = Map::new();
        if let Some(l) = edge.length {
            attrs.insert("length".into(), json!(l));
        }
        if let Some(c) = edge.cost {
            attrs.insert("cost".into(), json!(c));
        }
        if let Some(t) = &edge.terrain {
            attrs.insert("terrain".into(), json!(t));
        }
        if !attrs.is_empty() {
            pair.push(Value::Object(attrs));
        }
        Value::Array(pair)
    };
    let mut out = Map::new();
    out.insert("objects".into(), map.objects().map(node_json).collect());
    out.insert("regions".into(), map.regions().map(node_json).collect());
    out.insert(
        "object_connections".into(),
        map.object_connections()
            .map(|(k, e)| edge_json(k, e))
            .collect(),
    );
    out.insert(
        "region_connections".into(),
        map.region_connections()
            .map(|(k, e)| edge_json(k, e))
            .collect(),
    );
    if let Some(init) = map.init_location() {
        out.insert("init_location".into(), json!(init));
    }
    let robots: Map<String, Value> = map
        .robot_locations()
        .into_iter()
        .filter_map(|(robot, region)| Some((robot.to_string(), json!(region?))))
        .collect();
    if !robots.is_empty() {
        out.insert("robot_locations".into(), Value::Object(robots));
    }
    Value::Object(out)
}

/// The map as pretty-printed prior-map JSON text.
pub fn write_prior_map(map: &SemanticMap) -> String {
    serde_json::to_string_pretty(&prior_map_to_value(map)).expect("a JSON value always prints")
}

/// Reads a prior-map file; the error names the file and the entry.
pub fn read_prior_map_file(path: &std::path::Path) -> Result<SemanticMap, PriorMapError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| err(path.display().to_string(), format!("cannot read: {e}")))?;
    parse_prior_map(&text).map_err(|e| PriorMapError {
        path: format!("{}: {}", path.display(), e.path),
        message: e.message,
    })
}
