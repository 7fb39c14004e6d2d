//! The multiple-hypothesis object tracker: the synthetic sequence with known truth (ID
//! switches and false tracks counted), M-of-N confirmation, duplicate merging, per-label
//! confidence, live vocabulary changes, misses in and out of view, and bad input.
//!
//! Figures: `cargo test -p mapping --test objects_tracking -- --nocapture`.

use mapping::objects::synth::{Scenario, TrackingMetrics, TruthObject, evaluate};
use mapping::objects::{ObjectsError, Observation, TrackStatus, Tracker, TrackerConfig};

fn labels(l: &[&str]) -> Vec<String> {
    l.iter().map(|s| s.to_string()).collect()
}

fn obs(label: &str, score: f32, p: [f64; 3]) -> Observation {
    Observation {
        label: label.into(),
        class: label.into(),
        score,
        point_in_map: p,
        sigma: None,
    }
}

fn run(scenario: &Scenario, config: TrackerConfig) -> TrackingMetrics {
    let frames = scenario.generate();
    let mut tracker = Tracker::new(config, &scenario.labels()).unwrap();
    evaluate(scenario, &frames, &mut tracker).unwrap()
}

fn gnn() -> TrackerConfig {
    TrackerConfig {
        max_hypotheses: 1,
        ..TrackerConfig::default()
    }
}

fn print_row(name: &str, m: &TrackingMetrics) {
    println!(
        "{name:<22} {:>6} {:>5} {:>6} {:>5} {:>8} {:>7} {:>6} {:>6} {:>5} {:>7.3} {:>4}",
        m.frames,
        m.truth_seen,
        m.observations,
        m.false_observations,
        m.confirmed_ids,
        m.id_switches,
        m.false_tracks,
        m.missed_at_end,
        m.duplicates_at_end,
        m.rmse_at_end,
        m.max_hypotheses
    );
}

fn header() {
    println!(
        "{:<22} {:>6} {:>5} {:>6} {:>5} {:>8} {:>7} {:>6} {:>6} {:>5} {:>7} {:>4}",
        "run",
        "frames",
        "truth",
        "obs",
        "fp",
        "conf_ids",
        "id_sw",
        "false",
        "missed",
        "dups",
        "rmse_m",
        "hyps"
    );
}

#[test]
fn synthetic_sequence_with_known_truth() {
    header();
    let mut total = TrackingMetrics::default();
    let mut total_gnn = TrackingMetrics::default();
    for seed in 1..=5 {
        let scenario = Scenario {
            seed,
            ..Scenario::default()
        };
        let m = run(&scenario, TrackerConfig::default());
        print_row(&format!("mht seed {seed}"), &m);
        let g = run(&scenario, gnn());
        print_row(&format!("gnn seed {seed}"), &g);
        assert_eq!(m.truth_seen, scenario.objects.len(), "every object is seen");
        assert_eq!(m.missed_at_end, 0, "seed {seed}: {m:?}");
        assert_eq!(m.false_tracks_at_end, 0, "seed {seed}: {m:?}");
        assert_eq!(m.duplicates_at_end, 0, "seed {seed}: {m:?}");
        assert!(m.rmse_at_end < 0.15, "seed {seed}: {m:?}");
        for (t, x) in [(&mut total, &m), (&mut total_gnn, &g)] {
            t.frames += x.frames;
            t.truth_seen += x.truth_seen;
            t.observations += x.observations;
            t.false_observations += x.false_observations;
            t.confirmed_ids += x.confirmed_ids;
            t.id_switches += x.id_switches;
            t.false_tracks += x.false_tracks;
            t.missed_at_end += x.missed_at_end;
            t.duplicates_at_end += x.duplicates_at_end;
            t.rmse_at_end += x.rmse_at_end / 5.0;
            t.max_hypotheses = t.max_hypotheses.max(x.max_hypotheses);
        }
    }
    print_row("mht total (5 seeds)", &total);
    print_row("gnn total (5 seeds)", &total_gnn);
    assert!(total.id_switches <= 2, "{total:?}");
    assert!(total.false_tracks <= 2, "{total:?}");
}

