//! The `basestation` command: `plan` (first round without robots).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;

use basestation::llm::{OpenAiChat, OpenAiConfig, generate};
use basestation::offline::{OfflinePlanner, PlanningState};
use basestation::plan::plan_from_output;
use basestation::prompt::{PromptInput, build, count_tokens};
use basestation::team::parse_team;
use basestation::validate::validate;

/// The SPINE-HT basestation: plans missions for a robot team over a semantic map.
#[derive(Parser)]
#[command(name = "basestation", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Llm {
    /// The built-in offline planner (no network).
    Offline,
    /// An OpenAI-compatible endpoint (SPINE_LLM_BASE_URL, SPINE_LLM_MODEL, SPINE_LLM_API_KEY).
    Openai,
}

#[derive(Subcommand)]
enum Command {
    /// Plan the first round without robots (all start at the prior's location) and print it.
    Plan {
        /// The mission specification (text, or a file to read it from).
        #[arg(long)]
        mission: String,
        /// The team specification (text, or a file to read it from).
        #[arg(long)]
        team: String,
        /// The prior map (paper JSON).
        #[arg(long)]
        prior: PathBuf,
        /// Which planner.
        #[arg(long, value_enum, default_value = "offline")]
        llm: Llm,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// A text argument, or the contents of the file it names.
fn text_or_file(value: &str) -> Result<String> {
    let path = std::path::Path::new(value);
    if value.len() < 4096 && path.is_file() {
        return std::fs::read_to_string(path).with_context(|| format!("reading {value}"));
    }
    Ok(value.to_string())
}

fn plan(mission: &str, team: &str, prior: &PathBuf, llm: Llm, as_json: bool) -> Result<ExitCode> {
    let mission = text_or_file(mission)?;
    let team_text = text_or_file(team)?;
    let map = mapping::read_prior_map_file(prior)?;
    let team = parse_team(&team_text)?;
    let start = map.init_location().map(str::to_string);
    let robots: Vec<String> = team
        .iter()
        .map(|m| {
            format!(
                "{} ({}) at {}",
                m.robot.name,
                m.robot.platform,
                start.as_deref().unwrap_or("unknown")
            )
        })
        .collect();
    let input = PromptInput {
        mission: &mission,
        team: &team_text,
        robots,
        map: Some(&map),
        ..Default::default()
    };
    let (system, user) = build(&input);
    let mut prompt_tokens = count_tokens(&system) + count_tokens(&user);
    let mut iterations = 1;
    let (output, planner) = match llm {
        Llm::Offline => (
            OfflinePlanner::default().plan(&mission, &team, &map, &PlanningState::default()),
            "offline",
        ),
        Llm::Openai => {
            let mut chat = OpenAiChat::new(OpenAiConfig::from_env()?);
            let generation = generate(&mut chat, &input, &team, &BTreeMap::new(), &map, 3)?;
            iterations = generation.iterations;
            prompt_tokens = generation.prompt_tokens.iter().copied().max().unwrap_or(0);
            (generation.output, "openai")
        }
    };
    let (valid, feedback, tasks, dependency_graph) = match plan_from_output(&output) {
        Ok(plan) => {
            let feedback = validate(&plan, &team, &BTreeMap::new(), &map);
            (
                feedback.is_empty(),
                feedback,
                plan.task_strings(),
                output.dependency_graph.clone(),
            )
        }
        Err(feedback) => (
            false,
            feedback,
            output.tasks.clone(),
            output.dependency_graph.clone(),
        ),
    };
    if as_json {
        let report = json!({
            "tasks": tasks,
            "dependency_graph": dependency_graph,
            "valid": valid,
            "feedback": feedback,
            "iterations": iterations,
            // Offline: what one LLM generation call would send; openai: the largest call's count.
            "prompt_tokens": prompt_tokens,
            "mission_answer": output.mission_answer,
            "planner": planner,
            "grounding_explanation": output.grounding_explanation,
        });
        print_out(&format!("{report}\n"));
    } else {
        let mut out = format!(
            "team: {}\ngrounding: {}\ntasks:\n",
            output.robot_team, output.grounding_explanation
        );
        for task in &tasks {
            out.push_str(&format!("  {task}\n"));
        }
        for pair in &dependency_graph {
            out.push_str(&format!("  depends: {} -> {}\n", pair[0], pair[1]));
        }
        out.push_str(&format!("valid: {valid}\n"));
        for f in &feedback {
            out.push_str(&format!("  feedback: {f}\n"));
        }
        out.push_str(&format!(
            "prompt tokens (an LLM call would send): {prompt_tokens}\n"
        ));
        print_out(&out);
    }
    Ok(if valid {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}

/// Writes to stdout; a closed pipe (`| head`) ends quietly instead of panicking.
fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Plan {
            mission,
            team,
            prior,
            llm,
            json,
        } => plan(&mission, &team, &prior, llm, json),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
