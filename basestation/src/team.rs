//! Team specifications in words ("You have one Boston Dynamics Spot, … The Jackal is equipped
//! with a strong radio.") read into robots with capabilities, speeds and stated traits.

use behaviors::{Capability, Platform, Robot};
use serde::Serialize;
use thiserror::Error;

/// One robot of the team with what the specification says about it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TeamMember {
    /// Name, platform and capabilities.
    pub robot: Robot,
    /// Speed relative to its platform's nominal speed (a "slower" robot gets < 1).
    pub speed_factor: f64,
    /// Radio range in metres when stated ("within a 30 meter radius").
    pub radio_range_m: Option<f64>,
    /// What it carries ("containment package", "care package").
    pub carries: Vec<String>,
    /// The specification's sentences about this robot.
    pub notes: Vec<String>,
}

impl TeamMember {
    /// Speed in m/s for travel-time costs.
    pub fn speed(&self) -> f64 {
        self.robot.platform.nominal_speed() * self.speed_factor
    }
}

/// Why a team specification was not understood.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("team specification: {0}")]
pub struct TeamError(pub String);

const NUMBERS: [(&str, usize); 8] = [
    ("one", 1),
    ("a", 1),
    ("an", 1),
    ("two", 2),
    ("three", 3),
    ("four", 4),
    ("five", 5),
    ("six", 6),
];

fn platform_word(word: &str) -> Option<Platform> {
    let w = word
        .trim_matches(|c: char| !c.is_alphanumeric())
        .to_lowercase();
    let w = w
        .strip_suffix('s')
        .filter(|s| Platform::parse(s).is_some())
        .unwrap_or(&w);
    Platform::parse(w).or_else(|| (w == "drone" || w == "aerial").then_some(Platform::Uav))
}

fn tokens(text: &str) -> Vec<String> {
    text.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .map(|w| {
            w.trim_matches(|c: char| c == '.' || c == ':' || c == '(' || c == ')')
                .to_string()
        })
        .filter(|w| !w.is_empty())
        .collect()
}

/// Reads the roster: platforms with counts, and names when given ("named warty and wanda").
fn roster(text: &str) -> Vec<(Platform, Option<String>)> {
    let mut out: Vec<(Platform, Option<String>)> = Vec::new();
    let first_sentence_end = text.find(". ").map_or(text.len(), |i| i + 1);
    let head = &text[..first_sentence_end];
    let words = tokens(head);
    let lower: Vec<String> = words.iter().map(|w| w.to_lowercase()).collect();
    let mut i = 0;
    while i < words.len() {
        if let Some(platform) = platform_word(&words[i]) {
            // Count: a number word up to three words before ("one Boston Dynamics Spot"),
            // or "(xN)" right after.
            let mut count = 1;
            for back in 1..=3.min(i) {
                if let Some((_, n)) = NUMBERS.iter().find(|(w, _)| *w == lower[i - back]) {
                    count = *n;
                    break;
                }
                if let Ok(n) = lower[i - back].parse::<usize>() {
                    count = n;
                    break;
                }
            }
            if let Some(next) = lower.get(i + 1)
                && let Some(n) = next.strip_prefix('x').and_then(|n| n.parse::<usize>().ok())
            {
                count = n;
            }
            // Names: "robots named warty and wanda".
            let mut names = Vec::new();
            if let Some(at) = lower[i..].iter().position(|w| w == "named") {
                let mut j = i + at + 1;
                while j < words.len() && names.len() < count {
                    if lower[j] != "and" {
                        names.push(words[j].to_lowercase());
                    }
                    j += 1;
                }
                i = j;
            }
            for k in 0..count.min(MAX_PER_PLATFORM) {
                out.push((platform, names.get(k).cloned()));
            }
        }
        i += 1;
    }
    // Robots named anywhere by their platform and number ("jackal_1 carries a radio"), unless
    // the roster already has them (its unnamed robots are `platform_1`, `platform_2`, …).
    for name in tokens(text).iter().filter_map(|w| numbered_name(w)) {
        let (platform, number) = name;
        let unnamed = out
            .iter()
            .filter(|(p, n)| *p == platform && n.is_none())
            .count();
        let spelled = format!("{platform}_{number}");
        let listed = out
            .iter()
            .any(|(_, n)| n.as_deref() == Some(spelled.as_str()));
        if number > unnamed && !listed {
            out.push((platform, Some(spelled)));
        }
    }
    out
}

