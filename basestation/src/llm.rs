//! LLM subtask generation: a chat backend (any OpenAI-compatible endpoint, through the
//! models crate's one chat client) and the generate → parse → validate → feedback loop of
//! the paper, up to an iteration limit.

use std::collections::BTreeMap;
use std::time::Duration;

use models::openai::{ChatClient, ChatEndpoint, ChatError};
use semantic_map::SemanticMap;
use serde_json::json;
use thiserror::Error;

use crate::plan::{Plan, PlannerOutput, parse_reply};
use crate::prompt::{PromptInput, build, count_tokens};
use crate::team::TeamMember;
use crate::validate::validate;

/// One chat completion.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatReply {
    /// The assistant's text.
    pub content: String,
    /// Prompt tokens (as the server reported, or counted with tiktoken).
    pub prompt_tokens: usize,
    /// Completion tokens (likewise).
    pub completion_tokens: usize,
}

/// Why a chat call failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LlmError {
    /// Nothing configured.
    #[error(
        "no LLM endpoint configured: set SPINE_LLM_BASE_URL (and SPINE_LLM_MODEL, SPINE_LLM_API_KEY), or use --llm offline"
    )]
    NotConfigured,
    /// The endpoint gave no usable completion.
    #[error("LLM {0}")]
    Chat(#[from] ChatError),
}

/// Something that answers a system + user message pair.
pub trait ChatBackend {
    /// One completion.
    fn complete(&mut self, system: &str, user: &str) -> Result<ChatReply, LlmError>;
}

/// Settings of an OpenAI-compatible endpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenAiConfig {
    /// Base URL, e.g. `http://127.0.0.1:8000/v1`.
    pub base_url: String,
    /// Model name.
    pub model: String,
    /// Bearer key, if the server needs one.
    pub api_key: Option<String>,
    /// Attempts per call (with exponential backoff from 0.5 s).
    pub attempts: usize,
    /// Timeout per request.
    pub timeout: Duration,
}

impl OpenAiConfig {
    /// From `SPINE_LLM_BASE_URL`, `SPINE_LLM_MODEL`, `SPINE_LLM_API_KEY` (or the `OPENAI_*`
    /// equivalents).
    pub fn from_env() -> Result<Self, LlmError> {
        let var = |a: &str, b: &str| {
            std::env::var(a)
                .or_else(|_| std::env::var(b))
                .ok()
                .filter(|v| !v.is_empty())
        };
        let base_url =
            var("SPINE_LLM_BASE_URL", "OPENAI_BASE_URL").ok_or(LlmError::NotConfigured)?;
        Ok(OpenAiConfig {
            base_url,
            model: var("SPINE_LLM_MODEL", "OPENAI_MODEL").unwrap_or_else(|| "gpt-4.1".to_string()),
            api_key: var("SPINE_LLM_API_KEY", "OPENAI_API_KEY"),
            attempts: 3,
            timeout: Duration::from_secs(120),
        })
    }
}

/// The planner's chat backend: [`models::openai::ChatClient`] asked for a JSON object at
/// temperature 0; token counts are the server's, or tiktoken's where it reports none.
pub struct OpenAiChat {
    model: String,
    client: ChatClient,
}

impl OpenAiChat {
    /// A client; nothing is sent until [`ChatBackend::complete`].
    pub fn new(config: OpenAiConfig) -> Self {
        OpenAiChat {
            client: ChatClient::new(ChatEndpoint {
                base_url: config.base_url,
                api_key: config.api_key,
                timeout: config.timeout,
                attempts: config.attempts,
            }),
            model: config.model,
        }
    }
}

impl ChatBackend for OpenAiChat {
    fn complete(&mut self, system: &str, user: &str) -> Result<ChatReply, LlmError> {
        let body = json!({
            "model": self.model,
            "messages": [{"role": "system", "content": system}, {"role": "user", "content": user}],
            "response_format": {"type": "json_object"},
            "temperature": 0,
        });
        let answer = self.client.complete(&body)?;
        Ok(ChatReply {
            prompt_tokens: answer
                .prompt_tokens
                .unwrap_or_else(|| count_tokens(system) + count_tokens(user)),
            completion_tokens: answer
                .completion_tokens
                .unwrap_or_else(|| count_tokens(&answer.content)),
            content: answer.content,
        })
    }
}

/// What one generation (with its validation rounds) produced.
#[derive(Debug, Clone)]
pub struct Generation {
    /// The last reply's schema fields (default when none parsed).
    pub output: PlannerOutput,
    /// The valid plan, if one was reached within the limit.
    pub plan: Option<Plan>,
    /// Feedback of each rejected reply, in order.
    pub feedback: Vec<Vec<String>>,
    /// Calls made.
    pub iterations: usize,
    /// Prompt tokens of each call.
    pub prompt_tokens: Vec<usize>,
    /// Completion tokens in all.
    pub completion_tokens: usize,
}

/// Generates a plan, feeding parse and validation problems back until the plan is valid or
/// `max_iterations` calls were made (the paper's default is 3).
pub fn generate(
    backend: &mut dyn ChatBackend,
    input: &PromptInput,
    team: &[TeamMember],
    locations: &BTreeMap<String, String>,
    map: &SemanticMap,
    max_iterations: usize,
) -> Result<Generation, LlmError> {
    let mut generation = Generation {
        output: PlannerOutput::default(),
        plan: None,
        feedback: Vec::new(),
        iterations: 0,
        prompt_tokens: Vec::new(),
        completion_tokens: 0,
    };
    let mut input = input.clone();
    for _ in 0..max_iterations.max(1) {
        let (system, user) = build(&input);
        let reply = backend.complete(&system, &user)?;
        generation.iterations += 1;
        generation.prompt_tokens.push(reply.prompt_tokens);
        generation.completion_tokens += reply.completion_tokens;
        let problems = match parse_reply(&reply.content) {
            Ok((output, plan)) => {
                generation.output = output;
                let problems = validate(&plan, team, locations, map);
                if problems.is_empty() {
                    generation.plan = Some(plan);
                    return Ok(generation);
                }
                problems
            }
            Err(problems) => problems,
        };
        input.feedback = problems.clone();
        generation.feedback.push(problems);
    }
    Ok(generation)
}
