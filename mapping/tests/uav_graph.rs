//! Road graphs on synthetic masks: skeleton junctions and ends, spur pruning, the paper's
//! node placement, objects near roads, merging across footprints, a whole virtual flight
//! with delta batches that replay to the final map, and bad input (empty masks, masks of
//! the wrong size, a mask backend with no mask left).

use mapping::uav::Variant;
use mapping::uav::eval::{EvalParams, evaluate, junctions};
use mapping::uav::flight::{FlightConfig, fly, lawnmower};
use mapping::uav::geo::{CameraPose, Georegistration, Intrinsics};
use mapping::uav::graph::RoadNodeKind;
use mapping::uav::objects::{add_objects, object_sightings};
use mapping::uav::paper::{PaperGraph, PaperParams, furthest_road_pixel};
use mapping::uav::skeleton::{SkeletonGraph, SkeletonParams, skeleton_graph};
use mapping::uav::{BinaryMask, MaskSegmenter, UavError};
use models::{LabelMap, RgbImage, Segmenter};
use nalgebra::Vector3;
use semantic_map::{SemanticMap, write_prior_map};

/// A mask with filled axis-aligned rectangles `[x0, y0, x1, y1)`.
fn mask(w: u32, h: u32, rects: &[[u32; 4]]) -> BinaryMask {
    let mut m = BinaryMask::new(w, h);
    for r in rects {
        for y in r[1]..r[3] {
            for x in r[0]..r[2] {
                m.data[(y * w + x) as usize] = true;
            }
        }
    }
    m
}

fn plus(w: u32, h: u32, half: u32) -> BinaryMask {
    mask(
        w,
        h,
        &[
            [0, h / 2 - half, w, h / 2 + half],
            [w / 2 - half, 0, w / 2 + half, h],
        ],
    )
}

#[test]
fn skeleton_of_a_crossing_has_one_junction_and_four_ends() {
    let m = plus(200, 160, 5);
    let g = skeleton_graph(&m, 0.3, &SkeletonParams::default());
    let junctions: Vec<_> = (0..g.vertices.len())
        .filter(|&i| g.kinds[i] == RoadNodeKind::Junction)
        .collect();
    let ends: Vec<_> = (0..g.vertices.len())
        .filter(|&i| g.kinds[i] == RoadNodeKind::End)
        .collect();
    assert_eq!(junctions.len(), 1, "{g:?}");
    assert_eq!(ends.len(), 4, "{g:?}");
    let j = g.vertices[junctions[0]];
    assert!(
        (j[0] - 100.0).abs() < 2.0 && (j[1] - 80.0).abs() < 2.0,
        "{j:?}"
    );
    // Every edge is at most spacing_m long, and every vertex lies on the road.
    for &(a, b) in &g.edges {
        let (p, q) = (g.vertices[a], g.vertices[b]);
        let len = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() * 0.3;
        assert!(len <= 6.0 + 1e-6, "edge of {len} m");
    }
    for v in &g.vertices {
        assert!(m.get(v[0] as i64, v[1] as i64), "vertex {v:?} off the road");
    }
}

#[test]
fn short_spurs_are_pruned_and_long_branches_kept() {
    // A horizontal road with a 4-px bump (a spur after thinning) and a long side road.
    let m = mask(
        240,
        100,
        &[[0, 45, 240, 55], [60, 38, 66, 45], [150, 55, 160, 100]],
    );
    let g = skeleton_graph(&m, 0.3, &SkeletonParams::default());
    let junctions = g
        .kinds
        .iter()
        .filter(|&&k| k == RoadNodeKind::Junction)
        .count();
    let ends = g.kinds.iter().filter(|&&k| k == RoadNodeKind::End).count();
    assert_eq!((junctions, ends), (1, 3), "{g:?}");
}

