//! `mapping uav-fly --image IMG --mask MASK --gsd M --altitude A --out DIR [--variant
//! paper|skeleton]`: a virtual UAV flight over an orthoimage, writing `DIR/map.json`
//! (prior-map format), `DIR/overlay.png`, `DIR/deltas.json` (one batch per footprint) and,
//! with `--truth`, `DIR/metrics.json`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_json::json;

use mapping::uav::eval::{EvalParams, centre_lines_from_geojson, evaluate};
use mapping::uav::geotiff::GeoImage;
use mapping::uav::mask_backend::decode_mask;
use mapping::uav::overlay::{OverlayLayers, overlay};
use mapping::uav::{
    BinaryMask, EnuOrigin, FlightConfig, Intrinsics, MaskEncoding, MaskSegmenter, Variant, fly,
};
use semantic_map::write_prior_map;

/// Which road-graph algorithm.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum VariantArg {
    /// The paper's: one node per image.
    Paper,
    /// The full road skeleton per image, merged across images.
    Skeleton,
}

/// Arguments of `uav-fly`.
#[derive(clap::Args)]
pub struct Args {
    /// Orthoimage (GeoTIFF uint8/uint16, or PNG).
    #[arg(long)]
    image: PathBuf,
    /// Road mask of the orthoimage (GeoTIFF or PNG; 0 background, non-zero road).
    #[arg(long)]
    mask: PathBuf,
    /// Orthoimage metres per pixel.
    #[arg(long)]
    gsd: f64,
    /// Flight altitude above ground, metres.
    #[arg(long)]
    altitude: f64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Road-graph algorithm.
    #[arg(long, value_enum, default_value = "skeleton")]
    variant: VariantArg,
    /// Footprint overlap in [0, 0.9].
    #[arg(long, default_value_t = 0.3)]
    overlap: f64,
    /// Virtual camera horizontal field of view, degrees.
    #[arg(long, default_value_t = 60.0)]
    hfov: f64,
    /// Virtual camera size, pixels (WIDTHxHEIGHT).
    #[arg(long, default_value = "640x480")]
    camera: String,
    /// Ground-truth centre lines (GeoJSON in the image's CRS): prints and writes metrics.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Robot name in the map.
    #[arg(long, default_value = "uav_1")]
    robot: String,
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Runs `uav-fly`.
pub fn run(args: Args) -> Result<ExitCode> {
    let start = Instant::now();
    let (cw, ch) = args
        .camera
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .with_context(|| format!("--camera {:?}: expected WIDTHxHEIGHT", args.camera))?;
    let image_bytes = read(&args.image)?;
    let image_what = args.image.display().to_string();
    let (grey, width, height, georef) =
        if image_bytes.starts_with(b"II*\0") || image_bytes.starts_with(b"MM\0*") {
            let img = GeoImage::decode(&image_bytes, &image_what)?;
            (img.to_grey8(), img.width, img.height, img.georef)
        } else {
            let img = image::load_from_memory(&image_bytes)
                .with_context(|| format!("{image_what}: not a readable image"))?
                .to_luma8();
            (img.as_raw().clone(), img.width(), img.height(), None)
        };
    let mask_what = args.mask.display().to_string();
    let mut labels = decode_mask(
        &read(&args.mask)?,
        &mask_what,
        MaskEncoding::Binary { class: 1 },
    )?;
    if (labels.width, labels.height) != (width, height) {
        bail!(
            "mask {mask_what} is {}×{} pixels but the image {image_what} is {width}×{height}",
            labels.width,
            labels.height
        );
    }
    if !labels.labels.contains(&1) {
        bail!("mask {mask_what} is empty: no road (non-zero) pixel");
    }
    let classes = vec!["background".to_string(), "road".to_string()];
    labels.classes = classes.clone();
    let variant = match args.variant {
        VariantArg::Paper => Variant::Paper,
        VariantArg::Skeleton => Variant::Skeleton,
    };
    for (flag, value) in [("--gsd", args.gsd), ("--altitude", args.altitude)] {
        if !(value > 0.0 && value.is_finite()) {
            bail!("{flag} {value}: must be a positive number of metres");
        }
    }
    if !(0.0..=0.9).contains(&args.overlap) {
        bail!("--overlap {}: must be in [0, 0.9]", args.overlap);
    }
    let mut cfg = FlightConfig::new(args.gsd, args.altitude, variant);
    cfg.camera = Intrinsics::from_hfov(cw, ch, args.hfov)?;
    cfg.overlap = args.overlap;
    cfg.robot = args.robot.clone();
    match &georef {
        Some(g) if g.epsg == Some(4326) || g.pixel_scale[0] < 0.01 => {
            let [lon, lat] = g.model_from_pixel(0.0, 0.0);
            cfg.origin = EnuOrigin::new(lat, lon, 0.0)?;
        }
        _ => eprintln!(
            "warning: {image_what} has no geographic georeferencing; the ENU origin is lat 0, lon 0"
        ),
    }
    let mut segmenter = MaskSegmenter::new(classes)?;
    let flight = fly(&grey, &labels, &cfg, &mut segmenter)?;
    for w in &flight.warnings {
        eprintln!("warning: {w}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let map_path = args.out.join("map.json");
    std::fs::write(&map_path, write_prior_map(&flight.map))
        .with_context(|| format!("cannot write {}", map_path.display()))?;
    let deltas_path = args.out.join("deltas.json");
    std::fs::write(&deltas_path, serde_json::to_string(&flight.batches)?)
        .with_context(|| format!("cannot write {}", deltas_path.display()))?;
    let road = BinaryMask::from_labels(&labels, 1);
    let truth = match &args.truth {
        Some(path) => {
            let g = georef.with_context(|| {
                format!("--truth needs a georeferenced image; {image_what} has no tie point")
            })?;
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            centre_lines_from_geojson(&text, &g, args.gsd)
                .with_context(|| path.display().to_string())?
        }
        None => Vec::new(),
    };
    let layers = OverlayLayers {
        road: Some(&road),
        footprints: flight.footprints.iter().map(|f| f.corners).collect(),
        truth: &truth,
    };
    let png = overlay(&grey, width, height, args.gsd, &flight.graph, &layers);
    let png_path = args.out.join("overlay.png");
    png.save(&png_path)
        .with_context(|| format!("cannot write {}", png_path.display()))?;
    let n = flight.footprints.len().max(1) as f64;
    let t = flight.timings;
    let mut report = json!({
        "variant": match variant { Variant::Paper => "paper", Variant::Skeleton => "skeleton" },
        "footprints": flight.footprints.len(),
        "regions": flight.map.regions().count(),
        "objects": flight.map.objects().count(),
        "region_connections": flight.map.region_connections().count(),
        "batches": flight.batches.len(),
        "ms_per_footprint": {
            "render": t.render_s / n * 1e3,
            "segment": t.segment_s / n * 1e3,
            "graph": t.graph_s / n * 1e3,
            "delta": t.delta_s / n * 1e3,
        },
        "total_s": start.elapsed().as_secs_f64(),
    });
    if !truth.is_empty() {
        let e = evaluate(
            &flight.graph,
            &truth,
            &road,
            args.gsd,
            &EvalParams::default(),
        );
        report["metrics"] = serde_json::to_value(&e)?;
        let metrics_path = args.out.join("metrics.json");
        std::fs::write(&metrics_path, serde_json::to_string_pretty(&e)?)
            .with_context(|| format!("cannot write {}", metrics_path.display()))?;
    }
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}
