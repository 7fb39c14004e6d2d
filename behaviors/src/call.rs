//! Behavior calls: typed grounding and capability arguments, parsed from and printed as the
//! paper's call strings (`ugv_inspect(object_node='x', query='…', ugv_type='spot')`).

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::team::{Platform, Robot};

/// The capability argument (`ugv_type`): any robot, a platform, or one robot by name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotSelector {
    /// Any capable robot.
    Any,
    /// Any robot of this platform.
    Platform(Platform),
    /// This robot.
    Robot(String),
}

impl RobotSelector {
    /// Reads `any`, a platform name, or a robot name.
    pub fn parse(text: &str) -> RobotSelector {
        let text = text.trim();
        if text.eq_ignore_ascii_case("any") || text.is_empty() {
            RobotSelector::Any
        } else if let Some(platform) = Platform::parse(text) {
            RobotSelector::Platform(platform)
        } else {
            RobotSelector::Robot(text.to_string())
        }
    }

    /// `true` when `robot` satisfies the selector.
    pub fn admits(&self, robot: &Robot) -> bool {
        match self {
            RobotSelector::Any => true,
            RobotSelector::Platform(p) => robot.platform == *p,
            RobotSelector::Robot(name) => robot.name.eq_ignore_ascii_case(name),
        }
    }
}

impl fmt::Display for RobotSelector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RobotSelector::Any => f.write_str("any"),
            RobotSelector::Platform(p) => write!(f, "{p}"),
            RobotSelector::Robot(name) => f.write_str(name),
        }
    }
}

/// One behavior invocation with its typed arguments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "behavior", rename_all = "snake_case")]
pub enum BehaviorCall {
    /// Navigate to an existing region.
    UgvNavigate {
        /// Target region.
        region_node: String,
        /// Which robot.
        ugv_type: RobotSelector,
    },
    /// Go to the closest connected region and ask the VLM about an object.
    UgvInspect {
        /// The object.
        object_node: String,
        /// What to look for.
        query: String,
        /// Which robot.
        ugv_type: RobotSelector,
    },
    /// Go to a region, describe it and discover nearby objects.
    UgvMapRegion {
        /// Target region.
        region_node: String,
        /// Which robot.
        ugv_type: RobotSelector,
    },
    /// Explore towards a coordinate (10 m tolerance), adding regions.
    UgvExploreToCoord {
        /// East, metres.
        x: f64,
        /// North, metres.
        y: f64,
        /// Which robot.
        ugv_type: RobotSelector,
    },
    /// Find a path to a region that is not reachable in the map yet.
    UgvExploreToNode {
        /// Target region.
        region_node: String,
        /// Which robot.
        ugv_type: RobotSelector,
    },
    /// Fly to a region and map the area from above.
    UavMap {
        /// Target region.
        region_node: String,
    },
    /// Fly towards a coordinate and map it from above.
    UavExploreTo {
        /// East, metres.
        x: f64,
        /// North, metres.
        y: f64,
    },
    /// Set the open-vocabulary labels the robots' detectors look for.
    SetLabels {
        /// The labels.
        labels: Vec<String>,
        /// Which robots (default any: all).
        robot: RobotSelector,
    },
}

/// Why a call string did not parse; names the position and the problem.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("cannot parse `{call}`: {message}")]
pub struct ParseError {
    /// The call string.
    pub call: String,
    /// What is wrong.
    pub message: String,
}

/// The canonical behavior names, in catalog order.
pub const BEHAVIOR_NAMES: [&str; 8] = [
    "ugv_navigate",
    "ugv_inspect",
    "ugv_map_region",
    "ugv_explore_to_coord",
    "ugv_explore_to_node",
    "uav_map",
    "uav_explore_to",
    "set_labels",
];

/// Short names planners also write (the paper's own example uses `explore_to_node`).
fn canonical_name(name: &str) -> Option<&'static str> {
    let name = name.trim();
    BEHAVIOR_NAMES
        .into_iter()
        .find(|n| *n == name || n.strip_prefix("ugv_") == Some(name))
}

/// The parameter names of a behavior, in signature order.
pub fn parameters(behavior: &str) -> &'static [&'static str] {
    match behavior {
        "ugv_navigate" | "ugv_map_region" | "ugv_explore_to_node" => &["region_node", "ugv_type"],
        "ugv_inspect" => &["object_node", "query", "ugv_type"],
        "ugv_explore_to_coord" => &["x", "y", "ugv_type"],
        "uav_map" => &["region_node"],
        "uav_explore_to" => &["x", "y"],
        "set_labels" => &["labels", "robot"],
        _ => &[],
    }
}

/// A parsed argument value.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Text(String),
    Number(f64),
    List(Vec<Value>),
}

struct Parser<'a> {
    text: &'a str,
    at: usize,
}

