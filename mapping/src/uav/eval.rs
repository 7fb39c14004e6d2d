//! Comparison of a road graph with ground-truth centre lines (GeoJSON LineStrings in the
//! GeoTIFF's CRS, projected into the graph's frame: pixel coordinates from the tie point and
//! pixel scale, then x = col × gsd, y = −row × gsd).

use serde_json::Value;

use super::geotiff::GeoReference;
use super::graph::{RoadGraph, dist, point_segment_distance};
use super::raster::BinaryMask;
use super::{Result, bad};

/// Centre lines from GeoJSON text (FeatureCollection, Feature or geometry; LineString and
/// MultiLineString), projected into the frame of an orthoimage at `gsd` m/px.
pub fn centre_lines_from_geojson(
    text: &str,
    georef: &GeoReference,
    gsd: f64,
) -> Result<Vec<Vec<[f64; 2]>>> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| bad("GeoJSON", format!("not JSON: {e}")))?;
    let mut out = Vec::new();
    let features: Vec<(String, &Value)> = match v.get("type").and_then(Value::as_str) {
        Some("FeatureCollection") => v
            .get("features")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("GeoJSON", "FeatureCollection without a features array"))?
            .iter()
            .enumerate()
            .map(|(i, f)| {
                (
                    format!("features[{i}]"),
                    f.get("geometry").unwrap_or(&Value::Null),
                )
            })
            .collect(),
        Some("Feature") => vec![("feature".into(), v.get("geometry").unwrap_or(&Value::Null))],
        _ => vec![("geometry".into(), &v)],
    };
    let point = |where_: &str, p: &Value| -> Result<[f64; 2]> {
        let a = p.as_array().filter(|a| a.len() >= 2);
        let (x, y) = a
            .and_then(|a| Some((a[0].as_f64()?, a[1].as_f64()?)))
            .ok_or_else(|| {
                bad(
                    format!("GeoJSON {where_}"),
                    format!("{p} is not a position"),
                )
            })?;
        let [c, r] = georef.pixel_from_model(x, y);
        Ok([c * gsd, -r * gsd])
    };
    for (where_, g) in features {
        let coords = g.get("coordinates");
        match g.get("type").and_then(Value::as_str) {
            Some("LineString") => {
                let pts = coords.and_then(Value::as_array).ok_or_else(|| {
                    bad(
                        format!("GeoJSON {where_}"),
                        "LineString without coordinates",
                    )
                })?;
                out.push(
                    pts.iter()
                        .map(|p| point(&where_, p))
                        .collect::<Result<_>>()?,
                );
            }
            Some("MultiLineString") => {
                for line in coords.and_then(Value::as_array).into_iter().flatten() {
                    let pts = line
                        .as_array()
                        .ok_or_else(|| bad(format!("GeoJSON {where_}"), "bad MultiLineString"))?;
                    out.push(
                        pts.iter()
                            .map(|p| point(&where_, p))
                            .collect::<Result<_>>()?,
                    );
                }
            }
            _ => {}
        }
    }
    out.retain(|l: &Vec<[f64; 2]>| l.len() >= 2);
    if out.is_empty() {
        return Err(bad("GeoJSON", "no LineString centre lines"));
    }
    Ok(out)
}