/// A robot name made of a platform and a number: `spot_1`, `Jackal_2`, `husky3`.
fn numbered_name(word: &str) -> Option<(Platform, usize)> {
    let w = word
        .trim_matches(|c: char| !c.is_alphanumeric())
        .trim_end_matches("'s")
        .to_lowercase();
    let digits = w.trim_start_matches(|c: char| !c.is_ascii_digit());
    let number: usize = digits.parse().ok().filter(|n| *n > 0)?;
    let stem = w[..w.len() - digits.len()].trim_end_matches(['_', '-']);
    let platform = Platform::parse(stem)?;
    Some((platform, number))
}

/// Robots of one platform at most in one mention ("Jackal (x50)"); more are dropped (a
/// guard against absurd counts; the load bench runs 17 of a platform).
const MAX_PER_PLATFORM: usize = 100;

/// Parses a team specification into members named `platform_N` (1-based per platform) unless
/// the text names them.
pub fn parse_team(text: &str) -> Result<Vec<TeamMember>, TeamError> {
    let roster = roster(text);
    if roster.is_empty() {
        return Err(TeamError(format!(
            "no robot platform found in {text:?} (known: jackal, husky, spot, warthog, uav)"
        )));
    }
    let mut members: Vec<TeamMember> = Vec::new();
    for (platform, name) in roster {
        let index = members
            .iter()
            .filter(|m| m.robot.platform == platform)
            .count()
            + 1;
        let name = name.unwrap_or_else(|| format!("{platform}_{index}"));
        members.push(TeamMember {
            robot: Robot::new(name, platform),
            speed_factor: 1.0,
            radio_range_m: None,
            carries: Vec::new(),
            notes: Vec::new(),
        });
    }
    // The roster sentence carries traits too when it names a robot ("jackal_1 carries a
    // long-range radio. spot_1 has a camera.").
    let head_end = text.find(". ").map_or(text.len(), |i| i + 1);
    let traits = if tokens(&text[..head_end])
        .iter()
        .any(|w| numbered_name(w).is_some())
    {
        text
    } else {
        text.find(". ").map_or("", |i| &text[i + 1..])
    };
    for clause in clauses(traits) {
        apply_clause(&mut members, &clause);
    }
    Ok(members)
}

/// Splits the text after the roster into clauses about robots.
fn clauses(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for sentence in text.split(['.', ';']) {
        for part in sentence.split(", while ").flat_map(|p| p.split(" while ")) {
            for piece in part.split(", the ").flat_map(|p| p.split(", and the ")) {
                let piece = piece.trim();
                if !piece.is_empty() {
                    out.push(piece.to_string());
                }
            }
        }
    }
    out
}

/// Which members a clause talks about.
fn subjects(members: &[TeamMember], clause: &str) -> Vec<usize> {
    let lower = clause.to_lowercase();
    let words = tokens(&lower);
    // A robot by name ("warty", "jackal_1").
    // A robot by name ("warty", "jackal_1"): the one named first in the clause.
    let named = words.iter().find_map(|w| {
        let w = w.trim_end_matches("'s");
        members.iter().position(|m| m.robot.name == w)
    });
    if let Some(i) = named {
        return vec![i];
    }
    // "Warthog 3" / "Warthog 3's".
    for (k, w) in words.iter().enumerate() {
        if let Some(platform) = platform_word(w)
            && let Some(n) = words
                .get(k + 1)
                .and_then(|n| n.trim_end_matches("'s").parse::<usize>().ok())
        {
            let of_kind: Vec<usize> = (0..members.len())
                .filter(|&i| members[i].robot.platform == platform)
                .collect();
            return of_kind
                .get(n.wrapping_sub(1))
                .copied()
                .into_iter()
                .collect();
        }
    }
    if words.first().is_some_and(|w| w == "both" || w == "all") {
        return (0..members.len()).collect();
    }
    let platform = words.iter().find_map(|w| platform_word(w));
    let one = words.iter().take(3).any(|w| w == "one");
    match platform {
        Some(p) => {
            let of_kind: Vec<usize> = (0..members.len())
                .filter(|&i| members[i].robot.platform == p)
                .collect();
            if one || of_kind.len() > 1 && words.first().is_some_and(|w| w == "one") {
                of_kind.into_iter().take(1).collect()
            } else {
                of_kind
            }
        }
        None if one => vec![0],
        None => Vec::new(),
    }
}

