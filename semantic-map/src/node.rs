//! Nodes of the semantic map: regions (traversable places) and objects (semantic entities).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::MapError;

/// What a node is: the paper's two node types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// A traversable place in free space.
    Region,
    /// A semantic entity (car, person, barrel, building…).
    Object,
}

impl NodeKind {
    /// The paper's word for the kind (`region` / `object`).
    pub fn as_str(self) -> &'static str {
        match self {
            NodeKind::Region => "region",
            NodeKind::Object => "object",
        }
    }
}

impl std::fmt::Display for NodeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A position in the local ENU frame, metres. `z` is optional (2D maps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Position {
    /// East, metres.
    pub x: f64,
    /// North, metres.
    pub y: f64,
    /// Up, metres, when known.
    #[serde(default)]
    pub z: Option<f64>,
}

impl Position {
    /// A 2D position.
    pub fn xy(x: f64, y: f64) -> Self {
        Position { x, y, z: None }
    }

    /// Euclidean distance; `z` counts only where both positions have it.
    pub fn distance(&self, other: &Position) -> f64 {
        let dz = match (self.z, other.z) {
            (Some(a), Some(b)) => a - b,
            _ => 0.0,
        };
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2) + dz * dz).sqrt()
    }

    /// Horizontal distance (x, y only).
    pub fn distance_xy(&self, other: &Position) -> f64 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
    }

    /// `true` when every coordinate is a finite number.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_none_or(f64::is_finite)
    }
}

/// An open attribute map: string keys to JSON values, ordered by key.
pub type Attributes = BTreeMap<String, serde_json::Value>;

/// A node of the semantic map, as planners and pipelines see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Unique name (`ground_3`, `discovered_person_0`).
    pub name: String,
    /// Region or object.
    #[serde(rename = "type")]
    pub kind: NodeKind,
    /// ENU position, metres.
    pub position: Position,
    /// Class label (`road`, `person`, `chemical barrel`); derived from the name when not given.
    #[serde(default)]
    pub label: String,
    /// Free-text description (VLM caption, "in rough terrain", "from_uav").
    #[serde(default)]
    pub description: Option<String>,
    /// Open attribute map (string → JSON value).
    #[serde(default, with = "crate::json_attrs")]
    pub attributes: Attributes,
    /// The robot that observed the node, if any (`None` for prior-map nodes).
    #[serde(default)]
    pub robot: Option<String>,
    /// First time the node was seen, seconds.
    #[serde(default)]
    pub first_seen: Option<f64>,
    /// Last time the node was seen, seconds.
    #[serde(default)]
    pub last_seen: Option<f64>,
    /// Detection confidence in [0, 1], for objects.
    #[serde(default)]
    pub confidence: Option<f64>,
}

impl Node {
    /// A region node at (x, y) with the label derived from its name.
    pub fn region(name: impl Into<String>, x: f64, y: f64) -> Self {
        Self::new(name, NodeKind::Region, Position::xy(x, y))
    }

    /// An object node at (x, y) with the label derived from its name.
    pub fn object(name: impl Into<String>, x: f64, y: f64) -> Self {
        Self::new(name, NodeKind::Object, Position::xy(x, y))
    }

    /// A node with no description, attributes, robot or times.
    pub fn new(name: impl Into<String>, kind: NodeKind, position: Position) -> Self {
        let name = name.into();
        let label = label_from_name(&name);
        Node {
            name,
            kind,
            position,
            label,
            description: None,
            attributes: Attributes::new(),
            robot: None,
            first_seen: None,
            last_seen: None,
            confidence: None,
        }
    }

    /// Checks everything a node must satisfy on its own: a valid name, finite numbers,
    /// a confidence in [0, 1], first_seen ≤ last_seen.
    pub fn validate(&self) -> Result<(), MapError> {
        validate_name(&self.name)?;
        if !self.position.is_finite() {
            return Err(MapError::NonFinite {
                name: self.name.clone(),
                field: "position",
            });
        }
        for (field, value) in [
            ("first_seen", self.first_seen),
            ("last_seen", self.last_seen),
            ("confidence", self.confidence),
        ] {
            if value.is_some_and(|v| !v.is_finite()) {
                return Err(MapError::NonFinite {
                    name: self.name.clone(),
                    field,
                });
            }
        }
        if let Some(c) = self.confidence
            && !(0.0..=1.0).contains(&c)
        {
            return Err(MapError::InvalidValue {
                name: self.name.clone(),
                field: "confidence",
                reason: format!("{c} is outside [0, 1]"),
            });
        }
        if let (Some(first), Some(last)) = (self.first_seen, self.last_seen)
            && first > last
        {
            return Err(MapError::InvalidValue {
                name: self.name.clone(),
                field: "first_seen",
                reason: format!("first_seen {first} is after last_seen {last}"),
            });
        }
        Ok(())
    }
}

/// The class label a name implies: `discovered_person_0` → `discovered person`,
/// `building_1` → `building`, `road_2_from_uav` → `road from uav`.
pub fn label_from_name(name: &str) -> String {
    name.split('_')
        .filter(|part| !part.is_empty() && !part.chars().all(|c| c.is_ascii_digit()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Longest accepted node name, bytes.
pub const MAX_NAME_LEN: usize = 256;

/// Node and robot names: non-empty, at most [`MAX_NAME_LEN`] bytes, no whitespace, control
/// characters, quotes, commas or brackets (so the paper's call syntax stays parseable).
pub fn validate_name(name: &str) -> Result<(), MapError> {
    let reason = if name.is_empty() {
        Some("it is empty".to_string())
    } else if name.len() > MAX_NAME_LEN {
        Some(format!(
            "it is {} bytes long (limit {MAX_NAME_LEN})",
            name.len()
        ))
    } else {
        name.chars()
            .find(|c| c.is_whitespace() || c.is_control() || "'\",()[]{}".contains(*c))
            .map(|c| format!("it contains {c:?}"))
    };
    match reason {
        Some(reason) => Err(MapError::InvalidName {
            name: name.to_string(),
            reason,
        }),
        None => Ok(()),
    }
}
