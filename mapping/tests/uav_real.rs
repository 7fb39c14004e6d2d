//! Real data: the SpaceNet Las Vegas GeoTIFFs (panchromatic image, road mask) and their
//! GeoJSON centre lines in `../shared/data/aerial/`. Skips loudly when absent.
//!
//! The fast tests run in the normal (debug) suite; the full evaluation of both variants
//! with the default 640×480 camera is `#[ignore]`d here and run in release by
//! `bench/uav_eval.sh`.

use std::path::PathBuf;

use mapping::uav::eval::{EvalParams, Evaluation, centre_lines_from_geojson, evaluate, junctions};
use mapping::uav::geo::Intrinsics;
use mapping::uav::geotiff::{GeoImage, GeoPixels};
use mapping::uav::mask_backend::decode_mask;
use mapping::uav::{
    BinaryMask, EnuOrigin, FlightConfig, MaskEncoding, MaskSegmenter, Variant, fly,
};
use models::LabelMap;

const GSD: f64 = 0.3;

fn data(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/aerial")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIPPED: real data {} is absent", p.display());
        assert!(
            std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
            "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
        );
        None
    }
}

struct Scene {
    grey: Vec<u8>,
    labels: LabelMap,
    lines: Vec<Vec<[f64; 2]>>,
    origin: EnuOrigin,
}

fn scene() -> Option<Scene> {
    let (pan, mask, roads) = (
        data("spacenet_vegas_pan.tif")?,
        data("spacenet_vegas_road_mask.tif")?,
        data("spacenet_vegas_roads.geojson")?,
    );
    let img = GeoImage::decode(&std::fs::read(&pan).unwrap(), "pan").unwrap();
    let georef = img.georef.expect("georeferenced");
    let mut labels = decode_mask(
        &std::fs::read(&mask).unwrap(),
        "mask",
        MaskEncoding::Binary { class: 1 },
    )
    .unwrap();
    labels.classes = vec!["background".into(), "road".into()];
    let lines =
        centre_lines_from_geojson(&std::fs::read_to_string(&roads).unwrap(), &georef, GSD).unwrap();
    let [lon, lat] = georef.model_from_pixel(0.0, 0.0);
    Some(Scene {
        grey: img.to_grey8(),
        labels,
        lines,
        origin: EnuOrigin::new(lat, lon, 0.0).unwrap(),
    })
}

#[test]
fn geotiff_tags_and_centre_lines_line_up_with_the_mask() {
    let Some(pan) = data("spacenet_vegas_pan.tif") else {
        return;
    };
    let Some(mask) = data("spacenet_vegas_road_mask.tif") else {
        return;
    };
    let img = GeoImage::decode(&std::fs::read(&pan).unwrap(), "pan").unwrap();
    assert_eq!((img.width, img.height), (1300, 1300));
    assert!(matches!(img.pixels, GeoPixels::U16(_)));
    let g = img.georef.unwrap();
    assert_eq!(g.epsg, Some(4326));
    assert!(
        !g.pixel_is_point,
        "PixelIsArea: the tie point is the top-left pixel's corner"
    );
    assert!(
        (g.tie_model[0] + 115.2338076).abs() < 1e-9 && (g.tie_model[1] - 36.1423377).abs() < 1e-7
    );
    assert!((g.pixel_scale[0] - 2.7e-6).abs() < 1e-12 && (g.pixel_scale[1] - 2.7e-6).abs() < 1e-12);
    let m = GeoImage::decode(&std::fs::read(&mask).unwrap(), "mask").unwrap();
    assert!(matches!(m.pixels, GeoPixels::U8(_)));
    assert_eq!(m.georef, Some(g), "image and mask share the georeferencing");
    let Some(sc) = scene() else { return };
    let road = BinaryMask::from_labels(&sc.labels, 1);
    assert!((road.count() as f64 / 1300.0 / 1300.0 - 0.0334).abs() < 0.001);
    // Centre lines projected with tie point and pixel scale fall on the mask.
    let d = road.distance_to_set().unwrap();
    let (mut on, mut all) = (0, 0);
    for l in &sc.lines {
        for s in l.windows(2) {
            let n = 200;
            for k in 0..n {
                let t = k as f64 / n as f64;
                let (x, y) = (
                    s[0][0] + t * (s[1][0] - s[0][0]),
                    s[0][1] + t * (s[1][1] - s[0][1]),
                );
                let (c, r) = ((x / GSD) as i64, (-y / GSD) as i64);
                if (0..1300).contains(&c) && (0..1300).contains(&r) {
                    all += 1;
                    on += (d[(r * 1300 + c) as usize] == 0.0) as usize;
                }
            }
        }
    }
    assert!(
        on as f64 / all as f64 > 0.99,
        "{on}/{all} centre-line samples on the mask"
    );
    assert_eq!(sc.lines.len(), 9);
    assert_eq!(junctions(&sc.lines, 2.0).len(), 4);
}

