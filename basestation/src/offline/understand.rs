//! What a mission asks, clause by clause: the mission split into sentences and clauses
//! ("then", "after that", "once" give order), each clause's action read from its verb or its
//! question form (or, failing both, by similarity to short descriptions of the actions), the
//! robot it names, and its noun phrases with the preposition that introduces them. Grounding
//! the phrases in map nodes is the planner's (`super::clauses`); this module reads words only.

use behaviors::Platform;

use super::Similarity;

/// What a clause asks the team to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Look at an object and say what it shows (inspect, check, look at, "is … ?").
    Inspect,
    /// Map or explore an area (survey, map, search, explore).
    Survey,
    /// Go to a place and stay (go, station, park, wait, block, report to).
    Navigate,
    /// Relay communications (relay, establish comms, radio).
    Relay,
    /// Bring what a robot carries to a place or object (deliver, bring, carry).
    Deliver,
    /// Collect an object (obtain, pick up, fetch).
    Pickup,
    /// Find something that may not be in the map yet (find, locate, look for).
    Find,
    /// Look from above: the UAV (fly, from above, overhead).
    Fly,
    /// A statement of the situation, not a request ("Workers smelled diesel near the dock").
    Context,
}

impl Action {
    /// Short descriptions the clause is compared with when its verb is not one the planner
    /// knows (by meaning, with a text embedder).
    const DESCRIPTIONS: [(Action, &'static str); 8] = [
        (
            Action::Inspect,
            "inspect, check or look at an object and describe its condition",
        ),
        (
            Action::Survey,
            "survey, map, search or explore an area of the site",
        ),
        (
            Action::Navigate,
            "go to a place and stay there, park, wait or block the way",
        ),
        (Action::Relay, "relay radio communications between places"),
        (
            Action::Deliver,
            "deliver, bring or carry supplies to a place",
        ),
        (Action::Pickup, "pick up, collect or fetch an item"),
        (Action::Find, "find or locate something that is missing"),
        (Action::Fly, "fly over an area and look from above"),
    ];

    /// Lower-case name for explanations.
    pub fn as_str(&self) -> &'static str {
        match self {
            Action::Inspect => "inspect",
            Action::Survey => "survey",
            Action::Navigate => "navigate",
            Action::Relay => "relay",
            Action::Deliver => "deliver",
            Action::Pickup => "pick up",
            Action::Find => "find",
            Action::Fly => "fly",
            Action::Context => "context",
        }
    }
}

/// A noun phrase of a clause: its content words and the preposition before it.
#[derive(Debug, Clone, PartialEq)]
pub struct Phrase {
    /// "to", "at", "between", … (`None`: the clause's direct object or subject).
    pub prep: Option<String>,
    /// Content words, lower case, in order ("front of factory").
    pub text: String,
    /// Only generic words of place ("the area", "two regions", "the northmost part").
    pub spatial: bool,
    /// A pronoun stood here ("it", "them", "there"): the phrase refers to earlier targets.
    pub pronoun: bool,
}

/// One clause of the mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Clause {
    /// The clause's words as written (trimmed).
    pub text: String,
    /// What it asks.
    pub action: Action,
    /// Why that action, in words ("verb 'check'", "question form").
    pub why: String,
    /// Asked as a question ("Is the water pump still running?").
    pub question: bool,
    /// Its noun phrases.
    pub phrases: Vec<Phrase>,
    /// Ordered after the clause before it ("then", "after that", "once … ,").
    pub after_previous: bool,
    /// A robot the clause names ("have spot_1 look at …", "use the Spot to …"), as written.
    pub robot: Option<String>,
    /// Index of its sentence.
    pub sentence: usize,
    /// A count it states ("two regions").
    pub count: Option<usize>,
}

impl Clause {
    /// Compass words of the clause's spatial phrases: "north", "south", "east", "west",
    /// "central".
    pub fn compass(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        for w in self
            .text
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
        {
            let dir = match w {
                "north" | "northern" | "northmost" | "northernmost" => "north",
                "south" | "southern" | "southmost" | "southernmost" => "south",
                "east" | "eastern" | "eastmost" | "easternmost" => "east",
                "west" | "western" | "westmost" | "westernmost" => "west",
                "central" | "centre" | "center" | "middle" => "central",
                _ => continue,
            };
            if !out.contains(&dir) {
                out.push(dir);
            }
        }
        out
    }

