//! Serde for attribute maps: plain JSON in human-readable formats; in compact binary formats
//! (which cannot carry self-describing `serde_json::Value`s) each value travels as JSON text,
//! which also bounds nesting on hostile input (serde_json's recursion limit).

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::node::Attributes;

fn parse<E: serde::de::Error>(key: &str, text: &str) -> Result<serde_json::Value, E> {
    serde_json::from_str(text).map_err(|e| E::custom(format!("attribute \"{key}\": {e}")))
}

/// Serializes an attribute map.
pub fn serialize<S: Serializer>(attributes: &Attributes, serializer: S) -> Result<S::Ok, S::Error> {
    if serializer.is_human_readable() {
        attributes.serialize(serializer)
    } else {
        let wire: Vec<(&String, String)> =
            attributes.iter().map(|(k, v)| (k, v.to_string())).collect();
        wire.serialize(serializer)
    }
}

/// Deserializes an attribute map.
pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Attributes, D::Error> {
    if deserializer.is_human_readable() {
        BTreeMap::deserialize(deserializer)
    } else {
        let wire: Vec<(String, String)> = Vec::deserialize(deserializer)?;
        wire.into_iter()
            .map(|(k, v)| {
                let value = parse(&k, &v)?;
                Ok((k, value))
            })
            .collect()
    }
}

/// The same, for attribute patches in updates (`None` deletes the key; `null` in JSON).
pub mod patch {
    use super::*;

    /// Serializes an attribute patch.
    pub fn serialize<S: Serializer>(
        patch: &BTreeMap<String, Option<serde_json::Value>>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        if serializer.is_human_readable() {
            let plain: BTreeMap<&String, &serde_json::Value> = patch
                .iter()
                .map(|(k, v)| (k, v.as_ref().unwrap_or(&serde_json::Value::Null)))
                .collect();
            plain.serialize(serializer)
        } else {
            let wire: Vec<(&String, Option<String>)> = patch
                .iter()
                .map(|(k, v)| (k, v.as_ref().map(|v| v.to_string())))
                .collect();
            wire.serialize(serializer)
        }
    }

    /// Deserializes an attribute patch.
    pub fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<BTreeMap<String, Option<serde_json::Value>>, D::Error> {
        if deserializer.is_human_readable() {
            let plain: BTreeMap<String, serde_json::Value> = BTreeMap::deserialize(deserializer)?;
            Ok(plain
                .into_iter()
                .map(|(k, v)| (k, (!v.is_null()).then_some(v)))
                .collect())
        } else {
            let wire: Vec<(String, Option<String>)> = Vec::deserialize(deserializer)?;
            wire.into_iter()
                .map(|(k, v)| {
                    let value = v.map(|v| parse(&k, &v)).transpose()?;
                    Ok((k, value))
                })
                .collect()
        }
    }
}
