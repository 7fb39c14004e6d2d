//! Ground segmentation per cloud, side by side with Patchwork++ (run by `bench/ugv_bench.sh`).
//!
//! `cargo bench -p mapping --bench ugv_ground -- [--export DIR] [--compare DIR]`:
//! `--export DIR` writes the nuScenes sweep of the bag as `DIR/nuscenes.bin` (float32 x y z
//! intensity, the KITTI layout) for Patchwork++; `--compare DIR` reads `DIR/<stem>.pwpp`
//! (Patchwork++'s labels) and `DIR/pwpp.json` (its times) and prints agreement and speed.
//! `--dump DIR` writes our labels as `DIR/<stem>.ours`. Times are medians of 20 repetitions,
//! and minima (less disturbed by other processes on a shared machine). Without `--bench` (as under
//! `cargo test`) it times one repetition per cloud.

use std::path::{Path, PathBuf};
use std::time::Instant;

use mapping::ugv::{GroundLabels, GroundParams, GroundSegmenter};

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
}

fn read_bin(path: &Path) -> Option<Vec<[f32; 3]>> {
    let bytes = std::fs::read(path).ok()?;
    Some(
        bytes
            .chunks_exact(16)
            .map(|c| {
                let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                [f(0), f(4), f(8)]
            })
            .collect(),
    )
}

fn nuscenes_points() -> Option<Vec<[f32; 4]>> {
    let bag = bags::Bag::open(data().join("bags/nuscenes_one_sweep_six_cameras.mcap")).ok()?;
    let (_, cloud) = bag
        .read_all::<bags::PointCloud2>("/lidar_top")
        .ok()?
        .into_iter()
        .next()?;
    let t = cloud.points().ok()?;
    let (x, y, z, i) = (
        t.index("x")?,
        t.index("y")?,
        t.index("z")?,
        t.index("intensity")?,
    );
    let k = t.names.len();
    Some(
        t.values
            .chunks_exact(k)
            .map(|r| [r[x] as f32, r[y] as f32, r[z] as f32, r[i] as f32])
            .collect(),
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(PathBuf::from)
    };
    let full = args.iter().any(|a| a == "--bench");
    if let Some(dir) = arg("--export") {
        std::fs::create_dir_all(&dir).expect("export dir");
        match nuscenes_points() {
            Some(p) => {
                let bytes: Vec<u8> = p
                    .iter()
                    .flat_map(|q| q.iter().flat_map(|v| v.to_le_bytes()))
                    .collect();
                std::fs::write(dir.join("nuscenes.bin"), bytes).expect("write nuscenes.bin");
                eprintln!("exported {} nuScenes points to {}", p.len(), dir.display());
            }
            None => eprintln!("SKIP: nuScenes bag missing under {}", data().display()),
        }
        return;
    }
    let compare = arg("--compare");
    let mut clouds: Vec<(String, Vec<[f32; 3]>)> = Vec::new();
    for k in 0..6 {
        let p = data().join(format!("lidar/kitti/{k:06}.bin"));
        match read_bin(&p) {
            Some(pts) => clouds.push((format!("{k:06}"), pts)),
            None => eprintln!("SKIP: {} is missing", p.display()),
        }
    }
    if let Some(p) = nuscenes_points() {
        clouds.push((
            "nuscenes".into(),
            p.iter().map(|q| [q[0], q[1], q[2]]).collect(),
        ));
    }
    let pwpp: serde_json::Value = compare
        .as_ref()
        .and_then(|d| std::fs::read_to_string(d.join("pwpp.json")).ok())
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    let reps = if full { 20 } else { 1 };
    // UGV_GROUND='{"point_threshold": 0.15}' overrides settings (for tuning).
    let params: GroundParams = std::env::var("UGV_GROUND")
        .ok()
        .map(|j| serde_json::from_str(&j).expect("UGV_GROUND: GroundParams JSON"))
        .unwrap_or_default();
    let mut seg = GroundSegmenter::new(params);
    let mut out = GroundLabels::default();
    println!(
        "{:<10} {:>8} {:>9} {:>9} {:>10} {:>12} {:>8} {:>8} {:>8} {:>8}",
        "cloud",
        "points",
        "ours ms",
        "pw++ ms",
        "speed-up",
        "agreement %",
        "ground",
        "ours min",
        "pw++ min",
        "min/min"
    );
    let (mut agree_all, mut n_all) = (0usize, 0usize);
    for (name, pts) in &clouds {
        // nuScenes LIDAR_TOP is 1.84 m up; KITTI's Velodyne 1.73 m (estimated when unknown).
        let height = if name == "nuscenes" {
            Some(1.84)
        } else {
            Some(1.73)
        };
        seg.segment(pts, height, &mut out);
        let mut times = Vec::new();
        for _ in 0..reps {
            let t = Instant::now();
            seg.segment(pts, height, &mut out);
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        let ms = times[times.len() / 2];
        let ms_min = times[0];
        if let Some(d) = arg("--dump") {
            let bytes: Vec<u8> = out.ground.iter().map(|g| *g as u8).collect();
            std::fs::write(d.join(format!("{name}.ours")), bytes).expect("write labels");
        }
        let theirs_ms = pwpp[name.as_str()]["ms_median"].as_f64();
        let theirs_min = pwpp[name.as_str()]["ms_min"].as_f64();
        let labels = compare
            .as_ref()
            .and_then(|d| std::fs::read(d.join(format!("{name}.pwpp"))).ok());
        let agreement = labels.filter(|l| l.len() == pts.len()).map(|l| {
            let same = l
                .iter()
                .zip(&out.ground)
                .filter(|(a, b)| (**a == 1) == **b)
                .count();
            agree_all += same;
            n_all += l.len();
            100.0 * same as f64 / l.len() as f64
        });
        println!(
            "{:<10} {:>8} {:>9.2} {:>9} {:>10} {:>12} {:>8} {:>8.2} {:>8} {:>8}",
            name,
            pts.len(),
            ms,
            theirs_ms.map_or("-".into(), |t| format!("{t:.2}")),
            theirs_ms.map_or("-".into(), |t| format!("{:.1}x", t / ms)),
            agreement.map_or("-".into(), |a| format!("{a:.2}")),
            out.ground_count(),
            ms_min,
            theirs_min.map_or("-".into(), |t| format!("{t:.2}")),
            theirs_min.map_or("-".into(), |t| format!("{:.1}x", t / ms_min)),
        );
    }
    if n_all > 0 {
        println!(
            "all clouds: {:.2} % of {} points agree with Patchwork++",
            100.0 * agree_all as f64 / n_all as f64,
            n_all
        );
    }
}