    /// The clause asks to look from above ("from above", "overhead", "aerial").
    pub fn from_above(&self) -> bool {
        Clause::from_above_text(&self.text)
    }

    /// The clause is about what the UAV discovers ("map UAV-discovered regions").
    pub fn about_uav_findings(&self) -> bool {
        let lower = self.text.to_lowercase();
        ["uav", "drone", "aerial"].iter().any(|w| lower.contains(w))
            && ["discover", "found", "spotted", "detected", "seen"]
                .iter()
                .any(|w| lower.contains(w))
    }
}

/// Verbs by the action they ask for (base forms; [`base`] strips inflections). "report",
/// "take", "look", "search", "find" and "set" depend on the words after them.
const VERBS: &[(Action, &[&str])] = &[
    (
        Action::Inspect,
        &[
            "inspect",
            "check",
            "examine",
            "see",
            "verify",
            "assess",
            "investigate",
            "confirm",
            "observe",
            "describe",
            "tell",
            "count",
            "identify",
            "read",
            "determine",
            "evaluate",
            "diagnose",
            "test",
            "measure",
            "photograph",
            "review",
            "look",
        ],
    ),
    (
        Action::Survey,
        &[
            "survey", "map", "explore", "scan", "sweep", "patrol", "cover", "triage", "chart",
            "search", "mapping",
        ],
    ),
    (
        Action::Navigate,
        &[
            "go",
            "drive",
            "move",
            "station",
            "park",
            "wait",
            "block",
            "guard",
            "stand",
            "head",
            "return",
            "watch",
            "prevent",
            "stop",
            "hold",
            "secure",
            "close",
            "stay",
            "position",
            "meet",
            "keep",
            "protect",
            "cordon",
            "seal",
            "barricade",
            "travel",
            "proceed",
        ],
    ),
    (
        Action::Relay,
        &[
            "relay",
            "reestablish",
            "re-establish",
            "establish",
            "restore",
            "provide",
            "extend",
            "connect",
            "bridge",
        ],
    ),
    (
        Action::Deliver,
        &["deliver", "bring", "carry", "supply", "transport", "drop"],
    ),
    (
        Action::Pickup,
        &[
            "obtain", "pick", "pickup", "collect", "fetch", "retrieve", "grab",
        ],
    ),
    (Action::Find, &["find", "locate", "seek", "hunt"]),
    (Action::Fly, &["fly", "hover"]),
];

/// Words of communication: a relay verb asks for a relay only with one of them.
const COMMS: &[&str] = &[
    "comms",
    "communication",
    "communications",
    "radio",
    "relay",
    "signal",
    "connectivity",
    "network",
    "link",
    "coverage",
    "connection",
];

/// Words that open a request without being its verb ("also", "please", "then", …).
const FILLERS: &[&str] = &[
    ",",
    "also",
    "then",
    "and",
    "please",
    "first",
    "next",
    "finally",
    "now",
    "afterwards",
    "so",
    "just",
    "quickly",
    "immediately",
    "help",
    "try",
    "kindly",
    "additionally",
    "lastly",
    "meanwhile",
    "you",
    "should",
    "must",
    "need",
    "to",
    "we",
    "i",
    "want",
    "would",
    "like",
    "can",
];

/// Verbs that hand a request to a robot ("have spot_1 look …", "use the Spot to map …").
const COMMANDS: &[&str] = &[
    "have", "use", "let", "get", "ask", "make", "send", "task", "order",
];

/// Words that start a question.
const QUESTION: &[&str] = &[
    "is", "are", "was", "were", "does", "do", "did", "has", "have", "can", "could", "will",
    "would", "should",
];

