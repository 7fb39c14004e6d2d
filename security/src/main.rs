//! `secure-config --robots spot,husky,jackal,uav --out DIR [--listen tls/0.0.0.0:7447]
//! [--connect tls/HOST:7447] [--host NAME]... [--days 365] [--basestation-dir PATH]`:
//! generates a secure zenoh deployment (CA, certificates, passwords, configs with access
//! control). The same as `basestation secure-config`. See docs/security.md.

use anyhow::Result;
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    name = "secure-config",
    about = "Generate a secure SPINE-HT zenoh deployment: CA, TLS certificates, passwords, zenoh configs with access control"
)]
struct Cli {
    #[command(flatten)]
    args: security::SecureConfigArgs,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    print!("{}", security::run_command(&cli.args)?);
    Ok(())
}