#[test]
fn harder_sequence_noise_and_clutter() {
    // Twice the noise, 2 false positives per frame, 65 % detection; 5 seeds.
    header();
    let (mut sw, mut sw_gnn, mut ft, mut ft_gnn) = (0, 0, 0, 0);
    for seed in 11..=15 {
        let scenario = Scenario {
            seed,
            noise_sigma: 0.15,
            noise_per_metre: 0.03,
            false_positives_per_frame: 2.0,
            detection_probability: 0.65,
            ..Scenario::default()
        };
        let m = run(&scenario, TrackerConfig::default());
        let g = run(&scenario, gnn());
        print_row(&format!("mht hard seed {seed}"), &m);
        print_row(&format!("gnn hard seed {seed}"), &g);
        assert_eq!(m.missed_at_end, 0, "{m:?}");
        assert!(m.id_switches <= 2, "{m:?}");
        assert!(m.false_tracks_at_end <= 1, "{m:?}");
        sw += m.id_switches;
        sw_gnn += g.id_switches;
        ft += m.false_tracks;
        ft_gnn += g.false_tracks;
    }
    println!(
        "hard, 5 seeds: id switches mht {sw} / gnn {sw_gnn}; false tracks mht {ft} / gnn {ft_gnn}"
    );
    assert!(sw <= 2 && ft <= 2, "mht: {sw} switches, {ft} false tracks");
}

#[test]
fn two_close_objects_keep_their_ids() {
    // Two chairs 0.7 m apart, noise 0.12 m, seen from 2 m for 60 frames.
    let scenario = Scenario {
        objects: vec![
            TruthObject {
                label: "chair".into(),
                point_in_map: [3.0, 0.0, 0.45],
            },
            TruthObject {
                label: "chair".into(),
                point_in_map: [3.0, 0.7, 0.45],
            },
        ],
        frames: 60,
        velocity: [0.0, 0.0],
        noise_sigma: 0.12,
        noise_per_metre: 0.0,
        false_positives_per_frame: 0.3,
        seed: 5,
        ..Scenario::default()
    };
    let m = run(&scenario, TrackerConfig::default());
    header();
    print_row("mht two close chairs", &m);
    assert_eq!(m.missed_at_end, 0, "{m:?}");
    assert_eq!(m.duplicates_at_end, 0, "{m:?}");
    assert!(m.id_switches <= 1, "{m:?}");
}

#[test]
fn confirmation_after_m_of_n_and_unconfirmed_dropped() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["person"])).unwrap();
    let p = [2.0, 1.0, 0.9];
    // Hit, miss, hit, miss: 2 of 4, still tentative.
    for (i, hit) in [true, false, true, false].into_iter().enumerate() {
        let o: Vec<Observation> = if hit {
            vec![obs("person", 0.8, p)]
        } else {
            vec![]
        };
        let r = t.update(i as f64, &o).unwrap();
        assert!(r.confirmed.is_empty());
    }
    assert_eq!(t.tentative().len(), 1);
    // Third hit within the first 5 frames: confirmed as id 0 (published once every live
    // hypothesis agrees: at most n_scan frames later).
    let mut when = None;
    for i in 4..=(4 + TrackerConfig::default().n_scan) {
        let r = t.update(i as f64, &[obs("person", 0.8, p)]).unwrap();
        if !r.confirmed.is_empty() {
            assert_eq!(r.confirmed, vec![0]);
            when.get_or_insert(i);
        }
    }
    assert!(when.is_some(), "confirmed within n_scan frames");
    println!("M-of-N 3/5: third hit at frame 4, id published at frame {when:?}");
    assert_eq!(t.tracks().len(), 1);
    assert_eq!(t.tracks()[0].status, TrackStatus::Confirmed);

    // A one-off detection elsewhere never becomes a track.
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["person"])).unwrap();
    t.update(0.0, &[obs("person", 0.9, [9.0, 9.0, 0.0])])
        .unwrap();
    for i in 1..6 {
        t.update(i as f64, &[]).unwrap();
    }
    assert!(t.tracks().is_empty());
    assert!(t.tentative().is_empty(), "the unconfirmed track is dropped");
}

