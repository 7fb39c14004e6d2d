//! `mapping map-bag` on 200 real Kinect RGB-D frames of the 7-Scenes kitchen (no LiDAR):
//! free-space regions from the depth image, and object nodes for the chairs, the table, the
//! mugs and the TV — one node per physical object, each where its detections put it.
//! Needs ../shared/data (bag and models); with `SPINE_REQUIRE_DATA=1` missing data fails.

mod common;

use std::collections::BTreeMap;
use std::process::Command;

use semantic_map::{DeltaBatch, NodeKind, SemanticMap};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn kitchen_objects_and_free_space_from_rgbd() {
    let Some(bag) = common::shared("bags/7scenes_redkitchen_200.mcap") else {
        return;
    };
    let Some(_) = common::shared("models/yolox/yolox_nano.onnx") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("pipeline_7scenes_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A hand-held camera: regions 1 m apart for a person-sized footprint.
    let profile = dir.join("handheld.json");
    std::fs::write(
        &profile,
        r#"{"robot": "handheld", "node_spacing": 1.0, "footprint_radius": 0.25}"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mapping"))
        .args([
            "map-bag",
            bag.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .args(["--labels", "chair,table,mug,tv"])
        .args(["--profile", profile.to_str().unwrap()])
        .env("SPINE_MODELS_DIR", bag.parent().unwrap().join("../models"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}\n{stderr}");
    assert!(out.status.success(), "{stderr}");

    let map = semantic_map::read_prior_map_file(&dir.join("map.json")).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    // Free space from depth: regions, connected.
    assert_eq!(summary["free_space_from"], "depth");
    assert!(
        map.regions().count() >= 2,
        "{} regions",
        map.regions().count()
    );
    assert_eq!(summary["frames"], 200);
    assert!(
        summary["frames_detected"].as_u64().unwrap() >= 150,
        "{summary}"
    );

    // The objects: chairs, the table, mugs, the TV.
    let objects: Vec<_> = map.objects().collect();
    let mut by_label: BTreeMap<&str, Vec<[f64; 3]>> = BTreeMap::new();
    for o in &objects {
        let p = [o.position.x, o.position.y, o.position.z.unwrap_or(0.0)];
        by_label.entry(o.label.as_str()).or_default().push(p);
        assert!(o.confidence.is_some_and(|c| c > 0.0), "{}", o.name);
        assert!(
            o.first_seen.is_some() && o.last_seen >= o.first_seen,
            "{}",
            o.name
        );
        assert!(o.robot.is_some(), "{}", o.name);
    }
    println!(
        "objects by label: {:?}",
        by_label
            .iter()
            .map(|(l, v)| (l, v.len()))
            .collect::<Vec<_>>()
    );
    for label in ["chair", "table", "mug", "tv"] {
        assert!(
            by_label.contains_key(label),
            "no {label} node: {by_label:?}"
        );
    }
    // One node per physical object: no two nodes of one label within 0.5 m.
    for (label, ps) in &by_label {
        for i in 0..ps.len() {
            for j in i + 1..ps.len() {
                let d = ((ps[i][0] - ps[j][0]).powi(2)
                    + (ps[i][1] - ps[j][1]).powi(2)
                    + (ps[i][2] - ps[j][2]).powi(2))
                .sqrt();
                assert!(
                    d >= 0.5,
                    "two {label} nodes {d:.2} m apart: {:?} {:?}",
                    ps[i],
                    ps[j]
                );
            }
        }
    }
    // Each node lies within 0.3 m of the median back-projected depth of its detections (the
    // localised detections of its label nearest to it).
    let obs: Vec<(String, [f64; 3])> = std::fs::read_to_string(dir.join("observations.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let p = &v["point_in_map"];
            (
                v["label"].as_str().unwrap().to_string(),
                [
                    p[0].as_f64().unwrap(),
                    p[1].as_f64().unwrap(),
                    p[2].as_f64().unwrap(),
                ],
            )
        })
        .collect();
    let dist = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut too_far = Vec::new();
    for o in &objects {
        let at = [o.position.x, o.position.y, o.position.z.unwrap_or(0.0)];
        let mine: Vec<&[f64; 3]> = obs
            .iter()
            .filter(|(l, p)| {
                *l == o.label
                    && objects
                        .iter()
                        .filter(|n| n.label == o.label)
                        .map(|n| {
                            dist(
                                p,
                                &[n.position.x, n.position.y, n.position.z.unwrap_or(0.0)],
                            )
                        })
                        .fold(f64::INFINITY, f64::min)
                        == dist(p, &at)
                    && dist(p, &at) < 1.0
            })
            .map(|(_, p)| p)
            .collect();
        assert!(mine.len() >= 3, "{}: {} detections", o.name, mine.len());
        let m = [0, 1, 2].map(|k| median(mine.iter().map(|p| p[k]).collect()));
        let d = dist(&m, &at);
        println!(
            "{:<24} at ({:6.2}, {:6.2}, {:5.2}) conf {:.2}: {:3} detections, median ({:6.2}, {:6.2}, {:5.2}), {:.3} m away",
            o.name,
            at[0],
            at[1],
            at[2],
            o.confidence.unwrap_or(0.0),
            mine.len(),
            m[0],
            m[1],
            m[2],
            d
        );
        if d > 0.3 {
            too_far.push(format!("{} ({d:.2} m)", o.name));
        }
    }
    assert!(
        too_far.is_empty(),
        "farther than 0.3 m from the median of their detections: {}",
        too_far.join(", ")
    );
    // Object–region visibility edges, and the delta stream rebuilds the same map.
    assert!(map.object_connections().count() >= 1);
    let mut rebuilt = SemanticMap::new();
    for line in std::fs::read_to_string(dir.join("deltas.jsonl"))
        .unwrap()
        .lines()
    {
        let b: DeltaBatch = serde_json::from_str(line).unwrap();
        rebuilt.apply(&b).unwrap();
    }
    assert_eq!(
        rebuilt
            .nodes()
            .filter(|n| n.kind == NodeKind::Object)
            .count(),
        objects.len()
    );
    assert_eq!(summary["objects"].as_u64().unwrap() as usize, objects.len());
    assert!(summary["tracks"].as_u64().unwrap() as usize >= objects.len());
    std::fs::remove_dir_all(&dir).ok();
}