impl<'a> Parser<'a> {
    fn peek(&self) -> Option<char> {
        self.text[self.at..].chars().next()
    }

    fn skip_space(&mut self) {
        while self.peek().is_some_and(char::is_whitespace) {
            self.at += self.peek().map_or(0, char::len_utf8);
        }
    }

    fn eat(&mut self, c: char) -> bool {
        self.skip_space();
        if self.peek() == Some(c) {
            self.at += c.len_utf8();
            true
        } else {
            false
        }
    }

    fn ident(&mut self) -> Option<&'a str> {
        self.skip_space();
        let start = self.at;
        while self
            .peek()
            .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            self.at += self.peek().map_or(0, char::len_utf8);
        }
        (self.at > start).then(|| &self.text[start..self.at])
    }

    fn value(&mut self, depth: usize) -> Result<Value, String> {
        self.skip_space();
        match self.peek() {
            Some(q @ ('\'' | '"')) => {
                self.at += 1;
                let mut out = String::new();
                loop {
                    let Some(c) = self.peek() else {
                        return Err(format!("unterminated string starting at byte {}", self.at));
                    };
                    self.at += c.len_utf8();
                    match c {
                        '\\' => {
                            let Some(next) = self.peek() else {
                                return Err("dangling backslash".to_string());
                            };
                            self.at += next.len_utf8();
                            out.push(next);
                        }
                        c if c == q => return Ok(Value::Text(out)),
                        c => out.push(c),
                    }
                }
            }
            Some('[') if depth < 4 => {
                self.at += 1;
                let mut items = Vec::new();
                if self.eat(']') {
                    return Ok(Value::List(items));
                }
                loop {
                    items.push(self.value(depth + 1)?);
                    if self.eat(']') {
                        return Ok(Value::List(items));
                    }
                    if !self.eat(',') {
                        return Err(format!("expected ',' or ']' at byte {}", self.at));
                    }
                }
            }
            Some(_) => {
                let word = self
                    .ident()
                    .ok_or_else(|| format!("expected a value at byte {}", self.at))?;
                Ok(match word.parse::<f64>() {
                    Ok(x) => Value::Number(x),
                    Err(_) => Value::Text(word.to_string()),
                })
            }
            None => Err("expected a value, found the end".to_string()),
        }
    }
}

/// An argument's value and the parameter it fills.
type ParamValue = (&'static str, Value);

/// A `ParseError` about `call`.
fn parse_error(call: &str, message: String) -> ParseError {
    ParseError {
        call: call.to_string(),
        message,
    }
}

/// The syntax of a call: its canonical behavior name and its arguments, each matched to the
/// behavior's parameter it fills (by name, or by position).
fn parse_syntax(call: &str) -> Result<(&'static str, Vec<ParamValue>), ParseError> {
    let fail = |message: String| parse_error(call, message);
    let mut p = Parser { text: call, at: 0 };
    let name = p
        .ident()
        .ok_or_else(|| fail("expected a behavior name".to_string()))?;
    let behavior = canonical_name(name).ok_or_else(|| {
        fail(format!(
            "unknown behavior \"{name}\" (known: {})",
            BEHAVIOR_NAMES.join(", ")
        ))
    })?;
    if !p.eat('(') {
        return Err(fail(format!("expected '(' after {name}")));
    }
    let params = parameters(behavior);
    let mut args: Vec<ParamValue> = Vec::new();
    if !p.eat(')') {
        loop {
            let save = p.at;
            let key = match p.ident() {
                Some(key) if p.eat('=') => Some(key),
                _ => {
                    p.at = save;
                    None
                }
            };
            let value = p.value(0).map_err(&fail)?;
            let param = match key {
                Some(key) => {
                    let key = parameter_alias(behavior, key);
                    *params.iter().find(|p| **p == key).ok_or_else(|| {
                        fail(format!(
                            "{behavior} has no argument \"{key}\" (it takes {})",
                            params.join(", ")
                        ))
                    })?
                }
                None => *params.get(args.len()).ok_or_else(|| {
                    fail(format!(
                        "{behavior} takes at most {} arguments",
                        params.len()
                    ))
                })?,
            };
            if args.iter().any(|(k, _)| *k == param) {
                return Err(fail(format!("argument \"{param}\" given twice")));
            }
            args.push((param, value));
            if p.eat(')') {
                break;
            }
            if !p.eat(',') {
                return Err(fail(format!("expected ',' or ')' at byte {}", p.at)));
            }
        }
    }
    p.skip_space();
    if p.at != call.len() {
        return Err(fail(format!(
            "unexpected text after the call: `{}`",
            &call[p.at..]
        )));
    }
    Ok((behavior, args))
}

/// The parameter a named argument means: `robot_name`/`robot` is `ugv_type`, except for
/// `set_labels`, whose `robot_name`/`ugv_type` is `robot`.
fn parameter_alias<'k>(behavior: &str, key: &'k str) -> &'k str {
    match (behavior, key) {
        ("set_labels", "robot_name" | "ugv_type") => "robot",
        ("set_labels", key) => key,
        (_, "robot_name" | "robot") => "ugv_type",
        (_, key) => key,
    }
}