/// Words that end a noun phrase (prepositions, conjunctions, auxiliaries, relatives).
const SPLIT: &[&str] = &[
    "for", "in", "on", "at", "by", "near", "to", "from", "with", "between", "and", "or", "under",
    "beneath", "below", "behind", "around", "inside", "into", "onto", "over", "through", "across",
    "along", "past", "towards", "toward", "beside", "next", "within", "outside", "above", "about",
    "whether", "if", "that", "which", "who", "where", "when", "while", "is", "are", "was", "were",
    "be", "been", "being", "has", "have", "had", "do", "does", "did", "can", "could", "will",
    "would", "should", "must", "may", "might", "because", "so", "than", "as", "after", "before",
    "once", "until", "then", "close", "say", "says", "said", "got",
];

/// Words that never name a thing (determiners, pronouns, adverbs, generic report words).
const DROP: &[&str] = &[
    "the",
    "a",
    "an",
    "my",
    "our",
    "your",
    "its",
    "their",
    "his",
    "her",
    "this",
    "these",
    "those",
    "some",
    "any",
    "all",
    "every",
    "each",
    "me",
    "us",
    "we",
    "you",
    "i",
    "he",
    "she",
    "please",
    "also",
    "then",
    "now",
    "just",
    "very",
    "really",
    "still",
    "not",
    "no",
    "yet",
    "again",
    "first",
    "finally",
    "here",
    "what",
    "how",
    "up",
    "out",
    "off",
    "back",
    "down",
    "one",
    "someone",
    "somebody",
    "anyone",
    "anybody",
    "something",
    "anything",
    "everything",
    "situation",
    "findings",
    "status",
    "results",
    "going",
    "happening",
    "happened",
    "true",
    "whatever",
    "robot",
    "robots",
    "team",
    "safety",
    "else",
    "other",
    "another",
    "state",
    "condition",
    "look",
    "report",
    "reports",
    "way",
    "quickly",
    "immediately",
    "there",
    "away",
    "seen",
    "found",
    "spotted",
    "heard",
    "broken",
    "gone",
    "done",
    "made",
    "last",
];

/// Pronouns that refer to targets named before.
const PRONOUNS: &[&str] = &[
    "it", "them", "they", "there", "that", "thing", "those", "one",
];

/// Generic words of place: a phrase of only these (and counts, compass words) names no node.
const SPATIAL: &[&str] = &[
    "area",
    "areas",
    "region",
    "regions",
    "place",
    "places",
    "location",
    "locations",
    "part",
    "parts",
    "side",
    "scene",
    "site",
    "zone",
    "zones",
    "surroundings",
    "point",
    "spot_area",
    "key",
    "whole",
    "entire",
    "map",
    "north",
    "northern",
    "northmost",
    "northernmost",
    "south",
    "southern",
    "southmost",
    "southernmost",
    "east",
    "eastern",
    "easternmost",
    "west",
    "western",
    "westernmost",
    "central",
    "centre",
    "center",
    "middle",
    "of",
    "two",
    "three",
    "four",
    "five",
    "six",
    "uav-discovered",
    "discovered",
    "uav",
    "drone",
];

/// A count word or number ("two regions" → 2).
pub fn count_word(w: &str) -> Option<usize> {
    let words = ["one", "two", "three", "four", "five", "six"];
    words
        .iter()
        .position(|n| *n == w)
        .map(|i| i + 1)
        .or_else(|| w.parse().ok().filter(|n| *n > 0 && *n < 20))
}

/// A verb's base form: "checking" → "check", "mapped" → "map", "inspects" → "inspect".
fn base(word: &str) -> String {
    let w = word.to_lowercase();
    let known = |s: &str| VERBS.iter().any(|(_, vs)| vs.contains(&s));
    if known(&w) {
        return w;
    }
    for suffix in ["ing", "ed", "es", "s"] {
        if let Some(stem) = w.strip_suffix(suffix) {
            if known(stem) {
                return stem.to_string();
            }
            // mapping → mapp → map; stopped → stopp → stop.
            let b = stem.as_bytes();
            if b.len() > 2 && b[b.len() - 1] == b[b.len() - 2] && known(&stem[..stem.len() - 1]) {
                return stem[..stem.len() - 1].to_string();
            }
            // "located" → "locat" + "e".
            let with_e = format!("{stem}e");
            if known(&with_e) {
                return with_e;
            }
        }
    }
    w
}

