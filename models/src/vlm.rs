//! Vision-language model client for any OpenAI-compatible chat-completions endpoint
//! (vLLM, llama.cpp server, Ollama, OpenAI, ...): image + question → answer.
//!
//! Settings come from explicit configuration first, then from the environment:
//! `SPINE_VLM_BASE_URL` (else `OPENAI_BASE_URL`), `SPINE_VLM_MODEL`, `SPINE_VLM_API_KEY`
//! (else `OPENAI_API_KEY`; optional). Without a base URL and a model the outcome is
//! [`ModelError::VlmNotConfigured`]. Requests go through [`crate::openai::ChatClient`]: plain
//! `http://` works out of the box, `https://` needs the crate feature `vlm-tls`, a loopback
//! endpoint is never reached through a proxy.

use std::io::Cursor;
use std::time::Duration;

use base64::Engine;
use image::RgbImage;
use serde_json::{Value, json};

use crate::error::{ModelError, Result};
pub use crate::openai::parse_chat_response;
use crate::openai::{ChatClient, ChatEndpoint, ChatError};

/// Environment variable for the endpoint base URL (e.g. `http://127.0.0.1:8000/v1`).
pub const ENV_BASE_URL: &str = "SPINE_VLM_BASE_URL";
/// Environment variable for the model name.
pub const ENV_MODEL: &str = "SPINE_VLM_MODEL";
/// Environment variable for the API key.
pub const ENV_API_KEY: &str = "SPINE_VLM_API_KEY";

/// A vision-language model: answers a question about an image.
pub trait Vlm {
    /// Asks `question` about `image`; returns the model's text answer.
    fn ask(&mut self, image: &RgbImage, question: &str) -> Result<String>;

    /// Describes the place and the objects in `image` (for region/object descriptions).
    fn describe(&mut self, image: &RgbImage) -> Result<String> {
        self.ask(image, DESCRIBE_PROMPT)
    }
}

/// The question [`Vlm::describe`] asks.
pub const DESCRIBE_PROMPT: &str = "Describe this place and the notable objects in it in one or two \
    short sentences, for a robot's semantic map.";

/// Endpoint settings of an OpenAI-compatible VLM.
#[derive(Debug, Clone, PartialEq)]
pub struct VlmConfig {
    /// Base URL up to and including the API version, e.g. `http://host:8000/v1`.
    pub base_url: String,
    /// Model name sent in each request.
    pub model: String,
    /// Bearer token, if the endpoint needs one.
    pub api_key: Option<String>,
    /// Whole-request timeout.
    pub timeout: Duration,
    /// Maximum answer length in tokens.
    pub max_tokens: u32,
    /// Longest image side sent (larger images are downscaled first).
    pub max_image_side: u32,
}

/// Partial settings, e.g. from a configuration file; missing fields fall back to the
/// environment.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
pub struct VlmSettings {
    /// Base URL.
    pub base_url: Option<String>,
    /// Model name.
    pub model: Option<String>,
    /// API key.
    pub api_key: Option<String>,
}

impl VlmConfig {
    /// Resolves settings: explicit values first, then the process environment.
    pub fn resolve(settings: &VlmSettings) -> Result<Self> {
        Self::resolve_with(settings, |k| std::env::var(k).ok())
    }

    /// Only from the environment.
    pub fn from_env() -> Result<Self> {
        Self::resolve(&VlmSettings::default())
    }

