//! A virtual UAV flight over an orthoimage: nadir camera footprints along a lawnmower path
//! with overlap, each rendered as the camera at that altitude would see it (every camera
//! pixel's ray met with the ground and sampled from the orthoimage and its mask), segmented
//! by the mask backend, georegistered from a simulated GPS fix and attitude, and added to
//! the road graph; one delta batch per footprint.
//!
//! Ground frame: x = column × gsd (east), y = −row × gsd (north), origin at the
//! orthoimage's top-left corner; this is the ENU frame of `origin`.

use std::time::Instant;

use bags::{Header, NavSatFix};
use models::{LabelMap, RgbImage, Segmenter};
use nalgebra::{UnitQuaternion, Vector3};

use semantic_map::delta::DeltaBatch;
use semantic_map::map::SemanticMap;

use super::frames::Variant;
use super::frames::{FrameMapper, FrameMapperConfig, SegmentedFrame};
use super::geo::{
    CameraPose, DEFAULT_MAX_RANGE_M, EnuOrigin, Georegistration, Intrinsics, body_from_camera_nadir,
};
use super::graph::RoadGraph;
use super::mask_backend::MaskSegmenter;
use super::paper::PaperParams;
use super::raster::BinaryMask;
use super::skeleton::SkeletonParams;
use super::{Result, UavError, bad};

/// Settings of a flight.
#[derive(Debug, Clone)]
pub struct FlightConfig {
    /// Orthoimage metres per pixel.
    pub gsd_m: f64,
    /// Flight altitude above the ground, metres.
    pub altitude_m: f64,
    /// The virtual camera.
    pub camera: Intrinsics,
    /// Overlap of neighbouring footprints, both directions, in [0, 0.9].
    pub overlap: f64,
    /// The road-graph algorithm.
    pub variant: Variant,
    /// Geodetic origin of the ENU frame (the orthoimage's top-left corner).
    pub origin: EnuOrigin,
    /// The UAV's robot name in the map.
    pub robot: String,
    /// Paper-variant settings.
    pub paper: PaperParams,
    /// Skeleton-variant settings.
    pub skeleton: SkeletonParams,
    /// Object components smaller than this (camera pixels) are ignored.
    pub min_object_px: usize,
}

impl FlightConfig {
    /// Defaults: 640×480 camera with a 60° horizontal FOV, 30 % overlap, robot `uav_1`.
    pub fn new(gsd_m: f64, altitude_m: f64, variant: Variant) -> Self {
        FlightConfig {
            gsd_m,
            altitude_m,
            camera: Intrinsics::from_hfov(640, 480, 60.0).expect("valid default camera"),
            overlap: 0.3,
            variant,
            origin: EnuOrigin {
                lat_deg: 0.0,
                lon_deg: 0.0,
                alt_m: 0.0,
            },
            robot: "uav_1".into(),
            paper: PaperParams::default(),
            skeleton: SkeletonParams::default(),
            min_object_px: 20,
        }
    }
}

/// One camera footprint of the flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Camera centre and heading `[x, y, yaw]` (ENU metres, radians from east).
    pub waypoint: [f64; 3],
    /// Ground corners (ENU) of the image's top-left, top-right, bottom-right, bottom-left.
    pub corners: [[f64; 2]; 4],
    /// Camera pixels whose ground point lies outside the orthoimage.
    pub outside_px: usize,
    /// Road pixels the segmenter returned.
    pub road_px: usize,
    /// Graph nodes after this footprint.
    pub nodes_after: usize,
}

/// Seconds spent, summed over footprints.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlightTimings {
    /// Rendering the camera view.
    pub render_s: f64,
    /// The segmenter.
    pub segment_s: f64,
    /// Georegistration and road graph (and objects).
    pub graph_s: f64,
    /// Map snapshot and diff into a delta batch.
    pub delta_s: f64,
}

/// What a flight produced.
#[derive(Debug, Clone)]
pub struct FlightResult {
    /// Footprints in flight order.
    pub footprints: Vec<Footprint>,
    /// One delta batch per footprint (seq 1, 2, …).
    pub batches: Vec<DeltaBatch>,
    /// The final road graph.
    pub graph: RoadGraph,
    /// The final semantic map (all batches applied).
    pub map: SemanticMap,
    /// Things worth a warning (footprints without road, pixels outside the image).
    pub warnings: Vec<String>,
    /// Time spent.
    pub timings: FlightTimings,
}

