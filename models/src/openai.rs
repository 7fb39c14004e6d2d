//! One client for OpenAI-compatible `/chat/completions` endpoints (vLLM, llama.cpp server,
//! Ollama, OpenAI, ...): it posts a request body and returns the assistant's text and the
//! token usage the server reported. The VLM ([`crate::vlm`]) and the basestation's planner
//! LLM both use it, so both follow the same rules:
//!
//! - a loopback endpoint (`127.0.0.0/8`, `localhost`, `[::1]`) is reached directly, never
//!   through a proxy configured in the environment;
//! - `https://` needs the crate feature `vlm-tls` (rustls); plain `http://` always works;
//! - transport errors, HTTP 429 and 5xx and a body that is not JSON are retried, up to
//!   [`ChatEndpoint::attempts`] in all, with exponential backoff from 0.5 s; any other HTTP
//!   error, an endpoint `error` object and a response without content are final.

use std::time::Duration;

use serde_json::Value;
use thiserror::Error;

/// Where an endpoint is and how to talk to it.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatEndpoint {
    /// Base URL up to and including the API version, e.g. `http://127.0.0.1:8000/v1`.
    pub base_url: String,
    /// Bearer token, if the endpoint needs one.
    pub api_key: Option<String>,
    /// Whole-request timeout.
    pub timeout: Duration,
    /// Requests per call at most (at least one is made).
    pub attempts: usize,
}

impl ChatEndpoint {
    /// The chat-completions URL.
    pub fn url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

/// Why a chat call failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ChatError {
    /// No usable answer came back: the connection failed, the endpoint answered with an
    /// HTTP error, or the client cannot speak the URL's scheme.
    #[error("request to {url} failed after {attempts} attempts: {message}")]
    Request {
        /// The chat-completions URL.
        url: String,
        /// Requests made.
        attempts: usize,
        /// The last problem.
        message: String,
    },
    /// The endpoint answered, but not with a chat completion.
    #[error("response of {url}: {message}")]
    Response {
        /// The chat-completions URL.
        url: String,
        /// What is wrong with it.
        message: String,
    },
}

/// One chat completion.
#[derive(Debug, Clone, PartialEq)]
pub struct ChatAnswer {
    /// The assistant's text (content parts joined).
    pub content: String,
    /// `usage.prompt_tokens`, when the server reported it.
    pub prompt_tokens: Option<usize>,
    /// `usage.completion_tokens`, when the server reported it.
    pub completion_tokens: Option<usize>,
}

/// Whether `url`'s host is a loopback address (`127.x.x.x`, `localhost`, `[::1]`).
pub fn is_loopback(url: &str) -> bool {
    let rest = url.split("://").nth(1).unwrap_or("");
    let authority = rest.split('/').next().unwrap_or("");
    let host = authority.rsplit('@').next().unwrap_or("");
    let name = if host.starts_with('[') {
        host.split(']')
            .next()
            .map(|h| format!("{h}]"))
            .unwrap_or_default()
    } else {
        host.split(':').next().unwrap_or("").to_string()
    };
    name.starts_with("127.") || name.eq_ignore_ascii_case("localhost") || name == "[::1]"
}

/// A client for one endpoint.
pub struct ChatClient {
    endpoint: ChatEndpoint,
    agent: ureq::Agent,
}

/// How one request went wrong: whether another attempt may help, and the message.
struct Failure {
    retry: bool,
    response: bool,
    message: String,
}

impl ChatClient {
    /// A client; nothing is sent until [`ChatClient::complete`].
    pub fn new(endpoint: ChatEndpoint) -> Self {
        let mut builder = ureq::Agent::config_builder()
            .timeout_global(Some(endpoint.timeout))
            .http_status_as_error(false);
        if is_loopback(&endpoint.base_url) {
            builder = builder.proxy(None);
        }
        ChatClient {
            agent: ureq::Agent::new_with_config(builder.build()),
            endpoint,
        }
    }

    /// Its endpoint.
    pub fn endpoint(&self) -> &ChatEndpoint {
        &self.endpoint
    }

    /// Posts `body` (a chat-completions request) and returns the answer.
    pub fn complete(&self, body: &Value) -> Result<ChatAnswer, ChatError> {
        let url = self.endpoint.url();
        if url.starts_with("https://") && !cfg!(feature = "vlm-tls") {
            return Err(ChatError::Request {
                url,
                attempts: 0,
                message: "https needs the `vlm-tls` feature of the models crate".into(),
            });
        }
        let attempts = self.endpoint.attempts.max(1);
        let mut last = None;
        for attempt in 0..attempts {
            if attempt > 0 {
                std::thread::sleep(Duration::from_millis(500 << (attempt - 1).min(5)));
            }
            match self.once(&url, body) {
                Ok(value) => {
                    return answer(&value).map_err(|message| ChatError::Response {
                        url: url.clone(),
                        message,
                    });
                }
                Err(failure) => {
                    let retry = failure.retry;
                    last = Some((attempt + 1, failure));
                    if !retry {
                        break;
                    }
                }
            }
        }
        let (made, failure) = last.expect("at least one attempt");
        Err(if failure.response {
            ChatError::Response {
                url,
                message: failure.message,
            }
        } else {
            ChatError::Request {
                url,
                attempts: made,
                message: failure.message,
            }
        })
    }

    fn once(&self, url: &str, body: &Value) -> Result<Value, Failure> {
        let request_failed = |message: String| Failure {
            retry: true,
            response: false,
            message,
        };
        let mut request = self
            .agent
            .post(url)
            .header("Content-Type", "application/json");
        if let Some(key) = &self.endpoint.api_key {
            request = request.header("Authorization", &format!("Bearer {key}"));
        }
        let mut response = request
            .send_json(body)
            .map_err(|e| request_failed(e.to_string()))?;
        let status = response.status().as_u16();
        let text = response
            .body_mut()
            .read_to_string()
            .map_err(|e| request_failed(format!("reading the response body: {e}")))?;
        if status >= 400 {
            return Err(Failure {
                retry: status == 429 || status >= 500,
                response: false,
                message: format!(
                    "HTTP {status}: {}",
                    text.chars().take(300).collect::<String>()
                ),
            });
        }
        serde_json::from_str(&text).map_err(|e| Failure {
            retry: true,
            response: true,
            message: format!("not JSON ({e})"),
        })
    }
}

fn answer(value: &Value) -> Result<ChatAnswer, String> {
    let usage = |key: &str| {
        value
            .get("usage")
            .and_then(|u| u.get(key))
            .and_then(Value::as_u64)
            .map(|n| n as usize)
    };
    Ok(ChatAnswer {
        content: parse_chat_response(value)?,
        prompt_tokens: usage("prompt_tokens"),
        completion_tokens: usage("completion_tokens"),
    })
}

/// Extracts the answer text from a chat-completions response.
pub fn parse_chat_response(v: &Value) -> Result<String, String> {
    if let Some(err) = v.get("error") {
        let msg = err
            .get("message")
            .and_then(Value::as_str)
            .map(str::to_string);
        return Err(format!(
            "endpoint error: {}",
            msg.unwrap_or_else(|| err.to_string())
        ));
    }
    let content = v
        .get("choices")
        .and_then(|c| c.get(0))
        .and_then(|c| c.get("message"))
        .and_then(|m| m.get("content"))
        .ok_or("no choices[0].message.content")?;
    match content {
        Value::String(s) => Ok(s.clone()),
        Value::Array(parts) => Ok(parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join("")),
        other => Err(format!("content is neither text nor parts: {other}")),
    }
}
