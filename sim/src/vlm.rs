//! The simulated VLM's answer about an object it can see: what the world holds about the
//! object — its label, its description and the attributes relevant to the question — and
//! nothing else. The question only selects attributes; none of its words is copied into the
//! answer, so an answer can carry a word only when the world holds it.
//!
//! Relevance is lexical: an attribute is relevant when a content word of the question and a
//! word of the attribute's name or value share a stem (`damaged` ~ `damage`, `leakage` ~
//! `leaking`, `spills` ~ `spill`). A question that shares no stem with any attribute gets every
//! attribute, as a captioning model describes all it sees when asked something it cannot
//! relate to the scene.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::world::Object;

/// Shortest shared stem that counts as a match when one word's stem is a prefix of the
/// other's (`leak` in `leakage`); shorter stems must be equal.
const MIN_PREFIX_STEM: usize = 4;

/// English function words, which carry no topic of their own.
const FUNCTION_WORDS: [&str; 40] = [
    "the", "and", "any", "are", "for", "has", "have", "had", "does", "did", "there", "this",
    "that", "these", "those", "with", "what", "which", "who", "whom", "how", "its", "was", "were",
    "been", "being", "from", "into", "onto", "about", "than", "then", "they", "them", "their",
    "you", "your", "can", "could", "whether",
];

/// The answer text and the attributes it reports as relevant (empty when the question
/// matched none and every attribute is listed).
#[derive(Debug, Clone, PartialEq)]
pub struct Described {
    /// `label: description. key: value; key: value.`
    pub text: String,
    /// The attributes a word of the question matched.
    pub relevant: BTreeMap<String, Value>,
}

/// What a VLM that sees `object` answers to `query`.
pub fn describe(object: &Object, query: &str) -> Described {
    let asked: Vec<String> = content_words(query).map(|w| stem(&w)).collect();
    let relevant: BTreeMap<String, Value> = object
        .attributes
        .iter()
        .filter(|(k, v)| {
            words_of_attribute(k, v).any(|w| {
                let s = stem(&w);
                asked.iter().any(|a| stems_match(a, &s))
            })
        })
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let shown = if relevant.is_empty() {
        &object.attributes
    } else {
        &relevant
    };
    let mut text = object.label.clone();
    let description = object.description.trim().trim_end_matches('.');
    if !description.is_empty() {
        text += &format!(": {description}");
    }
    text += ".";
    if !shown.is_empty() {
        let listed: Vec<String> = shown
            .iter()
            .map(|(k, v)| format!("{k}: {}", value_text(v)))
            .collect();
        text += &format!(" {}.", listed.join("; "));
    }
    Described { text, relevant }
}

/// An attribute value as the answer prints it (strings without quotes).
pub fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Every word the world holds about `object` (label, description, attribute names and
/// values), lower case.
pub fn fact_words(object: &Object) -> Vec<String> {
    let mut out: Vec<String> = words(&object.label)
        .chain(words(&object.description))
        .collect();
    for (k, v) in &object.attributes {
        out.extend(words_of_attribute(k, v));
    }
    out.sort();
    out.dedup();
    out
}

/// Lower-case alphanumeric words of `text` (`_` and punctuation separate words).
pub fn words(text: &str) -> impl Iterator<Item = String> + '_ {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
}

fn words_of_attribute<'a>(key: &'a str, value: &Value) -> impl Iterator<Item = String> + 'a {
    let value = value_text(value);
    words(key).chain(words(&value).collect::<Vec<_>>())
}

/// Words of a question that carry its topic: longer than two letters, not function words.
fn content_words(query: &str) -> impl Iterator<Item = String> + '_ {
    words(query).filter(|w| w.chars().count() > 2 && !FUNCTION_WORDS.contains(&w.as_str()))
}

/// A crude English stem: one inflectional suffix off a word long enough to keep four
/// letters (`damaged` → `damag`, `leaks` → `leak`).
fn stem(word: &str) -> String {
    for suffix in ["ing", "ed", "es", "s"] {
        if word.len() > suffix.len() + 3 && word.ends_with(suffix) {
            return word[..word.len() - suffix.len()].to_string();
        }
    }
    word.to_string()
}

fn stems_match(a: &str, b: &str) -> bool {
    let (short, long) = if a.len() <= b.len() { (a, b) } else { (b, a) };
    short == long || (short.len() >= MIN_PREFIX_STEM && long.starts_with(short))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_match_inflections_and_derived_forms() {
        assert!(stems_match(&stem("damaged"), &stem("damage")));
        assert!(stems_match(&stem("leakage"), &stem("leaking")));
        assert!(stems_match(&stem("spills"), &stem("spill")));
        assert!(!stems_match(&stem("part"), &stem("parked")));
        assert!(!stems_match(&stem("car"), &stem("cargo")));
    }

    #[test]
    fn function_words_are_not_content() {
        let w: Vec<String> = content_words("Is there any damage to the hull?").collect();
        assert_eq!(w, ["damage", "hull"]);
    }
}