/// The action a verb asks for, alone (before the words after it are read).
fn verb_action(word: &str) -> Option<Action> {
    let b = base(word);
    VERBS
        .iter()
        .find(|(_, vs)| vs.contains(&b.as_str()))
        .map(|(a, _)| *a)
}

/// Whether a word is a verb the planner reads (a clause starts at one).
pub fn is_verb(word: &str) -> bool {
    verb_action(word).is_some() || COMMANDS.contains(&word) || word == "report" || word == "take"
}

/// A robot word: a platform name ("spot", "Jackals"), a robot name of the team
/// (`spot_1`, "warty") or "uav"/"drone".
fn robot_word(word: &str, names: &[String]) -> bool {
    let w = word.trim_end_matches("'s");
    names.iter().any(|n| n == w)
        || Platform::parse(w).is_some()
        || w.strip_suffix('s')
            .is_some_and(|s| Platform::parse(s).is_some())
        || ["drone", "robot", "ugv"].contains(&w)
}

/// Words of a text: lower case, split on anything but letters, digits, '_' and '-';
/// possessive "'s" dropped.
fn tokens(text: &str) -> Vec<String> {
    text.to_lowercase()
        .replace("'s ", " ")
        .replace("’s ", " ")
        .replace(',', " , ")
        .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == '-' || c == ','))
        .filter(|w| !w.is_empty() && *w != "-")
        .map(str::to_string)
        .collect()
}