#[test]
fn small_holes_do_not_become_loops() {
    // A 12-px wide road with a 4×4 px dropout in the middle.
    let mut m = mask(200, 60, &[[0, 24, 200, 36]]);
    for y in 28..32 {
        for x in 98..102 {
            m.data[y * 200 + x] = false;
        }
    }
    let g = skeleton_graph(&m, 0.3, &SkeletonParams::default());
    assert_eq!(
        g.edges.len() + 1,
        g.vertices.len(),
        "a chain, no loop: {g:?}"
    );
    // With hole filling off, the hole becomes a loop.
    let p = SkeletonParams {
        max_hole_m2: 0.0,
        ..SkeletonParams::default()
    };
    let g = skeleton_graph(&m, 0.3, &p);
    assert!(g.edges.len() >= g.vertices.len(), "a loop: {g:?}");
}

#[test]
fn empty_and_tiny_masks_give_no_graph() {
    let g = skeleton_graph(&BinaryMask::new(64, 48), 0.3, &SkeletonParams::default());
    assert!(g.vertices.is_empty() && g.edges.is_empty());
    let speck = mask(64, 48, &[[10, 10, 13, 13]]);
    assert!(
        skeleton_graph(&speck, 0.3, &SkeletonParams::default())
            .vertices
            .is_empty()
    );
    assert_eq!(
        furthest_road_pixel(&BinaryMask::new(64, 48), &BinaryMask::new(64, 48), 1),
        None
    );
}

fn nadir(w: u32, h: u32, x: f64, y: f64, alt: f64) -> Georegistration {
    Georegistration {
        intrinsics: Intrinsics::from_hfov(w, h, 60.0).unwrap(),
        pose: CameraPose::nadir(Vector3::new(x, y, alt), 0.0),
        ground_z: 0.0,
    }
}

#[test]
fn paper_node_is_furthest_from_other_classes_on_the_largest_segment() {
    // Two roads; the wide one (20 px) is the largest segment; its centre line is y = 30.
    let road = mask(100, 80, &[[0, 20, 100, 40], [0, 60, 30, 64]]);
    let others = BinaryMask {
        data: road.data.iter().map(|b| !b).collect(),
        ..road.clone()
    };
    let p = furthest_road_pixel(&road, &others, 1).unwrap();
    assert!((p[1] - 30.0).abs() <= 1.0, "{p:?}");
    // Incremental joining: near → the closest node; far → the previous node.
    let mut pg = PaperGraph::new(PaperParams {
        join_radius_m: 10.0,
        min_road_area_px: 10,
    });
    let a = pg
        .add_image("img 0", 0, &road, &others, &nadir(100, 80, 0.0, 0.0, 50.0))
        .unwrap()
        .unwrap();
    let b = pg
        .add_image(
            "img 1",
            1,
            &road,
            &others,
            &nadir(100, 80, 100.0, 0.0, 50.0),
        )
        .unwrap()
        .unwrap();
    let c = pg
        .add_image("img 2", 2, &road, &others, &nadir(100, 80, 5.0, 0.0, 50.0))
        .unwrap()
        .unwrap();
    assert!(
        pg.graph.edges.contains(&(a, b)),
        "far: joined to the previous node"
    );
    assert!(
        pg.graph.edges.contains(&(a, c)),
        "near: joined to the closest node"
    );
    assert!(!pg.graph.edges.contains(&(b, c)));
    // No road: no node, no error.
    let empty = BinaryMask::new(100, 80);
    assert_eq!(
        pg.add_image("img 3", 3, &empty, &others, &nadir(100, 80, 0.0, 0.0, 50.0))
            .unwrap(),
        None
    );
    // Wrong size: an error naming the image.
    let e = pg
        .add_image(
            "img 4",
            4,
            &mask(50, 40, &[]),
            &others,
            &nadir(100, 80, 0.0, 0.0, 50.0),
        )
        .unwrap_err();
    assert!(matches!(e, UavError::WrongSize { .. }));
    assert!(
        e.to_string().contains("img 4") && e.to_string().contains("50×40"),
        "{e}"
    );
}