    /// Like [`Self::resolve`] with a custom variable lookup (for tests and embedding).
    pub fn resolve_with(
        settings: &VlmSettings,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self> {
        let nonempty =
            |v: Option<String>| v.map(|s| s.trim().to_string()).filter(|s| !s.is_empty());
        let base_url = nonempty(settings.base_url.clone())
            .or_else(|| nonempty(env(ENV_BASE_URL)))
            .or_else(|| nonempty(env("OPENAI_BASE_URL")));
        let model = nonempty(settings.model.clone()).or_else(|| nonempty(env(ENV_MODEL)));
        let api_key = nonempty(settings.api_key.clone())
            .or_else(|| nonempty(env(ENV_API_KEY)))
            .or_else(|| nonempty(env("OPENAI_API_KEY")));
        let mut missing = Vec::new();
        if base_url.is_none() {
            missing.push(format!("base URL (config `base_url` or {ENV_BASE_URL})"));
        }
        if model.is_none() {
            missing.push(format!("model (config `model` or {ENV_MODEL})"));
        }
        if !missing.is_empty() {
            return Err(ModelError::VlmNotConfigured {
                hint: format!("missing {}", missing.join(" and ")),
            });
        }
        let base_url = base_url.unwrap_or_default();
        if !(base_url.starts_with("http://") || base_url.starts_with("https://")) {
            return Err(ModelError::VlmNotConfigured {
                hint: format!("base URL `{base_url}` must start with http:// or https://"),
            });
        }
        Ok(Self {
            base_url,
            model: model.unwrap_or_default(),
            api_key,
            timeout: Duration::from_secs(60),
            max_tokens: 512,
            max_image_side: 1024,
        })
    }

    /// The chat-completions URL.
    pub fn endpoint(&self) -> String {
        ChatEndpoint {
            base_url: self.base_url.clone(),
            api_key: None,
            timeout: self.timeout,
            attempts: 1,
        }
        .url()
    }
}

/// Encodes an image as a `data:image/jpeg;base64,...` URL.
pub fn image_data_url(image: &RgbImage, max_side: u32) -> Result<String> {
    crate::imaging::check_nonempty(image, "VLM image")?;
    let side = image.width().max(image.height());
    let scaled;
    let img = if max_side > 0 && side > max_side {
        let r = max_side as f32 / side as f32;
        let w = ((image.width() as f32 * r).round() as u32).max(1);
        let h = ((image.height() as f32 * r).round() as u32).max(1);
        scaled = crate::imaging::resize_bilinear(image, w, h);
        &scaled
    } else {
        image
    };
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Jpeg)
        .map_err(|e| ModelError::BadImage {
            what: "VLM image".into(),
            message: format!("JPEG encoding failed: {e}"),
        })?;
    Ok(format!(
        "data:image/jpeg;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(buf.into_inner())
    ))
}

/// Client for an OpenAI-compatible vision chat endpoint (one request per question, through
/// [`ChatClient`]).
pub struct OpenAiVlm {
    config: VlmConfig,
    client: ChatClient,
}

impl OpenAiVlm {
    /// Creates a client (no request is sent until [`Vlm::ask`]).
    pub fn new(config: VlmConfig) -> Self {
        let client = ChatClient::new(ChatEndpoint {
            base_url: config.base_url.clone(),
            api_key: config.api_key.clone(),
            timeout: config.timeout,
            attempts: 1,
        });
        Self { config, client }
    }

    /// Client from the environment, or [`ModelError::VlmNotConfigured`].
    pub fn from_env() -> Result<Self> {
        Ok(Self::new(VlmConfig::from_env()?))
    }

    /// Its settings.
    pub fn config(&self) -> &VlmConfig {
        &self.config
    }

    /// The JSON request body sent for one question.
    pub fn request_body(&self, image: &RgbImage, question: &str) -> Result<Value> {
        let url = image_data_url(image, self.config.max_image_side)?;
        Ok(json!({
            "model": self.config.model,
            "messages": [{
                "role": "user",
                "content": [
                    {"type": "text", "text": question},
                    {"type": "image_url", "image_url": {"url": url}}
                ]
            }],
            "max_tokens": self.config.max_tokens,
            "temperature": 0
        }))
    }
}

impl Vlm for OpenAiVlm {
    fn ask(&mut self, image: &RgbImage, question: &str) -> Result<String> {
        if question.trim().is_empty() {
            return Err(ModelError::InvalidInput("empty VLM question".into()));
        }
        let body = self.request_body(image, question)?;
        match self.client.complete(&body) {
            Ok(answer) => Ok(answer.content),
            Err(ChatError::Request { url, message, .. }) => {
                Err(ModelError::VlmRequest { url, message })
            }
            Err(ChatError::Response { url, message }) => {
                Err(ModelError::VlmResponse { url, message })
            }
        }
    }
}

/// A VLM that is not there: every question yields [`ModelError::VlmNotConfigured`].
#[derive(Debug, Clone)]
pub struct NoVlm {
    /// Why no VLM is available.
    pub hint: String,
}

impl Vlm for NoVlm {
    fn ask(&mut self, _image: &RgbImage, _question: &str) -> Result<String> {
        Err(ModelError::VlmNotConfigured {
            hint: self.hint.clone(),
        })
    }
}

/// The configured VLM, or a [`NoVlm`] explaining what is missing.
pub fn vlm_from_settings(settings: &VlmSettings) -> Box<dyn Vlm + Send> {
    match VlmConfig::resolve(settings) {
        Ok(c) => Box::new(OpenAiVlm::new(c)),
        Err(ModelError::VlmNotConfigured { hint }) => Box::new(NoVlm { hint }),
        Err(e) => Box::new(NoVlm {
            hint: e.to_string(),
        }),
    }
}
