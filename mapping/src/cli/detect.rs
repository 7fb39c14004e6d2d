//! `mapping detect IMAGE --labels "car,person,…" [--depth FILE --intrinsics fx,fy,cx,cy
//! --depth-scale S] [--min-score 0.35] [--json]`: open-vocabulary detection on one image
//! (YOLOX + MiniLM label matching), optionally localised in 3D from a registered depth image.
//!
//! With `--json`: exactly one object `{"detections": [...]}`, each detection
//! `{label, class, score, box_xyxy: [x1, y1, x2, y2]}` in original image pixels, plus
//! `position_camera: [x, y, z]` (metres, camera optical frame; `null` when the box holds too
//! little valid depth) when `--depth` is given. Labels no backend class matches are named on
//! stderr.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use models::localize::{DepthImage, Intrinsics, LocalizeOptions, localize_detections};
use models::{
    DetectOptions, Detections, Detector, MiniLmEmbedder, OpenVocabYolox, SessionOptions, Yolox,
};

/// Arguments of `detect`.
#[derive(clap::Args)]
pub struct Args {
    /// The colour image (PNG or JPEG).
    image: PathBuf,
    /// Comma-separated labels to detect, e.g. "car,person,parked car".
    #[arg(long)]
    labels: String,
    /// A depth image registered to the colour image (16-bit PNG).
    #[arg(long, requires = "intrinsics")]
    depth: Option<PathBuf>,
    /// Depth camera intrinsics "fx,fy,cx,cy" in depth-image pixels.
    #[arg(long, requires = "depth")]
    intrinsics: Option<String>,
    /// Depth units per metre (TUM: 5000; most sensors: 1000).
    #[arg(long, default_value_t = 1000.0)]
    depth_scale: f64,
    /// Minimum detection score.
    #[arg(long, default_value_t = 0.35)]
    min_score: f32,
    /// NMS IoU threshold.
    #[arg(long, default_value_t = 0.45)]
    nms_iou: f32,
    /// Folder holding `yolox/` and `minilm/` (default: $SPINE_MODELS_DIR, else
    /// ../shared/data/models).
    #[arg(long)]
    models_dir: Option<PathBuf>,
    /// Print exactly one JSON object.
    #[arg(long)]
    json: bool,
}

pub use models::folder::models_dir;

/// Splits `--labels` on commas; trims; drops empty and repeated labels.
pub fn parse_labels(s: &str) -> Result<Vec<String>> {
    let mut out: Vec<String> = Vec::new();
    for l in s.split(',').map(str::trim) {
        if !l.is_empty() && !out.iter().any(|o| o == l) {
            out.push(l.to_string());
        }
    }
    if out.is_empty() {
        bail!(
            "--labels {s:?}: empty label set; give at least one label, e.g. --labels \"car,person\""
        );
    }
    Ok(out)
}

fn detect(
    dir: &Path,
    image: &models::RgbImage,
    labels: &[String],
    opts: &DetectOptions,
) -> Result<Detections> {
    let session = SessionOptions::default();
    let yolox = Yolox::from_dir(&dir.join("yolox"), &session)?;
    // Labels that all name detector classes need no text embedder.
    if labels.iter().all(|l| yolox.class_index(l).is_some()) {
        let mut yolox = yolox;
        return Ok(yolox.detect(image, labels, opts)?);
    }
    let embedder = MiniLmEmbedder::from_dir(&dir.join("minilm"), &session)?;
    let mut detector = OpenVocabYolox::new(yolox, Box::new(embedder))?;
    Ok(detector.detect(image, labels, opts)?)
}

fn round(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

/// Runs `detect`.
pub fn run(args: Args) -> Result<ExitCode> {
    let labels = parse_labels(&args.labels)?;
    let opts = DetectOptions {
        min_score: args.min_score,
        nms_iou: args.nms_iou,
    };
    models::detector::check_options(&opts).context("--min-score / --nms-iou")?;
    if !(args.depth_scale.is_finite() && args.depth_scale > 0.0) {
        bail!(
            "--depth-scale {}: must be depth units per metre, > 0 (TUM: 5000)",
            args.depth_scale
        );
    }
    let intrinsics = args
        .intrinsics
        .as_deref()
        .map(Intrinsics::parse)
        .transpose()
        .context("--intrinsics")?;
    // Read every input before loading models, so bad files fail fast.
    let image = models::imaging::load_image(&args.image)?;
    let depth = match &args.depth {
        Some(p) => Some(
            DepthImage::load_png(p, (1.0 / args.depth_scale) as f32)
                .with_context(|| format!("--depth {}", p.display()))?,
        ),
        None => None,
    };
    let dir = models_dir(args.models_dir);
    let found = detect(&dir, &image, &labels, &opts)?;
    if !found.not_detectable.is_empty() {
        eprintln!(
            "warning: not detectable by this detector (no matching class): {}",
            found.not_detectable.join(", ")
        );
    }
    let positions: Option<Vec<Option<[f64; 3]>>> = match (&depth, &intrinsics) {
        (Some(depth), Some(k)) => Some(
            localize_detections(
                &found.detections,
                image.dimensions(),
                depth,
                k,
                None,
                &LocalizeOptions::default(),
            )
            .with_context(|| {
                format!(
                    "localising in {}",
                    args.depth
                        .as_ref()
                        .map_or(String::new(), |p| p.display().to_string())
                )
            })?
            .into_iter()
            .map(|l| l.position_camera)
            .collect(),
        ),
        _ => None,
    };
    if args.json {
        let detections: Vec<Value> = found
            .detections
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let mut v = json!({
                    "label": d.label,
                    "class": d.class,
                    "score": d.score,
                    "box_xyxy": d.box_xyxy,
                });
                if let Some(p) = &positions {
                    v["position_camera"] = match p[i] {
                        Some(p) => json!(p.map(|c| round(c, 4))),
                        None => Value::Null,
                    };
                }
                v
            })
            .collect();
        println!("{}", json!({ "detections": detections }));
    } else {
        println!(
            "{}: {} detection(s) for {}",
            args.image.display(),
            found.detections.len(),
            labels.join(", ")
        );
        for (i, d) in found.detections.iter().enumerate() {
            let b = d.box_xyxy;
            let mut line = format!(
                "  {:<16} {:<14} {:.3}  [{:.1}, {:.1}, {:.1}, {:.1}]",
                d.label, d.class, d.score, b[0], b[1], b[2], b[3]
            );
            if let Some(p) = &positions {
                match p[i] {
                    Some(p) => {
                        line += &format!("  camera ({:.2}, {:.2}, {:.2}) m", p[0], p[1], p[2])
                    }
                    None => line += "  (no valid depth in the box)",
                }
            }
            println!("{line}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
