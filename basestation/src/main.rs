//! The `basestation` command: `plan` (first round without robots), `run` (a mission with
//! live agents over zenoh) and `demo` (four simulated agents and the triage mission).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use serde_json::json;

use basestation::demo::{DemoOptions, run_demo};
use basestation::live::{Live, LiveOptions, PlannerChoice, default_listen_config, text_or_file};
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
    /// Generate a secure zenoh deployment (CA, TLS certificates, passwords, router and agent
    /// configs with access control; docs/security.md).
    SecureConfig(security::SecureConfigArgs),
    /// Run the paper's mission suite in closed loop (in-process sim agents, no network) and
    /// report success, subtasks vs. the expert, optimal assignment and tokens (docs/suite.md).
    Suite(basestation::suite::SuiteArgs),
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
    /// Run a mission with live agents over zenoh: terminal status, then a report (answer,
    /// subtasks, assignments, tokens) with a map PNG, the final map and an MCAP of the run.
    Run {
        /// The mission specification (text, or a file to read it from).
        #[arg(long)]
        mission: String,
        /// The team specification (text, or a file to read it from).
        #[arg(long)]
        team: String,
        /// The prior map (paper JSON).
        #[arg(long)]
        prior: PathBuf,
        /// Zenoh JSON5 config; default: a loopback peer listening on --listen, no scouting.
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// Endpoints the default config listens on.
        #[arg(long, default_values_t = [basestation::live::DEFAULT_LISTEN.to_string()])]
        listen: Vec<String>,
        /// Which planner.
        #[arg(long, value_enum, default_value = "offline")]
        llm: Llm,
        /// Output folder (report.json, map.png, map.json, run.mcap).
        #[arg(long, default_value = "basestation_out")]
        out: PathBuf,
        /// State folder (event log): a restarted basestation with the same folder resumes
        /// the mission. Default: OUT/state.
        #[arg(long)]
        state: Option<PathBuf>,
        /// Mission seconds per wall second (the agents' simulation speed-up).
        #[arg(long, default_value_t = 1.0)]
        time_scale: f64,
        /// Mission seconds a subtask may run before it fails.
        #[arg(long, default_value_t = 900.0)]
        deadline: f64,
        /// Mission seconds without a heartbeat before a busy robot's subtask fails.
        #[arg(long, default_value_t = 60.0)]
        silence: f64,
        /// Mission seconds a ready subtask waits while the map gives no robot a way to its
        /// target; then it fails and the planner refines.
        #[arg(long, default_value_t = 300.0)]
        unreachable_after: f64,
        /// Planning rounds at most.
        #[arg(long, default_value_t = 10)]
        max_rounds: usize,
        /// Wall seconds to wait for the whole team before the first round.
        #[arg(long, default_value_t = 30.0)]
        wait_for_team: f64,
        /// Give up after this many wall seconds.
        #[arg(long)]
        max_wall: Option<f64>,
        /// Do not record the MCAP.
        #[arg(long)]
        no_mcap: bool,
        /// Append one JSON line per applied delta batch to this file (robot, seq, stamp,
        /// created/applied Unix ns, lag_ms): the creation-to-application lag.
        #[arg(long)]
        lag_log: Option<PathBuf>,
        /// After the answer, keep receiving and applying map deltas until this mission time
        /// (seconds), then write the report.
        #[arg(long)]
        linger: Option<f64>,
        /// Wall seconds between pushes of the changed common map to each robot (it also goes
        /// with every new subtask).
        #[arg(long, default_value_t = 2.0)]
        map_every: f64,
        /// Print the report as one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The demo: four simulated agents (spot, husky, jackal, uav) in the triage park and the
    /// paper's triage mission, over zenoh on 127.0.0.1.
    Demo {
        /// The mission (text or file; default: the paper's triage mission).
        mission: Option<String>,
        /// The short variant (simulation ×20, no LiDAR mapper, at most 4 rounds).
        #[arg(long)]
        short: bool,
        /// Output folder.
        #[arg(long, default_value = "demo_out")]
        out: PathBuf,
        /// Loopback port the basestation listens on.
        #[arg(long, default_value_t = 7447)]
        port: u16,
        /// Simulated seconds per wall second (default 5; --short 20).
        #[arg(long)]
        speed: Option<f64>,
        /// Which planner (default: openai when an endpoint is configured, see `run --llm`, else offline).
        #[arg(long, value_enum)]
        llm: Option<Llm>,
        /// Give up after this many wall seconds.
        #[arg(long)]
        max_wall: Option<f64>,
        /// Print the report as one JSON object at the end.
        #[arg(long)]
        json: bool,
    },
}

