//! `mapping map-info FILE [--json]`: counts of a prior-map or map JSON file.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use serde_json::json;

use semantic_map::{Connectivity, read_prior_map_file};

/// Arguments of `map-info`.
#[derive(clap::Args)]
pub struct Args {
    /// The prior-map or map JSON file.
    file: PathBuf,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

/// Writes to stdout; a closed pipe (`| head`) ends quietly instead of panicking.
fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

/// Runs `map-info`.
pub fn run(args: Args) -> Result<ExitCode> {
    let map = read_prior_map_file(&args.file)?;
    let regions = map.regions().count();
    let objects = map.objects().count();
    let region_connections = map.region_connections().count();
    let object_connections = map.object_connections().count();
    let components = map.component_count();
    let robot_locations = map.robot_locations();
    if args.json {
        let report = json!({
            "regions": regions,
            "objects": objects,
            "region_connections": region_connections,
            "object_connections": object_connections,
            "components": components,
            "robot_location": map.init_location(),
            "robot_locations": robot_locations,
        });
        print_out(&format!("{report}\n"));
    } else {
        use std::fmt::Write;
        let mut out = String::new();
        let traversable = map.components(Connectivity::Traversable).len();
        let init = map.init_location().unwrap_or("(none)");
        let _ = writeln!(out, "{}", args.file.display());
        let _ = writeln!(out, "  regions             {regions}");
        let _ = writeln!(out, "  objects             {objects}");
        let _ = writeln!(out, "  region_connections  {region_connections}");
        let _ = writeln!(out, "  object_connections  {object_connections}");
        let _ = writeln!(out, "  components          {components}");
        let _ = writeln!(out, "  drivable components {traversable}");
        let _ = writeln!(out, "  robot_location      {init}");
        for (robot, region) in robot_locations {
            let _ = writeln!(out, "    {robot:<17} {}", region.unwrap_or("(unknown)"));
        }
        print_out(&out);
    }
    Ok(ExitCode::SUCCESS)
}
