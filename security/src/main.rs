//! `secure-config --robots spot,husky,jackal,uav --out DIR [--listen tls/0.0.0.0:7447]
//! [--connect tls/HOST:7447] [--host NAME]... [--days 365] [--basestation-dir PATH]`:
//! generates a secure zenoh deployment (CA, certificates, passwords, configs with access
//! control). See docs/security.md.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use security::{DEFAULT_CONNECT, DEFAULT_LISTEN, Deployment, DeploymentSpec};

#[derive(Parser, Debug)]
#[command(
    name = "secure-config",
    about = "Generate a secure SPINE-HT zenoh deployment: CA, TLS certificates, passwords, zenoh configs with access control"
)]
struct Args {
    /// Robot names, comma-separated (each gets a certificate, a password and a config).
    #[arg(long, value_delimiter = ',', required = true)]
    robots: Vec<String>,
    /// Output folder (created; files in it are replaced).
    #[arg(long)]
    out: PathBuf,
    /// Endpoints the basestation listens on.
    #[arg(long, default_values_t = [DEFAULT_LISTEN.to_string()])]
    listen: Vec<String>,
    /// Endpoints the agents connect to (the basestation's address; its host goes into the
    /// basestation certificate).
    #[arg(long, default_values_t = [DEFAULT_CONNECT.to_string()])]
    connect: Vec<String>,
    /// More host names or IP addresses of the basestation for its certificate.
    #[arg(long)]
    host: Vec<String>,
    /// Certificate validity, days.
    #[arg(long, default_value_t = 365)]
    days: u32,
    /// Where the basestation/ folder will be installed (the config names its users.txt by
    /// absolute path); default: where it is written.
    #[arg(long)]
    basestation_dir: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let spec = DeploymentSpec {
        robots: args.robots,
        listen: args.listen,
        connect: args.connect,
        hosts: args.host,
        days: args.days,
    };
    let deployment = Deployment::generate(&spec).context("generating the deployment")?;
    let written = deployment
        .write(&args.out, args.basestation_dir.as_deref())
        .context("writing the deployment")?;
    println!(
        "basestation: {} (users {})",
        written.basestation_config.display(),
        written.users_file.display()
    );
    for (robot, path) in &written.agent_configs {
        println!("agent {robot}: {}", path.display());
    }
    println!(
        "CA: {} (keep {} offline)",
        written.ca.0.display(),
        written.ca.1.display()
    );
    Ok(())
}