fn planner_choice(llm: Llm) -> Result<PlannerChoice> {
    Ok(match llm {
        Llm::Offline => PlannerChoice::Offline,
        Llm::Openai => PlannerChoice::OpenAi(OpenAiConfig::from_env()?),
    })
}

fn print_report(report: &basestation::report::MissionReport, as_json: bool) -> ExitCode {
    if as_json {
        print_out(&format!(
            "{}\n",
            serde_json::to_string(report).unwrap_or_default()
        ));
    } else {
        print_out(&report.render());
    }
    if report.completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(4)
    }
}

#[allow(clippy::too_many_arguments)]
fn run(
    mission: &str,
    team: &str,
    prior: &Path,
    zenoh_config: Option<&Path>,
    listen: &[String],
    llm: Llm,
    out: PathBuf,
    state: Option<PathBuf>,
) -> Result<LiveOptions> {
    let mission = text_or_file(mission)?;
    let team = text_or_file(team)?;
    let prior_map = semantic_map::read_prior_map_file(prior)?;
    let state = state.unwrap_or_else(|| out.join("state"));
    let mut options = LiveOptions::new(mission, team, prior_map, out, state)?;
    options.zenoh = match zenoh_config {
        Some(path) => agent::link::load_config(path)?,
        None => default_listen_config(listen)?,
    };
    options.planner = planner_choice(llm)?;
    Ok(options)
}

fn plan(mission: &str, team: &str, prior: &Path, llm: Llm, as_json: bool) -> Result<ExitCode> {
    let mission = text_or_file(mission)?;
    let team_text = text_or_file(team)?;
    let map = semantic_map::read_prior_map_file(prior)?;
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
            OfflinePlanner::grounded().plan(&mission, &team, &map, &PlanningState::default()),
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
        Command::SecureConfig(args) => security::run_command(&args)
            .map(|text| {
                print_out(&text);
                ExitCode::SUCCESS
            })
            .map_err(anyhow::Error::from),
        Command::Suite(args) => {
            basestation::suite::run_command(&args, &basestation::offline::minilm_dir()).map(
                |(text, _)| {
                    print_out(&text);
                    ExitCode::SUCCESS
                },
            )
        }
        Command::Plan {
            mission,
            team,
            prior,
            llm,
            json,
        } => plan(&mission, &team, &prior, llm, json),
        Command::Run {
            mission,
            team,
            prior,
            zenoh_config,
            listen,
            llm,
            out,
            state,
            time_scale,
            deadline,
            silence,
            unreachable_after,
            max_rounds,
            wait_for_team,
            max_wall,
            no_mcap,
            lag_log,
            linger,
            map_every,
            json,
        } => run(
            &mission,
            &team,
            &prior,
            zenoh_config.as_deref(),
            &listen,
            llm,
            out,
            state,
        )
        .and_then(|mut options| {
            options.time_scale = time_scale;
            options.config.deadline_s = deadline;
            options.config.silence_s = silence;
            options.config.unreachable_s = unreachable_after;
            options.config.max_rounds = max_rounds;
            options.wait_for_team_s = wait_for_team;
            options.max_wall_s = max_wall;
            options.record_mcap = !no_mcap;
            options.lag_log = lag_log;
            if let Some(s) = linger
                && !(s.is_finite() && s >= 0.0)
            {
                anyhow::bail!("--linger {s} must be ≥ 0 mission seconds");
            }
            options.linger_s = linger;
            if !(map_every.is_finite() && map_every >= 0.0) {
                anyhow::bail!("--map-every {map_every} must be ≥ 0 wall seconds");
            }
            options.map_every_s = map_every;
            let report = Live::open(options)?.run()?;
            Ok(print_report(&report, json))
        }),
        Command::Demo {
            mission,
            short,
            out,
            port,
            speed,
            llm,
            max_wall,
            json,
        } => {
            let llm = llm.unwrap_or(if OpenAiConfig::from_env().is_ok() {
                Llm::Openai
            } else {
                Llm::Offline
            });
            planner_choice(llm).and_then(|planner| {
                let report = run_demo(&DemoOptions {
                    mission,
                    short,
                    out,
                    port,
                    speed,
                    planner,
                    agent_bin: None,
                    max_wall_s: max_wall,
                })?;
                Ok(print_report(&report, json))
            })
        }
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