/// Lawnmower waypoints `[x, y, yaw]` covering a `width_m`×`height_m` area (x east from 0,
/// y south from 0 as negative north) with lanes along east, alternating direction, for a
/// footprint `along_m` long (flight direction) and `across_m` wide.
pub fn lawnmower(
    width_m: f64,
    height_m: f64,
    along_m: f64,
    across_m: f64,
    overlap: f64,
) -> Vec<[f64; 3]> {
    let positions = |extent: f64, size: f64| -> Vec<f64> {
        if size >= extent {
            return vec![extent / 2.0];
        }
        let step = size * (1.0 - overlap);
        let n = ((extent - size) / step).ceil() as usize + 1;
        (0..n)
            .map(|k| size / 2.0 + (extent - size) * k as f64 / (n - 1) as f64)
            .collect()
    };
    let xs = positions(width_m, along_m);
    let ys = positions(height_m, across_m);
    let mut out = Vec::new();
    for (lane, &y) in ys.iter().enumerate() {
        let east = lane % 2 == 0;
        let yaw = if east { 0.0 } else { std::f64::consts::PI };
        let row: Vec<f64> = if east {
            xs.clone()
        } else {
            xs.iter().rev().copied().collect()
        };
        for x in row {
            out.push([x, -y, yaw]);
        }
    }
    out
}

/// Flies over `grey` (orthoimage, 8-bit, row-major) with ground-truth `labels` (same size,
/// class names as the segmenter's), segmenting each footprint with `segmenter`.
pub fn fly(
    grey: &[u8],
    labels: &LabelMap,
    cfg: &FlightConfig,
    segmenter: &mut MaskSegmenter,
) -> Result<FlightResult> {
    check_inputs(grey, labels, cfg)?;
    let road_class = road_class(segmenter, labels)?;
    let classes: Vec<String> = segmenter.classes().to_vec();
    let cam = cfg.camera;
    let (width_m, height_m) = (
        labels.width as f64 * cfg.gsd_m,
        labels.height as f64 * cfg.gsd_m,
    );
    let along = cam.height as f64 * cfg.altitude_m / cam.fy;
    let across = cam.width as f64 * cfg.altitude_m / cam.fx;
    let mut warnings = coverage_warnings(cfg, along, across, width_m, height_m);
    let mut mapper = FrameMapper::new(FrameMapperConfig {
        variant: cfg.variant,
        paper: cfg.paper,
        skeleton: cfg.skeleton,
        min_object_px: cfg.min_object_px,
        same_object_m: 3.0,
    });
    let m_per_px_cam = cam.ground_sample_distance(cfg.altitude_m);
    let pixel_area_m2 = m_per_px_cam * m_per_px_cam;
    let mut footprints = Vec::new();
    let mut batches = Vec::new();
    let mut timings = FlightTimings::default();
    let waypoints = lawnmower(width_m, height_m, along, across, cfg.overlap);
    for (k, wp) in waypoints.iter().enumerate() {
        let what = format!("footprint {k}");
        let stamp = k as f64 + 1.0;
        let geo = georegister(cfg, wp, stamp)?;
        let t0 = Instant::now();
        let (image, truth, outside) = render(grey, labels, cfg.gsd_m, &geo, &what)?;
        let t1 = Instant::now();
        let seg = segment(segmenter, &what, truth, &image)?;
        let t2 = Instant::now();
        let road = BinaryMask::from_labels(&seg, road_class);
        let road_px = road.count();
        if road_px == 0 {
            warnings.push(format!("{what}: empty mask, no road pixels"));
        }
        let objects = object_masks(&seg, &classes, road_class);
        mapper.add(&SegmentedFrame {
            what: &what,
            road: &road,
            objects: &objects,
            geo: &geo,
            pixel_area_m2,
        })?;
        let t3 = Instant::now();
        batches.push(mapper.delta(&cfg.robot, k as u64 + 1, stamp)?);
        let t4 = Instant::now();
        timings.render_s += (t1 - t0).as_secs_f64();
        timings.segment_s += (t2 - t1).as_secs_f64();
        timings.graph_s += (t3 - t2).as_secs_f64();
        timings.delta_s += (t4 - t3).as_secs_f64();
        if outside > 0 {
            warnings.push(format!(
                "{what}: {outside} camera pixels fall outside the orthoimage"
            ));
        }
        footprints.push(Footprint {
            waypoint: *wp,
            corners: ground_corners(&geo, &what, wp),
            outside_px: outside,
            road_px,
            nodes_after: mapper.graph().nodes.len(),
        });
    }
    let map = mapper.published().clone();
    Ok(FlightResult {
        footprints,
        batches,
        graph: mapper.into_graph(),
        map,
        warnings,
        timings,
    })
}