#[test]
fn duplicates_merge() {
    // Precise observations at x = 0, then (a biased sensor) at x = 0.08: outside the gate, a
    // second track is confirmed, and merged into the first before it gets an id.
    let config = TrackerConfig {
        measurement_sigma: [0.02; 3],
        process_noise: 0.0,
        ..TrackerConfig::default()
    };
    let mut t = Tracker::new(config.clone(), &labels(&["car"])).unwrap();
    let mut confirmed = Vec::new();
    for i in 0..6 {
        let x = if i < 3 { 0.0 } else { 0.08 };
        let r = t
            .update(i as f64, &[obs("car", 0.9, [x, 0.0, 0.0])])
            .unwrap();
        confirmed.extend(r.confirmed);
        assert!(r.merged.is_empty());
    }
    let tracks = t.tracks();
    assert_eq!(tracks.len(), 1, "{tracks:?}");
    assert_eq!(confirmed, vec![0], "the duplicate never got an id");
    assert!(tracks[0].point_in_map[0] > 0.01 && tracks[0].point_in_map[0] < 0.07);
    assert_eq!(tracks[0].hits, 6);

    // Two published tracks 0.6 m apart; one drifts towards the other and they merge.
    let config = TrackerConfig {
        measurement_sigma: [0.02; 3],
        merge_distance: 0.4,
        ..TrackerConfig::default()
    };
    let mut t = Tracker::new(config, &labels(&["car"])).unwrap();
    for i in 0..3 {
        t.update(
            i as f64,
            &[obs("car", 0.9, [0.0; 3]), obs("car", 0.9, [0.6, 0.0, 0.0])],
        )
        .unwrap();
    }
    assert_eq!(t.tracks().len(), 2);
    let mut merged = Vec::new();
    for i in 3..12 {
        let o = Observation {
            sigma: Some([0.05; 3]),
            ..obs("car", 0.9, [0.1 + 0.02 * i as f64, 0.0, 0.0])
        };
        merged.extend(t.update(i as f64, &[o]).unwrap().merged);
    }
    assert_eq!(merged, vec![(1, 0)], "{:?}", t.tracks());
    assert_eq!(t.tracks().len(), 1);
    assert_eq!(t.tracks()[0].id, 0, "the older id survives");
}

#[test]
fn per_label_confidence() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["chair", "couch"])).unwrap();
    let p = [1.0, 2.0, 0.4];
    for i in 0..8 {
        let label = if i == 3 { "couch" } else { "chair" };
        t.update(i as f64, &[obs(label, 0.8, p)]).unwrap();
    }
    t.update(8.0, &[]).unwrap();
    t.update(9.0, &[]).unwrap();
    let tr = &t.tracks()[0];
    assert_eq!(tr.label, "chair");
    assert_eq!(tr.hits, 8);
    assert_eq!(tr.frames_in_view, 10);
    // 7 chair hits at 0.8 over 10 frames in view; 1 couch hit.
    assert!((tr.label_confidence["chair"] - 0.56).abs() < 1e-6, "{tr:?}");
    assert!((tr.label_confidence["couch"] - 0.08).abs() < 1e-6, "{tr:?}");
    assert_eq!(tr.confidence, tr.label_confidence["chair"]);
    // Per-label minimum score.
    let config = TrackerConfig {
        label_min_score: [("couch".to_string(), 0.9)].into(),
        ..TrackerConfig::default()
    };
    let mut t = Tracker::new(config, &labels(&["chair", "couch"])).unwrap();
    let r = t
        .update(
            0.0,
            &[obs("couch", 0.8, p), obs("chair", 0.8, [5.0, 0.0, 0.0])],
        )
        .unwrap();
    assert_eq!((r.used, r.ignored_score), (1, 1));
}