fn run(sc: &Scene, variant: Variant, camera: Intrinsics) -> (Evaluation, usize) {
    let mut cfg = FlightConfig::new(GSD, 120.0, variant);
    cfg.camera = camera;
    cfg.origin = sc.origin;
    let mut seg = MaskSegmenter::new(sc.labels.classes.clone()).unwrap();
    let r = fly(&sc.grey, &sc.labels, &cfg, &mut seg).unwrap();
    let road = BinaryMask::from_labels(&sc.labels, 1);
    let e = evaluate(&r.graph, &sc.lines, &road, GSD, &EvalParams::default());
    eprintln!(
        "{variant:?} {}x{}: {} footprints, {e:?}",
        camera.width,
        camera.height,
        r.footprints.len()
    );
    (e, r.footprints.len())
}

fn check_must_show(e: &Evaluation) {
    assert!(e.node_distance_median_m <= 3.0, "{e:?}");
    assert!(e.coverage >= 0.9, "{e:?}");
    assert_eq!(e.junctions_found, e.junctions, "{e:?}");
    assert_eq!(e.edges_off_road, 0, "{e:?}");
}

/// Fast: a 320×240 camera (coarser than the orthoimage) in the debug suite.
#[test]
fn real_flight_skeleton_small_camera_meets_the_targets() {
    let Some(sc) = scene() else { return };
    let (e, n) = run(
        &sc,
        Variant::Skeleton,
        Intrinsics::from_hfov(320, 240, 60.0).unwrap(),
    );
    assert!(n >= 12);
    check_must_show(&e);
}

/// Full evaluation, release: both variants with the default camera. The paper variant's
/// figures are printed, and only its node accuracy is asserted (one node per image cannot
/// cover the roads, and its joins cut across blocks).
#[test]
#[ignore = "release evaluation: bench/uav_eval.sh"]
fn real_flight_full_evaluation_both_variants() {
    let Some(sc) = scene() else { return };
    let cam = Intrinsics::from_hfov(640, 480, 60.0).unwrap();
    let (sk, _) = run(&sc, Variant::Skeleton, cam);
    check_must_show(&sk);
    let (pa, _) = run(&sc, Variant::Paper, cam);
    assert!(pa.node_distance_median_m <= 3.0, "{pa:?}");
    assert_eq!(pa.junctions_found, pa.junctions, "{pa:?}");
}

/// Deterministic corruption of a mask, as a segmenter might err: `fp` false-positive blobs
/// off the road, `holes` holes in the road (radii 2–`r` px), seeded.
fn corrupt(labels: &LabelMap, fp: usize, holes: usize, r: i64, seed: u64) -> LabelMap {
    let mut s = seed.max(1);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (w, h) = (labels.width as i64, labels.height as i64);
    let mut out = labels.clone();
    let road: Vec<usize> = (0..labels.labels.len())
        .filter(|&i| labels.labels[i] == 1)
        .collect();
    let mut disc = |cx: i64, cy: i64, rad: i64, value: u16| {
        for y in (cy - rad).max(0)..(cy + rad + 1).min(h) {
            for x in (cx - rad).max(0)..(cx + rad + 1).min(w) {
                if (x - cx).pow(2) + (y - cy).pow(2) <= rad * rad {
                    out.labels[(y * w + x) as usize] = value;
                }
            }
        }
    };
    for _ in 0..fp {
        let (x, y) = ((next() % w as u64) as i64, (next() % h as u64) as i64);
        disc(x, y, 2 + (next() % (r as u64 - 1)) as i64, 1);
    }
    for _ in 0..holes {
        let i = road[(next() % road.len() as u64) as usize] as i64;
        disc(i % w, i / w, 2 + (next() % (r as u64 - 1)) as i64, 0);
    }
    out
}

/// Robustness, release: both variants on masks corrupted by false-positive blobs and holes
/// (figures printed; reported in docs/uav_mapping.md).
#[test]
#[ignore = "release evaluation: bench/uav_eval.sh"]
fn real_flight_noisy_masks() {
    let Some(sc) = scene() else { return };
    let cam = Intrinsics::from_hfov(640, 480, 60.0).unwrap();
    let road = BinaryMask::from_labels(&sc.labels, 1);
    for (fp, holes, r) in [(100, 0, 6), (0, 150, 4), (300, 300, 6)] {
        let noisy = Scene {
            labels: corrupt(&sc.labels, fp, holes, r, 7),
            grey: sc.grey.clone(),
            lines: sc.lines.clone(),
            origin: sc.origin,
        };
        for variant in [Variant::Skeleton, Variant::Paper] {
            let mut cfg = FlightConfig::new(GSD, 120.0, variant);
            cfg.camera = cam;
            cfg.origin = noisy.origin;
            let mut seg = MaskSegmenter::new(noisy.labels.classes.clone()).unwrap();
            let res = fly(&noisy.grey, &noisy.labels, &cfg, &mut seg).unwrap();
            // Judged against the clean mask and the true centre lines.
            let e = evaluate(&res.graph, &noisy.lines, &road, GSD, &EvalParams::default());
            eprintln!(
                "noise fp={fp} holes={holes} r<={r} {variant:?}: nodes {} edges {} median {:.2} m p90 {:.2} m coverage {:.3} junctions {}/{} edges off road {} ({:.0} m)",
                e.nodes,
                e.edges,
                e.node_distance_median_m,
                e.node_distance_p90_m,
                e.coverage,
                e.junctions_found,
                e.junctions,
                e.edges_off_road,
                e.off_road_length_m
            );
        }
    }
}