#[test]
fn objects_take_the_point_closest_to_the_road_and_join_the_closest_region() {
    let road = mask(100, 80, &[[0, 35, 100, 45]]);
    let car = mask(100, 80, &[[70, 10, 80, 25]]);
    let s = object_sightings(&road, &[("car".into(), car)], 5);
    assert_eq!(s.len(), 1);
    assert_eq!(
        s[0].pixel_in_image[1], 24.5,
        "bottom row of the car, next to the road"
    );
    assert_eq!(s[0].area_px, 150);
    let geo = nadir(100, 80, 50.0, -40.0, 50.0);
    let mut sk = SkeletonGraph::new(SkeletonParams::default());
    sk.add_image("img 0", 0, &road, &geo).unwrap();
    let added = add_objects(&mut sk.graph, &s, &geo, "img 0", 0.01, 3.0).unwrap();
    assert_eq!(added, 1);
    let o = &sk.graph.objects[0];
    let region = sk.graph.nodes[o.region].xy;
    let nearest = sk.graph.closest_node(o.xy).unwrap().0;
    assert_eq!(o.region, nearest, "joined to the closest region");
    let d = ((region[0] - o.xy[0]).powi(2) + (region[1] - o.xy[1]).powi(2)).sqrt();
    assert!(d < 12.0, "object {d} m from its region");
    // Seen again from another pose: the same object.
    assert_eq!(
        add_objects(&mut sk.graph, &s, &geo, "img 1", 0.01, 3.0).unwrap(),
        0
    );
    let map = sk.graph.to_semantic_map("uav_1", 1.0).unwrap();
    assert_eq!(map.objects().count(), 1);
    assert_eq!(map.object_connections().count(), 1);
}

#[test]
fn overlapping_images_merge_into_one_graph() {
    // The same straight road seen by two overlapping nadir images, 30 m apart.
    let alt = 60.0;
    let k = Intrinsics::from_hfov(160, 120, 60.0).unwrap();
    let gsd = k.ground_sample_distance(alt);
    let mut sk = SkeletonGraph::new(SkeletonParams::default());
    for (i, x) in [0.0, 30.0].into_iter().enumerate() {
        let geo = Georegistration {
            intrinsics: k,
            pose: CameraPose::nadir(Vector3::new(x, 0.0, alt), 0.0),
            ground_z: 0.0,
        };
        // Heading east, image right is south: the road along y = −10 m is the column
        // cx + 10/gsd.
        let col = (80.0 + 10.0 / gsd) as u32;
        let road = mask(160, 120, &[[col - 5, 0, col + 5, 120]]);
        sk.add_image(&format!("img {i}"), i, &road, &geo).unwrap();
    }
    let g = &sk.graph;
    let deg = g.degrees();
    assert_eq!(
        deg.iter().filter(|&&d| d == 1).count(),
        2,
        "one chain with two ends: {g:?}"
    );
    assert!(
        deg.iter().all(|&d| d <= 2),
        "no duplicate branches: {deg:?}"
    );
    for n in &g.nodes {
        assert!((n.xy[1] + 10.0).abs() < 0.5, "{:?}", n.xy);
    }
    let xs: Vec<f64> = g.nodes.iter().map(|n| n.xy[0]).collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(lo < -20.0 && hi > 50.0, "spans both images: {lo}..{hi}");
}

#[test]
fn lawnmower_covers_the_area_with_overlap() {
    let w = lawnmower(300.0, 200.0, 60.0, 80.0, 0.3);
    assert_eq!(w.first().unwrap()[..2], [30.0, -40.0]);
    assert!(
        w.iter()
            .any(|p| (p[0] - 270.0).abs() < 1e-9 && (p[1] + 160.0).abs() < 1e-9)
    );
    // Lanes alternate: the second lane flies west.
    let lane2: Vec<_> = w.iter().filter(|p| p[2] != 0.0).collect();
    assert!(!lane2.is_empty());
    let step = w[1][0] - w[0][0];
    assert!(step <= 60.0 * 0.7 + 1e-9, "along-track step {step}");
}