#[test]
fn vocabulary_changes_live() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["person", "car"])).unwrap();
    for i in 0..6 {
        t.update(
            i as f64,
            &[
                obs("person", 0.8, [1.0, 0.0, 0.0]),
                obs("car", 0.8, [9.0, 0.0, 0.0]),
            ],
        )
        .unwrap();
    }
    // A tentative person.
    t.update(6.0, &[obs("person", 0.8, [4.0, 4.0, 0.0])])
        .unwrap();
    assert_eq!(t.tracks().len(), 2);
    let change = t.set_labels(&labels(&["car", " bench ", "car"])).unwrap();
    assert_eq!(change.added, vec!["bench".to_string()]);
    assert_eq!(change.removed, vec!["person".to_string()]);
    assert_eq!(change.dropped_tentative, 1);
    assert_eq!(change.frozen, vec![0]);
    assert_eq!(t.labels(), &["car".to_string(), "bench".to_string()]);
    // Person detections are ignored now; the frozen person stays, never missed.
    for i in 7..40 {
        let r = t
            .update(i as f64, &[obs("person", 0.9, [1.0, 0.0, 0.0])])
            .unwrap();
        assert_eq!(r.ignored_label, 1);
    }
    let tracks = t.tracks();
    assert_eq!(
        tracks.len(),
        1,
        "car deleted after 25 misses in view: {tracks:?}"
    );
    assert!(tracks[0].frozen && tracks[0].label == "person");
    // New labels are tracked at once.
    for i in 40..46 {
        t.update(i as f64, &[obs("bench", 0.7, [3.0, 3.0, 0.0])])
            .unwrap();
    }
    assert!(t.tracks().iter().any(|x| x.label == "bench"));
    // The person comes back: thawed.
    t.set_labels(&labels(&["person", "bench"])).unwrap();
    assert!(t.tracks().iter().all(|x| !x.frozen));
    assert!(matches!(
        t.set_labels(&labels(&[" ", ""])),
        Err(ObjectsError::EmptyVocabulary)
    ));
}

#[test]
fn out_of_view_tracks_are_not_missed() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["person"])).unwrap();
    for i in 0..3 {
        t.update(i as f64, &[obs("person", 0.8, [1.0, 0.0, 0.0])])
            .unwrap();
    }
    for i in 3..100 {
        t.update_in_view(i as f64, &[], &|p| p[0] > 50.0).unwrap();
    }
    assert_eq!(t.tracks().len(), 1, "out of view: kept");
    let mut deleted = Vec::new();
    for i in 100..130 {
        deleted.extend(t.update(i as f64, &[]).unwrap().deleted);
    }
    assert_eq!(deleted, vec![0], "in view and missed 25 times: deleted");
    assert!(t.tracks().is_empty());
}

#[test]
fn hypotheses_defer_an_ambiguous_decision() {
    // Two tracks; one observation between them: the tracker keeps both explanations alive.
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["chair"])).unwrap();
    for i in 0..4 {
        t.update(
            i as f64,
            &[
                obs("chair", 0.8, [0.0, 0.0, 0.0]),
                obs("chair", 0.8, [0.8, 0.0, 0.0]),
            ],
        )
        .unwrap();
    }
    let r = t
        .update(4.0, &[obs("chair", 0.8, [0.4, 0.0, 0.0])])
        .unwrap();
    assert!(r.hypotheses >= 2, "{r:?}");
    // Later frames resolve it and N-scan pruning collapses the alternatives.
    for i in 5..10 {
        t.update(
            i as f64,
            &[
                obs("chair", 0.8, [0.0, 0.0, 0.0]),
                obs("chair", 0.8, [0.8, 0.0, 0.0]),
            ],
        )
        .unwrap();
    }
    assert_eq!(t.tracks().len(), 2);
    let ids: Vec<u32> = t.tracks().iter().map(|x| x.id).collect();
    assert_eq!(ids, vec![0, 1]);
}

