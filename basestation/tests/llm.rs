//! The LLM path end to end against a scripted OpenAI-compatible server on 127.0.0.1: malformed
//! JSON, a hallucinated node and a cycle are each answered with the right feedback, then a
//! valid plan is accepted.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};

use basestation::llm::{ChatBackend, OpenAiChat, OpenAiConfig, generate};
use basestation::prompt::PromptInput;
use basestation::team::parse_team;
use semantic_map::parse_prior_map;

const PRIOR: &str = include_str!("../../maps/triage_prior.json");

fn plan_json(tasks: &[&str], deps: &[[&str; 2]]) -> String {
    serde_json::json!({"conceptual_checklist": [], "robot_team": "", "reasoning": "", "relevant_regions": [],
        "grounding_explanation": "", "tasking_explaination": "", "relevant_graph": "", "mission_answer": "",
        "tasks": tasks, "dependency_reasoning": "", "dependency_graph": deps, "is_extended": false}).to_string()
}

/// Serves the scripted contents in order; records each request body.
fn serve(replies: Vec<(u16, String)>) -> (String, Arc<Mutex<Vec<serde_json::Value>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    std::thread::spawn(move || {
        for (status, content) in replies {
            let Ok((mut stream, _)) = listener.accept() else {
                return;
            };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut length = 0;
            loop {
                let mut line = String::new();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                if let Some(v) = line.to_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().unwrap_or(0);
                }
            }
            let mut body = vec![0; length];
            reader.read_exact(&mut body).unwrap();
            log.lock()
                .unwrap()
                .push(serde_json::from_slice(&body).unwrap_or_default());
            let reply = if status == 200 {
                serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}],
                                   "usage": {"prompt_tokens": 1234, "completion_tokens": 56}}).to_string()
            } else {
                content
            };
            let _ = write!(
                stream,
                "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (url, seen)
}

#[test]
fn scripted_llm_replies_get_the_right_feedback() {
    let a = "ugv_navigate(region_node='ground_3', ugv_type='jackal')";
    let b = "ugv_map_region(region_node='terrain_1', ugv_type='husky')";
    let (url, seen) = serve(vec![
        (503, "{\"error\": {\"message\": \"overloaded\"}}".into()),
        (200, "{\"tasks\": [oops".into()),
        (
            200,
            plan_json(
                &["ugv_navigate(region_node='ground_7', ugv_type='jackal')"],
                &[],
            ),
        ),
        (200, plan_json(&[a, b], &[[a, b], [b, a]])),
        (
            200,
            plan_json(&["uav_explore_to(x=45.0, y=100.0)", a, b], &[[a, b]]),
        ),
    ]);
    let mut chat = OpenAiChat::new(OpenAiConfig {
        base_url: url,
        model: "test-model".into(),
        api_key: Some("sk-test".into()),
        attempts: 2,
        timeout: std::time::Duration::from_secs(10),
    });
    let map = parse_prior_map(PRIOR).unwrap();
    let team_text = "You have one Boston Dynamics Spot, one Clearpath Husky, one Clearpath Jackal, and one high-altitude UAV. The Jackal is equipped with a strong radio.";
    let team = parse_team(team_text).unwrap();
    let input = PromptInput {
        mission: "Triage the area around (45, 100).",
        team: team_text,
        map: Some(&map),
        ..Default::default()
    };
    let generation = generate(&mut chat, &input, &team, &BTreeMap::new(), &map, 4).unwrap();
    assert_eq!(
        generation.iterations, 4,
        "the 503 is retried inside one call"
    );
    assert!(
        generation.feedback[0][0].starts_with("the reply is not valid JSON"),
        "{:?}",
        generation.feedback
    );
    assert!(
        generation.feedback[1][0].contains("\"ground_7\" is not a node of the semantic graph"),
        "{:?}",
        generation.feedback
    );
    assert!(
        generation.feedback[2][0].starts_with("dependency_graph has a cycle"),
        "{:?}",
        generation.feedback
    );
    let plan = generation.plan.expect("the fourth reply is valid");
    assert_eq!(plan.tasks.len(), 3);
    assert_eq!(generation.prompt_tokens, vec![1234; 4]);
    let requests = seen.lock().unwrap();
    assert_eq!(requests.len(), 5);
    assert_eq!(requests[0]["model"], "test-model");
    assert_eq!(requests[0]["response_format"]["type"], "json_object");
    // Feedback is sent back in the next call's user message.
    let user = requests[3]["messages"][1]["content"].as_str().unwrap();
    assert!(
        user.contains("<feedback on your last answer>") && user.contains("ground_7"),
        "{user}"
    );
}

#[test]
fn unreachable_endpoint_is_an_error_not_a_panic() {
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut chat = OpenAiChat::new(OpenAiConfig {
        base_url: format!("http://127.0.0.1:{port}/v1"),
        model: "m".into(),
        api_key: None,
        attempts: 2,
        timeout: std::time::Duration::from_secs(2),
    });
    let error = chat.complete("s", "u").unwrap_err();
    assert!(
        error.to_string().contains("failed after 2 attempts"),
        "{error}"
    );
}