/// A synthetic orthoimage: a grid of roads, 0.5 m/px, with a car beside one road.
fn synthetic_ortho() -> (Vec<u8>, LabelMap, Vec<Vec<[f64; 2]>>) {
    let (w, h, gsd) = (400u32, 300u32, 0.5);
    let roads = mask(
        w,
        h,
        &[
            [0, 70, w, 80],
            [0, 220, w, 230],
            [95, 0, 105, h],
            [295, 75, 305, 225],
        ],
    );
    let car = mask(w, h, &[[200, 82, 210, 90]]);
    let labels: Vec<u16> = (0..(w * h) as usize)
        .map(|i| {
            if roads.data[i] {
                1
            } else if car.data[i] {
                2
            } else {
                0
            }
        })
        .collect();
    let grey = labels
        .iter()
        .map(|&l| [90u8, 200, 30][l as usize])
        .collect();
    let c = |px: f64, py: f64| [px * gsd, -py * gsd];
    let lines = vec![
        vec![c(0.0, 75.0), c(400.0, 75.0)],
        vec![c(0.0, 225.0), c(400.0, 225.0)],
        vec![c(100.0, 0.0), c(100.0, 300.0)],
        vec![c(300.0, 75.0), c(300.0, 225.0)],
    ];
    let classes = vec!["background".into(), "road".into(), "car".into()];
    (
        grey,
        LabelMap {
            width: w,
            height: h,
            labels,
            classes,
        },
        lines,
    )
}

fn classes() -> Vec<String> {
    vec!["background".into(), "road".into(), "car".into()]
}

#[test]
fn virtual_flight_builds_both_variants_and_deltas_replay() {
    let (grey, labels, lines) = synthetic_ortho();
    // Two crossings and two T-junctions.
    assert_eq!(junctions(&lines, 2.0).len(), 4);
    let road = BinaryMask::from_labels(&labels, 1);
    for variant in [Variant::Skeleton, Variant::Paper] {
        let mut cfg = FlightConfig::new(0.5, 60.0, variant);
        cfg.camera = Intrinsics::from_hfov(160, 120, 60.0).unwrap();
        let mut seg = MaskSegmenter::new(classes()).unwrap();
        let r = fly(&grey, &labels, &cfg, &mut seg).unwrap();
        assert_eq!(r.batches.len(), r.footprints.len());
        assert!(
            r.footprints.len() >= 12,
            "{} footprints",
            r.footprints.len()
        );
        // Replaying the batches in order gives the final map.
        let mut replay = SemanticMap::new();
        for b in &r.batches {
            replay.apply(b).unwrap();
        }
        assert_eq!(write_prior_map(&replay), write_prior_map(&r.map));
        let e = evaluate(&r.graph, &lines, &road, 0.5, &EvalParams::default());
        assert!(e.node_distance_median_m <= 1.0, "{variant:?}: {e:?}");
        assert_eq!(r.map.objects().count(), 1, "{variant:?}: the car");
        if variant == Variant::Skeleton {
            assert!(e.coverage >= 0.95, "{e:?}");
            assert_eq!(e.junctions_found, e.junctions, "{e:?}");
            assert_eq!(e.edges_off_road, 0, "{e:?}");
            assert!(e.node_distance_p90_m <= 1.0, "{e:?}");
        } else {
            assert!(e.nodes <= r.footprints.len(), "one node per image at most");
        }
    }
}