/// The mission without its "(x, y)" coordinates (the planner reads those separately).
fn without_coordinates(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(open) = rest.find('(') {
        let Some(close) = rest[open..].find(')') else {
            break;
        };
        let inner = &rest[open + 1..open + close];
        out.push_str(&rest[..open]);
        if inner.split(',').count() != 2
            || inner.split(',').any(|p| p.trim().parse::<f64>().is_err())
        {
            out.push_str(&rest[open..open + close + 1]);
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

/// Sentences of the mission, each with whether it is a question. A ':' or ';' ends one too;
/// a '.' between digits does not.
fn sentences(mission: &str) -> Vec<(String, bool)> {
    let text = without_coordinates(mission);
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut current = String::new();
    for (i, &c) in chars.iter().enumerate() {
        let decimal = c == '.'
            && i > 0
            && chars[i - 1].is_ascii_digit()
            && chars.get(i + 1).is_some_and(|n| n.is_ascii_digit());
        if matches!(c, '.' | '?' | '!' | ';' | ':') && !decimal {
            if !current.trim().is_empty() {
                out.push((current.trim().to_string(), c == '?'));
            }
            current.clear();
        } else {
            current.push(c);
        }
    }
    if !current.trim().is_empty() {
        out.push((current.trim().to_string(), false));
    }
    out
}

/// One sentence split into clauses: at a comma, "and" or "then" that a verb follows
/// ("Check the tank, then inspect the pump", "report to HQ and block the gate"); "After X, Y"
/// and "Once X, Y" are two clauses, Y after X. Each piece with whether it follows the one
/// before ("then", "after that", "afterwards", "next", "once").
fn split_clauses(sentence: &str) -> Vec<(String, bool)> {
    let spaced = sentence.replace(',', " , ");
    let words: Vec<&str> = spaced.split_whitespace().collect();
    let lower: Vec<String> = words
        .iter()
        .map(|w| {
            w.to_lowercase()
                .trim_matches(|c: char| !c.is_alphanumeric() && c != '_')
                .to_string()
        })
        .collect();
    let ordering = |w: &str| ["then", "afterwards", "next", "later", "finally"].contains(&w);
    let mut pieces: Vec<(Vec<&str>, bool)> = Vec::new();
    let mut current: Vec<&str> = Vec::new();
    let mut after = false;
    // "After X, Y" / "Once X, Y": X comes first, Y after it.
    let leading_condition = lower.first().is_some_and(|w| {
        (w == "after" || w == "once") && lower.get(1).is_some_and(|n| n != "that")
    });
    let mut i = 0;
    while i < words.len() {
        if i == 0 && lower[0] == "after" && lower.get(1).is_some_and(|n| n == "that") {
            after = true;
            i += 2;
            continue;
        }
        if i == 0 && ordering(&lower[0]) {
            after = true;
            i += 1;
            continue;
        }
        if i == 0 && leading_condition {
            i += 1;
            continue;
        }
        let sep = lower[i].is_empty() || lower[i] == "and" || lower[i] == "then";
        if sep && !current.is_empty() {
            // Skip the run of separators and see whether a verb follows.
            let mut j = i;
            let mut then = false;
            while j < words.len()
                && (lower[j].is_empty()
                    || ["and", "then", "also", "afterwards", "next", "finally"]
                        .contains(&lower[j].as_str())
                    || (lower[j] == "after" && lower.get(j + 1).is_some_and(|n| n == "that"))
                    || (lower[j] == "that" && j > 0 && lower[j - 1] == "after"))
            {
                then |= ordering(&lower[j]) || lower[j] == "after";
                j += 1;
            }
            let comma_then_clause = leading_condition && pieces.is_empty() && lower[i].is_empty();
            if j < words.len() && (is_verb(&lower[j]) || comma_then_clause) {
                pieces.push((std::mem::take(&mut current), after));
                after = then || comma_then_clause;
                i = j;
                continue;
            }
        }
        current.push(words[i]);
        i += 1;
    }
    if !current.is_empty() {
        pieces.push((current, after));
    }
    pieces
        .into_iter()
        .map(|(ws, after)| (ws.join(" ").replace(" ,", ","), after))
        .filter(|(t, _)| !tokens(t).iter().all(|w| FILLERS.contains(&w.as_str())))
        .collect()
}

/// Reads the mission into clauses. `robots` are the team's robot names (a clause naming one
/// gets it); `scorer` classifies clauses whose verb is unknown when it reads meaning.
pub fn read(mission: &str, robots: &[String], scorer: &dyn Similarity) -> Vec<Clause> {
    let mut out = Vec::new();
    for (s, (sentence, question)) in sentences(mission).into_iter().enumerate() {
        let pieces = split_clauses(&sentence);
        let n = pieces.len();
        for (k, (text, after_previous)) in pieces.into_iter().enumerate() {
            // Only the sentence's last clause carries its question mark.
            let q = question && k + 1 == n;
            out.push(clause(&text, q, after_previous, s, robots, scorer));
        }
    }
    out
}

/// Reads one clause: its verb (after fillers and a robot command), action, robot and phrases.
fn clause(
    text: &str,
    question: bool,
    after_previous: bool,
    sentence: usize,
    robots: &[String],
    scorer: &dyn Similarity,
) -> Clause {
    let words = tokens(text);
    let mut i = 0;
    let mut robot = None;
    // Fillers and "go" before another verb ("go report …", "go and check …").
    loop {
        while i < words.len() && FILLERS.contains(&words[i].as_str()) {
            i += 1;
        }
        if i < words.len()
            && words[i] == "go"
            && words[i + 1..]
                .iter()
                .find(|w| *w != "and")
                .is_some_and(|w| is_verb(w) && w != "to")
        {
            i += 1;
            continue;
        }
        // "have spot_1 look at …", "use the Spot to map …", "send the Husky to the gate".
        if i < words.len() && COMMANDS.contains(&words[i].as_str()) && !question {
            let mut j = i + 1;
            while j < words.len() && ["the", "a", "an", "one", "our"].contains(&words[j].as_str()) {
                j += 1;
            }
            if j < words.len() && robot_word(&words[j], robots) {
                robot = Some(words[j].trim_end_matches("'s").to_string());
                let send = words[i] == "send";
                i = j + 1;
                if i < words.len() && words[i] == "to" && !send {
                    i += 1;
                }
                if send && (i >= words.len() || !is_verb(&words[i])) {
                    return finish(
                        text,
                        Action::Navigate,
                        "verb 'send'",
                        question,
                        after_previous,
                        sentence,
                        robot,
                        &words[i..],
                        robots,
                    );
                }
                continue;
            }
        }
        break;
    }
    let rest = &words[i.min(words.len())..];
    let first = rest.first().map(String::as_str).unwrap_or("");
    let next = |k: usize| rest.get(k).map(String::as_str).unwrap_or("");
    let has_comms = words.iter().any(|w| COMMS.contains(&w.as_str()));
    let mut skip = 1;
    let (action, why): (Action, String) = if question && QUESTION.contains(&first) {
        (Action::Inspect, "question form".into())
    } else if ["take", "have", "give", "get"].contains(&first)
        && ["look", "peek", "glance", "photo", "picture"]
            .iter()
            .any(|w| next(1) == *w || next(2) == *w)
    {
        skip = if next(1) == "a" { 3 } else { 2 };
        (Action::Inspect, format!("'{first} a {}'", rest[skip - 1]))
    } else if first == "take" || first == "send" {
        (Action::Deliver, format!("verb '{first}'"))
    } else if first == "look" && next(1) == "for" || first == "search" && next(1) == "for" {
        skip = 2;
        (Action::Find, format!("'{first} for'"))
    } else if first == "find" && next(1) == "out" {
        skip = 2;
        (Action::Inspect, "'find out'".into())
    } else if first == "report" {
        report_action(rest)
    } else if first == "build" && next(1) == "a" && next(2) == "map" {
        skip = 3;
        (Action::Survey, "'build a map'".into())
    } else if first == "set" && next(1) == "up" && has_comms {
        skip = 2;
        (
            Action::Relay,
            "'set up' with a word of communication".into(),
        )
    } else if let Some(a) = verb_action(first) {
        match a {
            Action::Relay if !has_comms && base(first) != "relay" => (
                Action::Context,
                format!("'{first}' without a word of communication"),
            ),
            Action::Survey if Clause::from_above_text(text) => {
                (Action::Fly, format!("verb '{first}' from above"))
            }
            a => (a, format!("verb '{first}'")),
        }
    } else if first.is_empty() {
        (Action::Context, "no words".into())
    } else if statement(rest) {
        (Action::Context, "a statement".into())
    } else {
        by_meaning(text, scorer)
    };
    let skip = if action == Action::Context && !why.starts_with('\'') {
        0
    } else {
        skip.min(rest.len())
    };
    finish(
        text,
        action,
        &why,
        question,
        after_previous,
        sentence,
        robot,
        &rest[skip..],
        robots,
    )
}

#[allow(clippy::too_many_arguments)]
fn finish(
    text: &str,
    action: Action,
    why: &str,
    question: bool,
    after_previous: bool,
    sentence: usize,
    robot: Option<String>,
    words: &[String],
    robots: &[String],
) -> Clause {
    let robot = robot.or_else(|| {
        words
            .iter()
            .find(|w| robots.iter().any(|n| n == w.trim_end_matches("'s")))
            .map(|w| w.trim_end_matches("'s").to_string())
    });
    Clause {
        text: text.trim().trim_matches(',').trim().to_string(),
        action,
        why: why.to_string(),
        question,
        phrases: phrases(words, robots),
        after_previous,
        robot,
        sentence,
        count: words.iter().find_map(|w| count_word(w)).filter(|_| {
            words
                .iter()
                .any(|w| SPATIAL.contains(&w.as_str()) && count_word(w).is_none())
        }),
    }
}

impl Clause {
    fn from_above_text(text: &str) -> bool {
        let lower = text.to_lowercase();
        ["from above", "overhead", "aerial", "from the air"]
            .iter()
            .any(|w| lower.contains(w))
    }
}

/// "report …": to a place when what is reported is only generic ("report the situation to
/// HQ", "report back at the office"), an inspection otherwise ("report any damage to the
/// ships", "report what is going on").
fn report_action(rest: &[String]) -> (Action, String) {
    let until = rest
        .iter()
        .skip(1)
        .position(|w| w == "to" || w == "at")
        .map(|p| p + 1);
    match until {
        Some(p)
            if rest[1..p]
                .iter()
                .all(|w| DROP.contains(&w.as_str()) || SPLIT.contains(&w.as_str())) =>
        {
            (Action::Navigate, format!("'report … {}' a place", rest[p]))
        }
        _ => (Action::Inspect, "verb 'report'".into()),
    }
}

/// A clause that states rather than asks: it opens with a determiner or a subject pronoun,
/// holds a finite auxiliary ("there is", "has been", "are down") or a past-tense verb after
/// its subject ("workers smelled").
fn statement(words: &[String]) -> bool {
    // A request never opens with a determiner or a subject pronoun.
    let opener = [
        "a", "an", "the", "this", "that", "these", "those", "there", "it", "someone", "somebody",
        "my", "our", "they", "he", "she",
    ];
    words.first().is_some_and(|w| opener.contains(&w.as_str()))
        || words.iter().any(|w| {
            [
                "is", "are", "was", "were", "has", "have", "had", "been", "be", "got", "say",
                "says", "said", "needs",
            ]
            .contains(&w.as_str())
        })
        || words
            .get(1)
            .is_some_and(|w| w.len() > 4 && w.ends_with("ed"))
}

/// A clause whose verb is unknown: the action whose description it is most similar to, when
/// the scorer reads meaning and the similarity is clear; else a statement.
fn by_meaning(text: &str, scorer: &dyn Similarity) -> (Action, String) {
    if !scorer.semantic() {
        return (Action::Context, "no known verb".into());
    }
    let best = Action::DESCRIPTIONS
        .iter()
        .map(|(a, d)| (*a, scorer.similarity(text, d)))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    match best {
        Some((a, s)) if s >= BY_MEANING_MIN => (a, format!("by meaning ({s:.2})")),
        _ => (Action::Context, "no known verb".into()),
    }
}

/// Least similarity of a clause and an action's description for the action to be read by
/// meaning alone.
pub const BY_MEANING_MIN: f64 = 0.6;

/// The noun phrases of a clause's words after its verb: split at prepositions, conjunctions
/// and auxiliaries (the preposition kept with the phrase after it), without determiners,
/// pronouns, robot words or verbs; "of" stays inside a phrase ("front of the factory").
fn phrases(words: &[String], robots: &[String]) -> Vec<Phrase> {
    let mut out = Vec::new();
    let mut prep: Option<String> = None;
    let mut current: Vec<String> = Vec::new();
    let mut pronoun = false;
    let flush = |out: &mut Vec<Phrase>,
                 prep: &Option<String>,
                 current: &mut Vec<String>,
                 pronoun: &mut bool| {
        while current.last().is_some_and(|w| w == "of") {
            current.pop();
        }
        while current.first().is_some_and(|w| w == "of") {
            current.remove(0);
        }
        if !current.is_empty() || *pronoun {
            let spatial = !current.is_empty()
                && current
                    .iter()
                    .all(|w| SPATIAL.contains(&w.as_str()) || count_word(w).is_some());
            out.push(Phrase {
                prep: prep.clone(),
                text: current.join(" "),
                spatial,
                pronoun: current.is_empty() && *pronoun,
            });
        }
        current.clear();
        *pronoun = false;
    };
    for w in words {
        let w = w.trim_end_matches("'s").to_string();
        // "the office, HQ and the factory": one phrase each, the same preposition.
        if w == "," || w == "and" || w == "or" {
            flush(&mut out, &prep, &mut current, &mut pronoun);
            continue;
        }
        if SPLIT.contains(&w.as_str()) {
            flush(&mut out, &prep, &mut current, &mut pronoun);
            prep = Some(w);
            continue;
        }
        if PRONOUNS.contains(&w.as_str()) {
            pronoun = true;
            continue;
        }
        let participle = w.len() > 5 && w.ends_with("ed");
        let verb = current.is_empty() && (verb_action(&w).is_some() || w == "report");
        if DROP.contains(&w.as_str())
            || robot_word(&w, robots)
            || COMMS.contains(&w.as_str())
            || participle
            || verb
        {
            if participle || verb {
                flush(&mut out, &prep, &mut current, &mut pronoun);
            }
            continue;
        }
        current.push(w);
    }
    flush(&mut out, &prep, &mut current, &mut pronoun);
    out
}