/// A call's arguments by parameter, read as the types the behavior's fields need.
struct Arguments<'a> {
    call: &'a str,
    args: Vec<ParamValue>,
}

impl Arguments<'_> {
    fn fail(&self, message: String) -> ParseError {
        parse_error(self.call, message)
    }

    fn get(&self, key: &str) -> Option<&Value> {
        self.args.iter().find(|(k, _)| *k == key).map(|(_, v)| v)
    }

    /// A non-empty string (a number is taken as its text).
    fn text(&self, key: &str) -> Result<String, ParseError> {
        match self.get(key) {
            Some(Value::Text(s)) if !s.trim().is_empty() => Ok(s.trim().to_string()),
            Some(Value::Text(_)) => Err(self.fail(format!("argument \"{key}\" is empty"))),
            Some(Value::Number(x)) => Ok(x.to_string()),
            Some(Value::List(_)) => {
                Err(self.fail(format!("argument \"{key}\" must be a string, not a list")))
            }
            None => Err(self.fail(format!("missing argument \"{key}\""))),
        }
    }

    /// A finite number (a string holding one is read).
    fn number(&self, key: &str) -> Result<f64, ParseError> {
        let x = match self.get(key) {
            Some(Value::Number(x)) => *x,
            Some(Value::Text(s)) => s.trim().parse::<f64>().map_err(|_| {
                self.fail(format!(
                    "argument \"{key}\" must be a number, found \"{s}\""
                ))
            })?,
            Some(Value::List(_)) => {
                return Err(self.fail(format!("argument \"{key}\" must be a number, not a list")));
            }
            None => return Err(self.fail(format!("missing argument \"{key}\""))),
        };
        if !x.is_finite() {
            return Err(self.fail(format!("argument \"{key}\" must be finite")));
        }
        Ok(x)
    }

    /// A robot selector; any robot when absent.
    fn selector(&self, key: &str) -> Result<RobotSelector, ParseError> {
        match self.get(key) {
            None => Ok(RobotSelector::Any),
            Some(Value::List(_)) => {
                Err(self.fail(format!("argument \"{key}\" must name one robot type")))
            }
            Some(_) => Ok(RobotSelector::parse(&self.text(key)?)),
        }
    }

    /// A list of non-empty labels, given as a list or as comma-separated text.
    fn labels(&self, key: &str) -> Result<Vec<String>, ParseError> {
        match self.get(key) {
            Some(Value::List(items)) => items
                .iter()
                .map(|v| match v {
                    Value::Text(s) if !s.trim().is_empty() => Ok(s.trim().to_string()),
                    _ => Err(self.fail("labels must be non-empty strings".to_string())),
                })
                .collect(),
            Some(Value::Text(s)) => Ok(s
                .split(',')
                .map(|l| l.trim().to_string())
                .filter(|l| !l.is_empty())
                .collect()),
            Some(Value::Number(_)) => {
                Err(self.fail("labels must be a list of strings".to_string()))
            }
            None => Err(self.fail(format!("missing argument \"{key}\""))),
        }
    }
}

impl BehaviorCall {
    /// Parses a call string; named (`x=1.0`) and positional arguments, quoted or bare
    /// strings, numbers, lists; `robot_name=` is read as `ugv_type=`.
    pub fn parse(call: &str) -> Result<BehaviorCall, ParseError> {
        let (behavior, args) = parse_syntax(call)?;
        let args = Arguments { call, args };
        Ok(match behavior {
            "ugv_navigate" => BehaviorCall::UgvNavigate {
                region_node: args.text("region_node")?,
                ugv_type: args.selector("ugv_type")?,
            },
            "ugv_inspect" => BehaviorCall::UgvInspect {
                object_node: args.text("object_node")?,
                query: args.text("query")?,
                ugv_type: args.selector("ugv_type")?,
            },
            "ugv_map_region" => BehaviorCall::UgvMapRegion {
                region_node: args.text("region_node")?,
                ugv_type: args.selector("ugv_type")?,
            },
            "ugv_explore_to_coord" => BehaviorCall::UgvExploreToCoord {
                x: args.number("x")?,
                y: args.number("y")?,
                ugv_type: args.selector("ugv_type")?,
            },
            "ugv_explore_to_node" => BehaviorCall::UgvExploreToNode {
                region_node: args.text("region_node")?,
                ugv_type: args.selector("ugv_type")?,
            },
            "uav_map" => BehaviorCall::UavMap {
                region_node: args.text("region_node")?,
            },
            "uav_explore_to" => BehaviorCall::UavExploreTo {
                x: args.number("x")?,
                y: args.number("y")?,
            },
            _ => BehaviorCall::SetLabels {
                labels: args.labels("labels")?,
                robot: args.selector("robot")?,
            },
        })
    }