#[test]
fn bad_flight_input_is_refused_with_a_clear_error() {
    let (grey, labels, _) = synthetic_ortho();
    let mut seg = MaskSegmenter::new(classes()).unwrap();
    // Empty mask: no road anywhere.
    let empty = LabelMap {
        labels: vec![0; labels.labels.len()],
        ..labels.clone()
    };
    let e = fly(
        &grey,
        &empty,
        &FlightConfig::new(0.5, 60.0, Variant::Skeleton),
        &mut seg,
    )
    .unwrap_err();
    assert!(matches!(e, UavError::EmptyMask { .. }), "{e}");
    assert!(e.to_string().contains("no road pixels"), "{e}");
    // Image and mask of different sizes.
    let e = fly(
        &grey[..1000],
        &labels,
        &FlightConfig::new(0.5, 60.0, Variant::Skeleton),
        &mut seg,
    )
    .unwrap_err();
    assert!(e.to_string().contains("wrong size"), "{e}");
    // Nonsense settings.
    for cfg in [
        FlightConfig::new(0.0, 60.0, Variant::Paper),
        FlightConfig::new(0.5, -1.0, Variant::Paper),
    ] {
        let e = fly(&grey, &labels, &cfg, &mut seg).unwrap_err().to_string();
        assert!(
            e.contains("ground sample distance") || e.contains("flight altitude"),
            "{e}"
        );
    }
    // A segmenter without a road class.
    let mut noroad = MaskSegmenter::new(vec!["background".into(), "car".into()]).unwrap();
    let e = fly(
        &grey,
        &labels,
        &FlightConfig::new(0.5, 60.0, Variant::Paper),
        &mut noroad,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no class named \"road\""), "{e}");
    // Flying too high: the view is larger than the image; a warning, not a panic.
    let mut cfg = FlightConfig::new(0.5, 400.0, Variant::Skeleton);
    cfg.camera = Intrinsics::from_hfov(80, 60, 60.0).unwrap();
    let r = fly(&grey, &labels, &cfg, &mut seg).unwrap();
    assert!(
        r.warnings
            .iter()
            .any(|w| w.contains("larger than the image")),
        "{:?}",
        r.warnings
    );
}

#[test]
fn mask_backend_checks_sizes_and_runs_out_loudly() {
    let mut seg = MaskSegmenter::new(classes()).unwrap();
    let lm = LabelMap {
        width: 4,
        height: 3,
        labels: vec![1; 12],
        classes: vec![],
    };
    seg.push("mask a", lm.clone()).unwrap();
    seg.push("mask b", lm.clone()).unwrap();
    let got = seg.segment(&RgbImage::new(4, 3)).unwrap();
    assert_eq!(got.classes, classes());
    let e = seg.segment(&RgbImage::new(8, 6)).unwrap_err().to_string();
    assert!(
        e.contains("mask 1 (mask b)") && e.contains("4×3") && e.contains("8×6"),
        "{e}"
    );
    let e = seg.segment(&RgbImage::new(4, 3)).unwrap_err().to_string();
    assert!(e.contains("no mask left for image 2"), "{e}");
    let bad = LabelMap {
        labels: vec![7; 12],
        ..lm.clone()
    };
    let e = seg.push("mask c", bad).unwrap_err().to_string();
    assert!(e.contains("mask c") && e.contains("class index 7"), "{e}");
    let short = LabelMap {
        labels: vec![0; 5],
        ..lm
    };
    assert!(seg.push("mask d", short).is_err());
    assert!(MaskSegmenter::new(vec![]).is_err());
}

#[test]
fn rendered_view_matches_the_reference_georegistration() {
    let (grey, labels, _) = synthetic_ortho();
    let geo = Georegistration {
        intrinsics: Intrinsics::from_hfov(64, 48, 60.0).unwrap(),
        pose: CameraPose::nadir(Vector3::new(60.0, -50.0, 40.0), 2.0),
        ground_z: 0.0,
    };
    let (img, lm, outside) =
        mapping::uav::flight::render(&grey, &labels, 0.5, &geo, "view").unwrap();
    assert_eq!(outside, 0);
    for (u, v) in [(0u32, 0u32), (63, 0), (31, 24), (63, 47), (5, 40)] {
        let g = geo
            .ground_from_pixel("view", [u as f64 + 0.5, v as f64 + 0.5])
            .unwrap();
        let i = ((-g[1] / 0.5).floor() as usize) * 400 + (g[0] / 0.5).floor() as usize;
        assert_eq!(lm.at(u, v), Some(labels.labels[i]), "({u}, {v})");
        assert_eq!(img.get_pixel(u, v)[0], grey[i]);
    }
}