fn apply_clause(members: &mut [TeamMember], clause: &str) {
    let lower = clause.to_lowercase();
    let who = subjects(members, clause);
    if who.is_empty() {
        return;
    }
    let has = |words: &[&str]| stated(&lower, words) == Some(true);
    let denied = |words: &[&str]| stated(&lower, words) == Some(false);
    let only = lower.contains("only one");
    for &i in &who {
        let member = &mut members[i];
        member.notes.push(clause.trim().to_string());
        let caps = &mut member.robot.capabilities;
        let mut add = |c: Capability| {
            if !caps.contains(&c) {
                caps.push(c);
            }
        };
        for (keys, capability) in CAPABILITY_WORDS {
            if has(keys) {
                add(capability.clone());
            }
        }
        // "The Husky has no radio", "spot_2 cannot traverse rough terrain".
        for (keys, capability) in CAPABILITY_WORDS {
            if denied(keys) {
                caps.retain(|c| c != capability);
            }
        }
        if has(&["fastest", "faster", " fast"]) {
            member.speed_factor = member.speed_factor.max(1.3);
        }
        if has(&["slower", " slow"]) {
            member.speed_factor = member.speed_factor.min(0.6);
        }
        for thing in [
            "containment package",
            "containment device",
            "care package",
            "first aid kit",
            "medical kit",
            "package",
            "supplies",
            "kit",
        ] {
            if has(&[thing])
                && !member
                    .carries
                    .iter()
                    .any(|c| c.contains("package") || c.contains("containment"))
            {
                member.carries.push(thing.to_string());
            }
        }
        if let Some(range) = radio_range(&lower) {
            member.radio_range_m = Some(range);
        }
        if has(&[
            "farther",
            "much higher capacity",
            "strong radio",
            "powerful radio",
            "long-range radio",
            "long range radio",
        ]) {
            member.radio_range_m = Some(member.radio_range_m.unwrap_or(0.0).max(100.0));
        }
    }
    // "Only one of them is equipped with a capable front-end for object detection": the
    // others of that kind lack it.
    if only && has(&["object detection", "scene understanding"]) {
        let chosen = who[0];
        let platform = members[chosen].robot.platform;
        for (i, m) in members.iter_mut().enumerate() {
            if i != chosen && m.robot.platform == platform {
                m.robot.capabilities.retain(|c| *c != Capability::Camera);
            }
        }
    }
}

/// Words that state a capability, with the capability.
const CAPABILITY_WORDS: &[(&[&str], Capability)] = &[
    (&["radio", "relay", "communicat"], Capability::Radio),
    (
        &[
            "payload",
            "package",
            "containment",
            "cargo",
            "supplies",
            "kit",
        ],
        Capability::Payload,
    ),
    (&["speaker", "alarm", "siren"], Capability::Speaker),
    (&["rugged", "rough"], Capability::RoughTerrain),
    (
        &[
            "object detection",
            "scene understanding",
            "semantic mapping",
            "camera",
        ],
        Capability::Camera,
    ),
];

/// Words that deny what follows them within a few words ("has no radio", "does not have a
/// camera", "without a speaker", "cannot traverse rough terrain").
const NEGATIONS: [&str; 9] = [
    "no", "not", "without", "lacks", "lacking", "never", "cannot", "can't", "doesn't",
];

/// Whether a clause states one of `keys`: `Some(true)` when some mention is not denied,
/// `Some(false)` when every mention is (a negation up to three words before it), `None`
/// without a mention.
fn stated(lower: &str, keys: &[&str]) -> Option<bool> {
    let mut found = None;
    for key in keys {
        for (at, _) in lower.match_indices(key) {
            let before: Vec<&str> = lower[..at].split_whitespace().rev().take(3).collect();
            let negated = before.iter().any(|w| {
                NEGATIONS.contains(&w.trim_matches(|c: char| !c.is_alphanumeric() && c != '\''))
            });
            if !negated {
                return Some(true);
            }
            found = Some(false);
        }
    }
    found
}

/// "within a 30 meter radius" / "30 m" → 30.
fn radio_range(lower: &str) -> Option<f64> {
    let words = tokens(lower);
    words.windows(2).find_map(|w| {
        let n = w[0].parse::<f64>().ok()?;
        (w[1].starts_with("meter") || w[1].starts_with("metre") || w[1] == "m").then_some(n)
    })
}
