//! The planner a mission runs (`run`, `demo` and `suite` alike): the offline planner, or an
//! LLM behind an OpenAI-compatible endpoint with the paper's validation loop, counting the
//! tokens of every generation call.
//!
//! With an LLM, each round is generated, parsed and validated with feedback, up to
//! [`LLM_CALLS_PER_ROUND`] calls. A round whose call fails, or whose plan is still invalid
//! after the last call, is planned by the offline planner instead, and a warning says so
//! ([`MissionPlanner::take_warnings`]): the mission goes on, and whoever reports on it (the
//! terminal, the report's warnings, the suite's failed goals) knows the LLM did not plan that
//! round.

use crate::llm::{ChatBackend, OpenAiChat, OpenAiConfig, generate};
use crate::mission::{PlanRequest, Planner};
use crate::offline::OfflinePlanner;
use crate::plan::PlannerOutput;
use crate::prompt::{PromptInput, build, count_tokens, ground_mission};
use crate::report::TokenReport;

/// Generation calls per round at most (the paper's default).
pub const LLM_CALLS_PER_ROUND: usize = 3;

/// Which subtask generator plans the rounds.
#[derive(Debug, Clone)]
pub enum PlannerChoice {
    /// The built-in offline planner.
    Offline,
    /// An OpenAI-compatible endpoint (the offline planner plans a round the LLM fails).
    OpenAi(OpenAiConfig),
}

impl PlannerChoice {
    /// `offline` or `openai`.
    pub fn name(&self) -> &'static str {
        match self {
            PlannerChoice::Offline => "offline",
            PlannerChoice::OpenAi(_) => "openai",
        }
    }
}

/// The planner of a mission, with token accounting: for the offline planner the tokens an LLM
/// call with the same request would be sent, for the LLM what it used.
pub struct MissionPlanner {
    offline: OfflinePlanner,
    chat: Option<Box<dyn ChatBackend + Send>>,
    team_text: String,
    tokens: TokenReport,
    round_tokens: Vec<usize>,
    warnings: Vec<String>,
}

impl MissionPlanner {
    /// Plans with `chat` when given (falling back to `offline` for a failed round), else with
    /// `offline`.
    pub fn new(offline: OfflinePlanner, chat: Option<Box<dyn ChatBackend + Send>>) -> Self {
        let planner = if chat.is_some() { "openai" } else { "offline" };
        MissionPlanner {
            offline,
            chat,
            team_text: String::new(),
            tokens: TokenReport {
                planner: planner.into(),
                ..TokenReport::default()
            },
            round_tokens: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// The planner `choice` names, with `offline` as the offline planner.
    pub fn from_choice(choice: &PlannerChoice, offline: OfflinePlanner) -> Self {
        let chat: Option<Box<dyn ChatBackend + Send>> = match choice {
            PlannerChoice::Offline => None,
            PlannerChoice::OpenAi(config) => Some(Box::new(OpenAiChat::new(config.clone()))),
        };
        MissionPlanner::new(offline, chat)
    }

    /// Starts a mission of the team `team_text` (the team specification the prompt quotes):
    /// the token counts and warnings start from zero.
    pub fn begin(&mut self, team_text: &str) {
        self.team_text = team_text.to_string();
        self.tokens = TokenReport {
            planner: self.tokens.planner.clone(),
            ..TokenReport::default()
        };
        self.round_tokens.clear();
        self.warnings.clear();
    }

    /// Tokens of the mission's generation calls so far.
    pub fn tokens(&self) -> &TokenReport {
        &self.tokens
    }

    /// Tokens of each round (prompt and completion of all its LLM calls; offline: the prompt
    /// one call would send).
    pub fn round_tokens(&self) -> &[usize] {
        &self.round_tokens
    }

    /// Rounds the LLM did not plan since the last call, in words.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// One round by the LLM: its output when the plan is valid, `None` (with a warning) when
    /// the offline planner must plan the round.
    fn plan_with_llm(&mut self, input: &PromptInput, r: &PlanRequest) -> Option<PlannerOutput> {
        let chat = self.chat.as_mut()?;
        match generate(
            chat.as_mut(),
            input,
            r.team,
            r.locations,
            r.map,
            LLM_CALLS_PER_ROUND,
        ) {
            Ok(g) => {
                let prompt: usize = g.prompt_tokens.iter().sum();
                self.tokens.prompt_total += prompt;
                self.tokens.prompt_per_call.extend(&g.prompt_tokens);
                self.tokens.completion_total += g.completion_tokens;
                self.round_tokens.push(prompt + g.completion_tokens);
                if g.plan.is_some() {
                    return Some(g.output);
                }
                self.warnings.push(format!(
                    "LLM plan of round {} still invalid after {} calls; the offline planner plans this round",
                    r.round + 1,
                    g.iterations
                ));
            }
            Err(e) => self.warnings.push(format!(
                "LLM call of round {} failed ({e}); the offline planner plans this round",
                r.round + 1
            )),
        }
        None
    }

    /// One round by the offline planner, counting the prompt an LLM call would be sent.
    fn plan_offline(
        &mut self,
        input: &PromptInput,
        r: &PlanRequest,
        count_round: bool,
    ) -> PlannerOutput {
        let (system, user) = build(input);
        let n = count_tokens(&system) + count_tokens(&user);
        self.tokens.prompt_per_call.push(n);
        self.tokens.prompt_total += n;
        if count_round {
            self.round_tokens.push(n);
        }
        Planner::plan(&mut self.offline, r)
    }
}

/// The robot lines of the prompt: each robot, its platform, where it is, and whether it is
/// presumed failed.
fn robot_lines(r: &PlanRequest) -> Vec<String> {
    r.team
        .iter()
        .map(|m| {
            let at = r
                .locations
                .get(&m.robot.name)
                .map(String::as_str)
                .or_else(|| r.map.init_location())
                .unwrap_or("unknown");
            let failed = if r.unavailable.contains(&m.robot.name) {
                " (presumed failed: silent since its last subtask; give it no work)"
            } else {
                ""
            };
            format!("{} ({}) at {at}{failed}", m.robot.name, m.robot.platform)
        })
        .collect()
}

/// The regions the ground robots are at (the prompt's paths start there).
fn ground_locations(r: &PlanRequest) -> Vec<String> {
    r.team
        .iter()
        .filter(|m| m.robot.platform.is_ground())
        .filter_map(|m| r.locations.get(&m.robot.name).cloned())
        .collect()
}

impl Planner for MissionPlanner {
    fn plan(&mut self, r: &PlanRequest) -> PlannerOutput {
        let team_text = self.team_text.clone();
        let input = PromptInput {
            mission: r.mission,
            team: &team_text,
            robots: robot_lines(r),
            map: Some(r.map),
            ground_locations: ground_locations(r),
            grounding: Some(ground_mission(r.mission, r.map, self.offline.similarity())),
            updates: r.updates.clone(),
            completed: r.outcomes.clone(),
            previous_tasks: r.planned.clone(),
            feedback: Vec::new(),
        };
        let llm_rounds = self.round_tokens.len();

        match self.plan_with_llm(&input, r) {
            Some(output) => output,
            // A round the LLM used tokens on counts those; one it never reached, the prompt.
            None => {
                let counted = self.round_tokens.len() > llm_rounds;
                self.plan_offline(&input, r, !counted)
            }
        }
    }
}