#[test]
fn bad_input_is_rejected_and_changes_nothing() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["person"])).unwrap();
    t.update(5.0, &[obs("person", 0.8, [0.0, 0.0, 0.0])])
        .unwrap();
    let frames = t.frames();
    let cases: Vec<(f64, Vec<Observation>, &str)> = vec![
        (
            6.0,
            vec![obs("person", 0.8, [f64::NAN, 0.0, 0.0])],
            "observation [0]: point_in_map",
        ),
        (
            6.0,
            vec![obs("person", 0.8, [0.0, f64::INFINITY, 0.0])],
            "is not finite",
        ),
        (
            6.0,
            vec![obs("person", 0.8, [0.0; 3]), obs("person", 1.5, [0.0; 3])],
            "observation [1]: score 1.5 is outside [0, 1]",
        ),
        (
            6.0,
            vec![obs("person", f32::NAN, [0.0; 3])],
            "observation [0]: score",
        ),
        (
            6.0,
            vec![obs("  ", 0.8, [0.0; 3])],
            "observation [0]: label is empty",
        ),
        (
            6.0,
            vec![Observation {
                sigma: Some([0.1, 0.0, 0.1]),
                ..obs("person", 0.8, [0.0; 3])
            }],
            "observation [0]: sigma",
        ),
        (
            4.0,
            vec![],
            "frame stamp 4: earlier than the previous frame's 5",
        ),
        (f64::NAN, vec![], "not a finite number"),
    ];
    for (stamp, o, want) in cases {
        let e = t.update(stamp, &o).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
        assert_eq!(t.frames(), frames, "{want}: nothing changed");
    }
    assert_eq!(t.tentative().len(), 1);

    let bad_configs: Vec<(TrackerConfig, &str)> = vec![
        (
            TrackerConfig {
                confirm_hits: 6,
                ..TrackerConfig::default()
            },
            "confirm_hits: M = 6 exceeds N = 5",
        ),
        (
            TrackerConfig {
                detection_probability: 1.0,
                ..TrackerConfig::default()
            },
            "detection_probability: 1 must be in (0, 1)",
        ),
        (
            TrackerConfig {
                measurement_sigma: [0.1, -1.0, 0.1],
                ..TrackerConfig::default()
            },
            "measurement_sigma",
        ),
        (
            TrackerConfig {
                max_hypotheses: 0,
                ..TrackerConfig::default()
            },
            "max_hypotheses",
        ),
        (
            TrackerConfig {
                gate_chi2: f64::NAN,
                ..TrackerConfig::default()
            },
            "gate_chi2",
        ),
        (
            TrackerConfig {
                label_min_score: [("car".to_string(), 2.0)].into(),
                ..TrackerConfig::default()
            },
            "label_min_score[car] = 2",
        ),
    ];
    for (c, want) in bad_configs {
        let e = Tracker::new(c, &labels(&["car"])).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
    }
    assert_eq!(
        Tracker::new(TrackerConfig::default(), &[]).unwrap_err(),
        ObjectsError::EmptyVocabulary
    );
    let e = Tracker::new(TrackerConfig::default(), &labels(&["per\u{7}son"]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("labels[0] contains a control character"), "{e}");
}

/// The map frame moves under the tracks (a SLAM optimisation): each track, in every
/// hypothesis, moves by the shift at its last detection, and the next detection at the
/// moved place associates with it instead of starting a new one.
#[test]
fn relocated_tracks_move_by_the_shift_at_their_last_detection() {
    let mut t = Tracker::new(TrackerConfig::default(), &labels(&["car", "person"])).unwrap();
    let (car, person) = ([4.0, 0.0, 0.5], [0.0, 6.0, 0.9]);
    // The person is seen for 5 s, then the camera looks away from it (no misses).
    for i in 0..10 {
        let mut o = vec![obs("car", 0.9, car)];
        if i < 5 {
            o.push(obs("person", 0.9, person));
        }
        t.update_in_view(i as f64, &o, &|p: [f64; 3]| i < 5 || p[1] < 3.0)
            .unwrap();
    }
    let before = t.tracks();
    assert_eq!(before.len(), 2, "{before:?}");
    // Things last seen after 6 s move 1.5 m along y; earlier ones stay.
    t.relocate(|anchor, p| {
        if anchor > 6.0 {
            [p[0], p[1] + 1.5, p[2]]
        } else {
            p
        }
    });
    let after = t.tracks();
    for (b, a) in before.iter().zip(&after) {
        assert_eq!(a.id, b.id);
        let expect = if a.label == "car" { 1.5 } else { 0.0 };
        assert!(
            (a.point_in_map[1] - b.point_in_map[1] - expect).abs() < 1e-9
                && (a.point_in_map[0] - b.point_in_map[0]).abs() < 1e-9
                && (a.point_in_map[2] - b.point_in_map[2]).abs() < 1e-9,
            "{b:?} → {a:?}"
        );
    }
    let moved_car = [car[0], car[1] + 1.5, car[2]];
    for i in 10..15 {
        t.update_in_view(i as f64, &[obs("car", 0.9, moved_car)], &|p: [f64; 3]| {
            p[1] < 3.0
        })
        .unwrap();
    }
    let cars: Vec<_> = t
        .tracks()
        .into_iter()
        .filter(|v| v.label == "car")
        .collect();
    assert_eq!(cars.len(), 1, "{cars:?}");
    assert!((cars[0].point_in_map[1] - 1.5).abs() < 1e-9, "{cars:?}");
}