    /// The canonical behavior name.
    pub fn name(&self) -> &'static str {
        match self {
            BehaviorCall::UgvNavigate { .. } => "ugv_navigate",
            BehaviorCall::UgvInspect { .. } => "ugv_inspect",
            BehaviorCall::UgvMapRegion { .. } => "ugv_map_region",
            BehaviorCall::UgvExploreToCoord { .. } => "ugv_explore_to_coord",
            BehaviorCall::UgvExploreToNode { .. } => "ugv_explore_to_node",
            BehaviorCall::UavMap { .. } => "uav_map",
            BehaviorCall::UavExploreTo { .. } => "uav_explore_to",
            BehaviorCall::SetLabels { .. } => "set_labels",
        }
    }

    /// The capability argument (UAV behaviors imply the UAV: `Platform(Uav)`).
    pub fn selector(&self) -> RobotSelector {
        match self {
            BehaviorCall::UgvNavigate { ugv_type, .. }
            | BehaviorCall::UgvInspect { ugv_type, .. }
            | BehaviorCall::UgvMapRegion { ugv_type, .. }
            | BehaviorCall::UgvExploreToCoord { ugv_type, .. }
            | BehaviorCall::UgvExploreToNode { ugv_type, .. } => ugv_type.clone(),
            BehaviorCall::UavMap { .. } | BehaviorCall::UavExploreTo { .. } => {
                RobotSelector::Platform(Platform::Uav)
            }
            BehaviorCall::SetLabels { robot, .. } => robot.clone(),
        }
    }

    /// The map node the call targets, if any.
    pub fn target_node(&self) -> Option<&str> {
        match self {
            BehaviorCall::UgvNavigate { region_node, .. }
            | BehaviorCall::UgvMapRegion { region_node, .. }
            | BehaviorCall::UgvExploreToNode { region_node, .. }
            | BehaviorCall::UavMap { region_node } => Some(region_node),
            BehaviorCall::UgvInspect { object_node, .. } => Some(object_node),
            _ => None,
        }
    }

    /// The target coordinate, if the call has one.
    pub fn target_coord(&self) -> Option<(f64, f64)> {
        match self {
            BehaviorCall::UgvExploreToCoord { x, y, .. } | BehaviorCall::UavExploreTo { x, y } => {
                Some((*x, *y))
            }
            _ => None,
        }
    }
}

fn quote(text: &str) -> String {
    format!("'{}'", text.replace('\\', "\\\\").replace('\'', "\\'"))
}

fn coord(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{x:.1}")
    } else {
        format!("{x}")
    }
}

impl fmt::Display for BehaviorCall {
    /// The canonical call string; `ugv_type` only when it is not `any`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut args: Vec<String> = Vec::new();
        match self {
            BehaviorCall::UgvNavigate { region_node, .. }
            | BehaviorCall::UgvMapRegion { region_node, .. }
            | BehaviorCall::UgvExploreToNode { region_node, .. }
            | BehaviorCall::UavMap { region_node } => {
                args.push(format!("region_node={}", quote(region_node)))
            }
            BehaviorCall::UgvInspect {
                object_node, query, ..
            } => {
                args.push(format!("object_node={}", quote(object_node)));
                args.push(format!("query={}", quote(query)));
            }
            BehaviorCall::UgvExploreToCoord { x, y, .. } | BehaviorCall::UavExploreTo { x, y } => {
                args.push(format!("x={}", coord(*x)));
                args.push(format!("y={}", coord(*y)));
            }
            BehaviorCall::SetLabels { labels, robot } => {
                let list: Vec<String> = labels.iter().map(|l| quote(l)).collect();
                args.push(format!("labels=[{}]", list.join(", ")));
                if *robot != RobotSelector::Any {
                    args.push(format!("robot={}", quote(&robot.to_string())));
                }
            }
        }
        match self {
            BehaviorCall::UgvNavigate { ugv_type, .. }
            | BehaviorCall::UgvInspect { ugv_type, .. }
            | BehaviorCall::UgvMapRegion { ugv_type, .. }
            | BehaviorCall::UgvExploreToCoord { ugv_type, .. }
            | BehaviorCall::UgvExploreToNode { ugv_type, .. }
                if *ugv_type != RobotSelector::Any =>
            {
                args.push(format!("ugv_type={}", quote(&ugv_type.to_string())))
            }
            _ => {}
        }
        write!(f, "{}({})", self.name(), args.join(", "))
    }
}