/// Distance from `p` to the nearest centre line.
pub fn distance_to_lines(p: [f64; 2], lines: &[Vec<[f64; 2]>]) -> f64 {
    lines
        .iter()
        .flat_map(|l| {
            l.windows(2)
                .map(move |s| point_segment_distance(p, s[0], s[1]))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Junctions of the centre lines: points where lines meet with three or more branches
/// (an end of one line on another line, or ends of three lines together). Points within
/// `tol_m` are one point.
pub fn junctions(lines: &[Vec<[f64; 2]>], tol_m: f64) -> Vec<[f64; 2]> {
    let mut candidates: Vec<[f64; 2]> = Vec::new();
    for l in lines {
        candidates.push(l[0]);
        candidates.push(*l.last().expect("≥ 2 points"));
    }
    // Proper crossings of segments of different lines.
    for (i, a) in lines.iter().enumerate() {
        for b in &lines[i + 1..] {
            for s in a.windows(2) {
                for t in b.windows(2) {
                    if let Some(p) = crossing(s[0], s[1], t[0], t[1]) {
                        candidates.push(p);
                    }
                }
            }
        }
    }
    let mut out: Vec<[f64; 2]> = Vec::new();
    for p in candidates {
        if out.iter().any(|q| dist(*q, p) <= tol_m) {
            continue;
        }
        let branches: usize = lines
            .iter()
            .map(|l| {
                if distance_to_lines(p, std::slice::from_ref(l)) > tol_m {
                    0
                } else if dist(p, l[0]) <= tol_m || dist(p, *l.last().expect("≥ 2 points")) <= tol_m
                {
                    1
                } else {
                    2
                }
            })
            .sum();
        if branches >= 3 {
            out.push(p);
        }
    }
    out
}

fn crossing(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> Option<[f64; 2]> {
    let r = [b[0] - a[0], b[1] - a[1]];
    let s = [d[0] - c[0], d[1] - c[1]];
    let den = r[0] * s[1] - r[1] * s[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let t = ((c[0] - a[0]) * s[1] - (c[1] - a[1]) * s[0]) / den;
    let u = ((c[0] - a[0]) * r[1] - (c[1] - a[1]) * r[0]) / den;
    ((0.01..=0.99).contains(&t) && (0.01..=0.99).contains(&u))
        .then(|| [a[0] + t * r[0], a[1] + t * r[1]])
}

/// Thresholds of [`evaluate`] (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalParams {
    /// Centre-line length counts as covered within this distance of a graph edge.
    pub coverage_m: f64,
    /// A junction is found when a node is this close.
    pub junction_m: f64,
    /// An edge leaves the road where it is farther than this from the road mask.
    pub off_road_m: f64,
    /// Sampling step along lines and edges.
    pub step_m: f64,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams {
            coverage_m: 10.0,
            junction_m: 10.0,
            off_road_m: 1.0,
            step_m: 0.5,
        }
    }
}

/// The figures of a comparison.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Region nodes.
    pub nodes: usize,
    /// Region–region edges.
    pub edges: usize,
    /// Median distance of a region node to the nearest centre line.
    pub node_distance_median_m: f64,
    /// 90th percentile of that distance.
    pub node_distance_p90_m: f64,
    /// Largest node distance.
    pub node_distance_max_m: f64,
    /// Total centre-line length.
    pub centre_line_m: f64,
    /// Fraction of the centre-line length within `coverage_m` of a graph edge.
    pub coverage: f64,
    /// Ground-truth junctions.
    pub junctions: usize,
    /// Junctions with a node within `junction_m`.
    pub junctions_found: usize,
    /// Distance from each junction to its nearest node.
    pub junction_distances_m: Vec<f64>,
    /// Edges with a point farther than `off_road_m` from the road mask.
    pub edges_off_road: usize,
    /// Total edge length farther than `off_road_m` from the road mask.
    pub off_road_length_m: f64,
    /// Largest distance of an edge point from the road mask.
    pub max_off_road_m: f64,
    /// Total edge length.
    pub edge_length_m: f64,
}

/// Compares `graph` with centre lines and the road mask (orthoimage pixels at `gsd`).
pub fn evaluate(
    graph: &RoadGraph,
    lines: &[Vec<[f64; 2]>],
    road: &BinaryMask,
    gsd: f64,
    p: &EvalParams,
) -> Evaluation {
    let mut nd: Vec<f64> = graph
        .nodes
        .iter()
        .map(|n| distance_to_lines(n.xy, lines))
        .collect();
    nd.sort_by(f64::total_cmp);
    let q = |f: f64| {
        if nd.is_empty() {
            f64::NAN
        } else {
            nd[((nd.len() - 1) as f64 * f).round() as usize]
        }
    };
    let segs: Vec<([f64; 2], [f64; 2])> = graph.segments().collect();
    let near_edge = |x: [f64; 2]| {
        segs.iter()
            .any(|&(a, b)| point_segment_distance(x, a, b) <= p.coverage_m)
    };
    let (mut total, mut covered) = (0.0, 0.0);
    for l in lines {
        for s in l.windows(2) {
            let len = dist(s[0], s[1]);
            let n = (len / p.step_m).ceil().max(1.0) as usize;
            for k in 0..n {
                let t = (k as f64 + 0.5) / n as f64;
                let x = [
                    s[0][0] + t * (s[1][0] - s[0][0]),
                    s[0][1] + t * (s[1][1] - s[0][1]),
                ];
                total += len / n as f64;
                if near_edge(x) {
                    covered += len / n as f64;
                }
            }
        }
    }
    let js = junctions(lines, 2.0);
    let jd: Vec<f64> = js
        .iter()
        .map(|&j| {
            graph
                .nodes
                .iter()
                .map(|n| dist(n.xy, j))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let road_dist = road.distance_to_set();
    let off = |x: [f64; 2]| -> f64 {
        let (c, r) = ((x[0] / gsd).floor() as i64, (-x[1] / gsd).floor() as i64);
        if c < 0 || r < 0 || c >= road.width as i64 || r >= road.height as i64 {
            return f64::INFINITY;
        }
        match &road_dist {
            Some(d) => d[(r * road.width as i64 + c) as usize] * gsd,
            None => f64::INFINITY,
        }
    };
    let (mut edges_off, mut off_len, mut max_off, mut edge_len) = (0, 0.0, 0.0f64, 0.0);
    for &(a, b) in &segs {
        let len = dist(a, b);
        edge_len += len;
        let n = (len / p.step_m).ceil().max(1.0) as usize;
        let mut any = false;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let d = off([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            max_off = max_off.max(d);
            if d > p.off_road_m {
                any = true;
                off_len += len / (n + 1) as f64;
            }
        }
        edges_off += any as usize;
    }
    Evaluation {
        nodes: graph.nodes.len(),
        edges: segs.len(),
        node_distance_median_m: q(0.5),
        node_distance_p90_m: q(0.9),
        node_distance_max_m: nd.last().copied().unwrap_or(f64::NAN),
        centre_line_m: total,
        coverage: if total > 0.0 { covered / total } else { 0.0 },
        junctions: js.len(),
        junctions_found: jd.iter().filter(|&&d| d <= p.junction_m).count(),
        junction_distances_m: jd,
        edges_off_road: edges_off,
        off_road_length_m: off_len,
        max_off_road_m: max_off,
        edge_length_m: edge_len,
    }
}
