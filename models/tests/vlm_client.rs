//! The VLM client against a small HTTP server on 127.0.0.1 started by the test.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::mpsc;
use std::thread;

use models::vlm::{VlmConfig, VlmSettings, vlm_from_settings};
use models::{ModelError, OpenAiVlm, RgbImage, Vlm};

/// Serves `n` requests with the given (status, body) replies; sends each request's
/// (request line, headers, body) back through the channel.
fn serve(replies: Vec<(u16, String)>) -> (String, mpsc::Receiver<(String, Vec<String>, String)>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    let (tx, rx) = mpsc::channel();
    thread::spawn(move || {
        for (status, body) in replies {
            let (s, _) = l.accept().unwrap();
            s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
                .unwrap();
            let mut r = BufReader::new(s.try_clone().unwrap());
            let mut line = String::new();
            r.read_line(&mut line).unwrap();
            let mut headers = Vec::new();
            let mut len = 0usize;
            loop {
                let mut h = String::new();
                r.read_line(&mut h).unwrap();
                let h = h.trim_end().to_string();
                if h.is_empty() {
                    break;
                }
                if let Some(v) = h.to_ascii_lowercase().strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap();
                }
                headers.push(h);
            }
            let mut b = vec![0u8; len];
            r.read_exact(&mut b).unwrap();
            tx.send((
                line.trim_end().to_string(),
                headers,
                String::from_utf8(b).unwrap(),
            ))
            .unwrap();
            let mut s = s;
            write!(
                s,
                "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            )
            .unwrap();
        }
    });
    (format!("http://{addr}/v1"), rx)
}

fn config(base: &str, key: Option<&str>) -> VlmConfig {
    let s = VlmSettings {
        base_url: Some(base.into()),
        model: Some("test-vlm".into()),
        api_key: key.map(String::from),
    };
    VlmConfig::resolve_with(&s, |_| None).unwrap()
}

fn image() -> RgbImage {
    RgbImage::from_fn(64, 32, |x, y| image::Rgb([x as u8 * 4, y as u8 * 8, 128]))
}

#[test]
fn asks_with_base64_image_and_returns_answer() {
    let reply = r#"{"id":"x","choices":[{"index":0,"message":{"role":"assistant","content":"A red chair."}}]}"#;
    let (base, rx) = serve(vec![(200, reply.into())]);
    let mut vlm = OpenAiVlm::new(config(&base, Some("sekret")));
    let a = vlm.ask(&image(), "What is in the image?").unwrap();
    assert_eq!(a, "A red chair.");
    let (line, headers, body) = rx.recv().unwrap();
    assert_eq!(line, "POST /v1/chat/completions HTTP/1.1");
    assert!(
        headers
            .iter()
            .any(|h| h == "authorization: Bearer sekret" || h == "Authorization: Bearer sekret"),
        "{headers:?}"
    );
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["model"], "test-vlm");
    let content = &v["messages"][0]["content"];
    assert_eq!(content[0]["text"], "What is in the image?");
    let url = content[1]["image_url"]["url"].as_str().unwrap();
    let b64 = url
        .strip_prefix("data:image/jpeg;base64,")
        .expect("data URL");
    use base64::Engine;
    let jpeg = base64::engine::general_purpose::STANDARD
        .decode(b64)
        .unwrap();
    let back = image::load_from_memory(&jpeg).unwrap();
    assert_eq!((back.width(), back.height()), (64, 32));
}

#[test]
fn content_parts_are_joined() {
    let reply = r#"{"choices":[{"message":{"content":[{"type":"text","text":"two "},{"type":"text","text":"bottles"}]}}]}"#;
    let (base, rx) = serve(vec![(200, reply.into())]);
    let mut vlm = OpenAiVlm::new(config(&base, None));
    assert_eq!(vlm.ask(&image(), "count bottles").unwrap(), "two bottles");
    let (_, headers, _) = rx.recv().unwrap();
    assert!(
        !headers
            .iter()
            .any(|h| h.to_ascii_lowercase().starts_with("authorization")),
        "{headers:?}"
    );
}