/// The orthoimage and its mask agree in size, and the flight settings are in range.
fn check_inputs(grey: &[u8], labels: &LabelMap, cfg: &FlightConfig) -> Result<()> {
    let (w, h) = (labels.width, labels.height);
    if w == 0 || h == 0 || labels.labels.len() != w as usize * h as usize {
        return Err(bad(
            "orthoimage mask",
            format!("{} labels for {w}×{h} pixels", labels.labels.len()),
        ));
    }
    if grey.len() != labels.labels.len() {
        return Err(bad(
            "orthoimage",
            format!(
                "{} pixels but its mask is {w}×{h} ({} pixels): wrong size",
                grey.len(),
                labels.labels.len()
            ),
        ));
    }
    if !(cfg.gsd_m > 0.0 && cfg.gsd_m.is_finite()) {
        return Err(bad(
            "ground sample distance",
            format!("{} m per pixel must be positive", cfg.gsd_m),
        ));
    }
    if !(cfg.altitude_m > 0.0 && cfg.altitude_m.is_finite()) {
        return Err(bad(
            "flight altitude",
            format!("{} m must be positive", cfg.altitude_m),
        ));
    }
    if !(0.0..=0.9).contains(&cfg.overlap) {
        return Err(bad(
            "footprint overlap",
            format!("{} must be in [0, 0.9]", cfg.overlap),
        ));
    }
    Ok(())
}

/// The segmenter's road class, which the orthoimage's mask must contain.
fn road_class(segmenter: &MaskSegmenter, labels: &LabelMap) -> Result<u16> {
    let road_class = segmenter
        .classes()
        .iter()
        .position(|c| c == "road")
        .ok_or_else(|| bad("mask backend", "no class named \"road\""))? as u16;
    if !labels.labels.contains(&road_class) {
        return Err(UavError::EmptyMask {
            what: "orthoimage mask".into(),
            class: "road".into(),
        });
    }
    Ok(road_class)
}

/// Warnings about a footprint larger than the image or a camera finer than the orthoimage.
fn coverage_warnings(
    cfg: &FlightConfig,
    along: f64,
    across: f64,
    width_m: f64,
    height_m: f64,
) -> Vec<String> {
    let mut warnings = Vec::new();
    if along > width_m || across > height_m {
        warnings.push(format!(
            "footprint {along:.0}×{across:.0} m is larger than the image ({width_m:.0}×{height_m:.0} m): \
             parts of the view lie outside it"
        ));
    }
    let m_per_px_cam = cfg.camera.ground_sample_distance(cfg.altitude_m);
    if m_per_px_cam < cfg.gsd_m * 0.5 {
        warnings.push(format!(
            "camera resolution {m_per_px_cam:.3} m/px is finer than the orthoimage's {:.3} m/px: \
             the view is upsampled",
            cfg.gsd_m
        ));
    }
    warnings
}

/// The camera's georegistration at waypoint `wp`, through the real path from a simulated GPS
/// fix and attitude.
fn georegister(cfg: &FlightConfig, wp: &[f64; 3], stamp: f64) -> Result<Georegistration> {
    let (lat, lon, alt) = cfg
        .origin
        .geodetic_from_enu(&Vector3::new(wp[0], wp[1], cfg.altitude_m));
    let fix = NavSatFix {
        header: Header {
            stamp: bags::Time::from_nanos((stamp * 1e9) as u64),
            frame_id: "gps".into(),
        },
        status: 0,
        service: 1,
        latitude: lat,
        longitude: lon,
        altitude: alt,
        ..Default::default()
    };
    let attitude = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), wp[2]);
    let pose = CameraPose::from_fix(
        &cfg.origin,
        &fix,
        &attitude,
        &body_from_camera_nadir(),
        DEFAULT_MAX_RANGE_M,
    )?;
    Ok(Georegistration {
        intrinsics: cfg.camera,
        pose,
        ground_z: 0.0,
    })
}

