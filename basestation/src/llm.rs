//! LLM subtask generation: a chat backend (any OpenAI-compatible endpoint) and the
//! generate → parse → validate → feedback loop of the paper, up to an iteration limit.

use std::collections::BTreeMap;
use std::time::Duration;

use semantic_map::SemanticMap;
use serde_json::{Value, json};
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
    /// The request failed after all retries.
    #[error("LLM request to {url} failed after {attempts} attempts: {message}")]
    Request {
        /// The endpoint.
        url: String,
        /// Attempts made.
        attempts: usize,
        /// The last error.
        message: String,
    },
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

/// A chat client for OpenAI-compatible `/chat/completions` (JSON mode, temperature 0).
pub struct OpenAiChat {
    config: OpenAiConfig,
    agent: ureq::Agent,
}

impl OpenAiChat {
    /// A client; nothing is sent until [`ChatBackend::complete`].
    pub fn new(config: OpenAiConfig) -> Self {
        let local = config.base_url.contains("://127.") || config.base_url.contains("://localhost");
        let mut builder = ureq::Agent::config_builder()
            .timeout_global(Some(config.timeout))
            .http_status_as_error(false);
        if local {
            builder = builder.proxy(None);
        }
        OpenAiChat {
            agent: ureq::Agent::new_with_config(builder.build()),
            config,
        }
    }

    fn endpoint(&self) -> String {
        format!(
            "{}/chat/completions",
            self.config.base_url.trim_end_matches('/')
        )
    }

    fn once(&self, body: &Value) -> Result<Value, (bool, String)> {
        let mut request = self
            .agent
            .post(&self.endpoint())
            .header("Content-Type", "application/json");
        if let Some(key) = &self.config.api_key {
            request = request.header("Authorization", &format!("Bearer {key}"));
        }
        let mut response = request.send_json(body).map_err(|e| (true, e.to_string()))?;
        let status = response.status().as_u16();
        let text = response
            .body_mut()
            .read_to_string()
            .map_err(|e| (true, e.to_string()))?;
        if status == 429 || status >= 500 {
            return Err((
                true,
                format!(
                    "HTTP {status}: {}",
                    text.chars().take(200).collect::<String>()
                ),
            ));
        }
        if status >= 400 {
            return Err((
                false,
                format!(
                    "HTTP {status}: {}",
                    text.chars().take(200).collect::<String>()
                ),
            ));
        }
        serde_json::from_str(&text).map_err(|e| (true, format!("response is not JSON: {e}")))
    }
}

impl ChatBackend for OpenAiChat {
    fn complete(&mut self, system: &str, user: &str) -> Result<ChatReply, LlmError> {
        let body = json!({
            "model": self.config.model,
            "messages": [{"role": "system", "content": system}, {"role": "user", "content": user}],
            "response_format": {"type": "json_object"},
            "temperature": 0,
        });
        let mut last = String::new();
        let attempts = self.config.attempts.max(1);
        for attempt in 0..attempts {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(500 << (attempt - 1).min(5)));
            }
            match self.once(&body) {
                Ok(value) => {
                    let content = models::vlm::parse_chat_response(&value).map_err(|message| {
                        LlmError::Request {
                            url: self.endpoint(),
                            attempts: attempt + 1,
                            message,
                        }
                    })?;
                    let usage = |key: &str| {
                        value
                            .get("usage")
                            .and_then(|u| u.get(key))
                            .and_then(Value::as_u64)
                            .map(|n| n as usize)
                    };
                    return Ok(ChatReply {
                        prompt_tokens: usage("prompt_tokens")
                            .unwrap_or_else(|| count_tokens(system) + count_tokens(user)),
                        completion_tokens: usage("completion_tokens")
                            .unwrap_or_else(|| count_tokens(&content)),
                        content,
                    });
                }
                Err((retry, message)) => {
                    last = message;
                    if !retry {
                        break;
                    }
                }
            }
        }
        Err(LlmError::Request {
            url: self.endpoint(),
            attempts,
            message: last,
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