#[test]
fn http_errors_and_garbage_are_clear_errors() {
    let (base, _rx) = serve(vec![
        (401, r#"{"error":{"message":"bad key"}}"#.into()),
        (200, "this is not json".into()),
        (200, r#"{"choices":[]}"#.into()),
    ]);
    let mut vlm = OpenAiVlm::new(config(&base, None));
    let e = vlm.ask(&image(), "q").unwrap_err();
    assert!(
        matches!(e, ModelError::VlmRequest { .. }) && e.to_string().contains("401"),
        "{e}"
    );
    assert!(e.to_string().contains("bad key"), "{e}");
    let e = vlm.ask(&image(), "q").unwrap_err();
    assert!(
        matches!(e, ModelError::VlmResponse { .. }) && e.to_string().contains("not JSON"),
        "{e}"
    );
    let e = vlm.ask(&image(), "q").unwrap_err();
    assert!(matches!(e, ModelError::VlmResponse { .. }), "{e}");
}

#[test]
fn unreachable_endpoint_is_a_request_error() {
    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut vlm = OpenAiVlm::new(config(&format!("http://127.0.0.1:{port}/v1"), None));
    let e = vlm.ask(&image(), "q").unwrap_err();
    assert!(matches!(e, ModelError::VlmRequest { .. }), "{e}");
    assert!(e.to_string().contains(&port.to_string()), "{e}");
}

#[test]
fn not_configured_is_explicit() {
    let e = VlmConfig::resolve_with(&VlmSettings::default(), |_| None).unwrap_err();
    assert!(matches!(e, ModelError::VlmNotConfigured { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("no VLM configured")
            && msg.contains("SPINE_VLM_BASE_URL")
            && msg.contains("SPINE_VLM_MODEL"),
        "{msg}"
    );
    // Environment fallback.
    let c = VlmConfig::resolve_with(&VlmSettings::default(), |k| match k {
        "SPINE_VLM_BASE_URL" => Some("http://127.0.0.1:9/v1/".into()),
        "SPINE_VLM_MODEL" => Some("m".into()),
        "OPENAI_API_KEY" => Some("k".into()),
        _ => None,
    })
    .unwrap();
    assert_eq!(c.endpoint(), "http://127.0.0.1:9/v1/chat/completions");
    assert_eq!(c.api_key.as_deref(), Some("k"));
    let e = VlmConfig::resolve_with(
        &VlmSettings {
            base_url: Some("ftp://x".into()),
            model: Some("m".into()),
            api_key: None,
        },
        |_| None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("ftp://x"), "{e}");
    let mut none = models::NoVlm {
        hint: "nothing set".into(),
    };
    assert!(matches!(
        none.ask(&image(), "q"),
        Err(ModelError::VlmNotConfigured { .. })
    ));
    let _ = vlm_from_settings; // constructor exists for callers
}

#[test]
fn empty_question_and_empty_image_are_rejected() {
    let mut vlm = OpenAiVlm::new(config("http://127.0.0.1:9/v1", None));
    assert!(matches!(
        vlm.ask(&image(), "  "),
        Err(ModelError::InvalidInput(_))
    ));
    assert!(matches!(
        vlm.ask(&RgbImage::new(0, 0), "q"),
        Err(ModelError::BadImage { .. })
    ));
}

#[test]
fn loopback_endpoints_are_recognised_for_the_no_proxy_rule() {
    use models::openai::is_loopback;
    for url in [
        "http://127.0.0.1:8000/v1",
        "http://127.3.2.1/v1",
        "http://localhost:11434/v1",
        "http://LOCALHOST/v1",
        "http://[::1]:8000/v1",
        "http://user:key@127.0.0.1:8000/v1",
    ] {
        assert!(is_loopback(url), "{url}");
    }
    for url in [
        "https://api.openai.com/v1",
        "http://10.0.0.5:8000/v1",
        "http://localhost.example.com/v1",
        "http://example.com/v1?next=http://127.0.0.1",
    ] {
        assert!(!is_loopback(url), "{url}");
    }
}