/// The segmenter's labels for `image` (its mask queued first from the rendered truth).
fn segment(
    segmenter: &mut MaskSegmenter,
    what: &str,
    truth: LabelMap,
    image: &RgbImage,
) -> Result<LabelMap> {
    segmenter.push(what, truth)?;
    segmenter
        .segment(image)
        .map_err(|source| UavError::Segmenter {
            what: what.to_string(),
            source: Box::new(source),
        })
}

/// One mask per object class present (every class but road and background).
fn object_masks(seg: &LabelMap, classes: &[String], road_class: u16) -> Vec<(String, BinaryMask)> {
    (0..classes.len() as u16)
        .filter(|&c| c != road_class && classes[c as usize] != "background")
        .map(|c| (classes[c as usize].clone(), BinaryMask::from_labels(seg, c)))
        .filter(|(_, m)| m.count() > 0)
        .collect()
}

/// Ground points of the image corners (the waypoint where a corner's ray misses the ground).
fn ground_corners(geo: &Georegistration, what: &str, wp: &[f64; 3]) -> [[f64; 2]; 4] {
    let cam = geo.intrinsics;
    [
        [0.0, 0.0],
        [cam.width as f64, 0.0],
        [cam.width as f64, cam.height as f64],
        [0.0, cam.height as f64],
    ]
    .map(|p| geo.ground_from_pixel(what, p).unwrap_or([wp[0], wp[1]]))
}

/// The camera's view of the orthoimage: grey image, true labels, and the number of pixels
/// whose ground point is outside the orthoimage (grey 0, label 0 there).
pub fn render(
    grey: &[u8],
    labels: &LabelMap,
    gsd: f64,
    geo: &Georegistration,
    what: &str,
) -> Result<(RgbImage, LabelMap, usize)> {
    let cam = geo.intrinsics;
    let (w, h) = (labels.width as i64, labels.height as i64);
    let mut img = RgbImage::new(cam.width, cam.height);
    let mut out = vec![0u16; cam.width as usize * cam.height as usize];
    let mut outside = 0;
    // The ray of pixel (u, v) is r0 + u·du + v·dv in ENU (the same ray as
    // `ground_from_pixel`, computed incrementally).
    let r = geo.pose.enu_from_camera;
    let r0 = r * nalgebra::Vector3::new(-cam.cx / cam.fx, -cam.cy / cam.fy, 1.0);
    let du = r * nalgebra::Vector3::new(1.0 / cam.fx, 0.0, 0.0);
    let dv = r * nalgebra::Vector3::new(0.0, 1.0 / cam.fy, 0.0);
    let (r0, du, dv) = ([r0.x, r0.y, r0.z], [du.x, du.y, du.z], [dv.x, dv.y, dv.z]);
    let pos = geo.pose.position_enu;
    let height = pos.z - geo.ground_z;
    let pixels: &mut [u8] = &mut img;
    for v in 0..cam.height {
        let fv = v as f64 + 0.5;
        for u in 0..cam.width {
            let fu = u as f64 + 0.5;
            let ray = [
                r0[0] + fu * du[0] + fv * dv[0],
                r0[1] + fu * du[1] + fv * dv[1],
                r0[2] + fu * du[2] + fv * dv[2],
            ];
            let norm = (ray[0] * ray[0] + ray[1] * ray[1] + ray[2] * ray[2]).sqrt();
            if height.is_nan() || height <= 0.0 || ray[2].is_nan() || ray[2] >= -0.087 * norm {
                // Let the reference path produce the error naming the pixel.
                geo.ground_from_pixel(what, [fu, fv])?;
            }
            let t = -height / ray[2];
            let g = [pos.x + ray[0] * t, pos.y + ray[1] * t];
            let (c, r) = ((g[0] / gsd).floor() as i64, (-g[1] / gsd).floor() as i64);
            if c < 0 || r < 0 || c >= w || r >= h {
                outside += 1;
                continue;
            }
            let i = (r * w + c) as usize;
            let k = (v * cam.width + u) as usize;
            pixels[3 * k..3 * k + 3].fill(grey[i]);
            out[k] = labels.labels[i];
        }
    }
    Ok((
        img,
        LabelMap {
            width: cam.width,
            height: cam.height,
            labels: out,
            classes: labels.classes.clone(),
        },
        outside,
    ))
}
