//! The relative-pose metric of the Freiburg SLAM benchmark (Kümmerle et al., "On measuring
//! the accuracy of SLAM algorithms", 2009): for each ground-truth relation (the pose at `t2`
//! in the robot frame at `t1`) the estimated relation between the trajectory's poses at the
//! same stamps is compared with it; the translation and rotation of each difference are
//! summarised as mean ± standard deviation.

use super::SlamError;
use super::pose::{Pose2, wrap};

/// One ground-truth relation: the pose at `t2` expressed in the robot frame at `t1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relation {
    /// First stamp, s.
    pub t1: f64,
    /// Second stamp, s.
    pub t2: f64,
    /// The relative pose.
    pub delta: Pose2,
}

/// A timed pose of a trajectory; `yaw` is `None` when the source gives positions only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    /// Stamp, s.
    pub stamp: f64,
    /// Position, m.
    pub x: f64,
    /// Position, m.
    pub y: f64,
    /// Heading, rad.
    pub yaw: Option<f64>,
}

fn fields(line: &str) -> Vec<&str> {
    line.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .collect()
}

fn number(s: &str, origin: &str, line: usize, what: &str) -> Result<f64, SlamError> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| SlamError::Parse {
            origin: origin.into(),
            line,
            problem: format!("{what} {s:?} is not a finite number"),
        })
}

/// Parses a relations file: `t1 t2 dx dy dyaw` a line (`#` comments, blank lines skipped).
pub fn parse_relations(text: &str, origin: &str) -> Result<Vec<Relation>, SlamError> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f = fields(line);
        if f.len() != 5 {
            return Err(SlamError::Parse {
                origin: origin.into(),
                line: k + 1,
                problem: format!("{} columns, expected 5 (t1 t2 dx dy dyaw)", f.len()),
            });
        }
        let v: Vec<f64> = ["t1", "t2", "dx", "dy", "dyaw"]
            .iter()
            .zip(&f)
            .map(|(what, s)| number(s, origin, k + 1, what))
            .collect::<Result<_, _>>()?;
        out.push(Relation {
            t1: v[0],
            t2: v[1],
            delta: Pose2::new(v[2], v[3], v[4]),
        });
    }
    if out.is_empty() {
        return Err(SlamError::Parse {
            origin: origin.into(),
            line: 0,
            problem: "no relation in the file".into(),
        });
    }
    Ok(out)
}

/// Parses a trajectory CSV with a header naming `stamp`, `x`, `y` and optionally `yaw`
/// (radians), e.g. `map-bag`'s `path.csv`. Rows must be in time order.
pub fn parse_path_csv(text: &str, origin: &str) -> Result<Vec<TimedPose>, SlamError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let err = |line: usize, problem: String| SlamError::Parse {
        origin: origin.into(),
        line,
        problem,
    };
    let (_, header) = lines.next().ok_or_else(|| err(0, "empty file".into()))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |n: &str| names.iter().position(|h| *h == n);
    let (Some(ts), Some(xs), Some(ys)) = (col("stamp"), col("x"), col("y")) else {
        return Err(err(1, format!("header {header:?} lacks stamp, x or y")));
    };
    let yaws = col("yaw");
    let mut out: Vec<TimedPose> = Vec::new();
    for (k, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |i: usize, what: &str| {
            f.get(i)
                .ok_or_else(|| err(k + 1, format!("no {what} column")))
                .and_then(|s| number(s, origin, k + 1, what))
        };
        let p = TimedPose {
            stamp: get(ts, "stamp")?,
            x: get(xs, "x")?,
            y: get(ys, "y")?,
            yaw: yaws.map(|i| get(i, "yaw")).transpose()?,
        };
        if out.last().is_some_and(|q| p.stamp < q.stamp) {
            return Err(err(k + 1, format!("stamp {} goes back in time", p.stamp)));
        }
        out.push(p);
    }
    if out.len() < 2 {
        return Err(err(0, "fewer than two poses".into()));
    }
    Ok(out)
}

/// The trajectory's pose at `t`, interpolated between the samples around it; `None` outside
/// the trajectory's time span. The heading is 0 when the trajectory has none.
pub fn interpolate(path: &[TimedPose], t: f64) -> Option<Pose2> {
    let first = path.first()?;
    let last = path.last()?;
    if t < first.stamp - 1e-6 || t > last.stamp + 1e-6 {
        return None;
    }
    let i = path.partition_point(|p| p.stamp < t);
    let b = path[i.min(path.len() - 1)];
    let a = path[i.saturating_sub(1)];
    let pose = |p: &TimedPose| Pose2::new(p.x, p.y, p.yaw.unwrap_or(0.0));
    let span = b.stamp - a.stamp;
    let s = if span > 1e-9 {
        ((t - a.stamp) / span).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Some(pose(&a).lerp(&pose(&b), s))
}

/// Mean, standard deviation and maximum of a set of errors.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ErrorStats {
    /// How many.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Largest.
    pub max: f64,
}

impl ErrorStats {
    fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return ErrorStats::default();
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
        ErrorStats {
            count: v.len(),
            mean,
            std: var.sqrt(),
            max: v.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// The benchmark's figures for one trajectory.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RelationScore {
    /// Relations whose stamps both fall within the trajectory.
    pub used: usize,
    /// Relations outside it.
    pub skipped: usize,
    /// Translation error of each relative pose, m (needs headings: `None` without).
    pub translation: Option<ErrorStats>,
    /// Rotation error of each relative pose, degrees (needs headings).
    pub rotation_deg: Option<ErrorStats>,
    /// Difference of the relative displacements' lengths, m (needs no heading).
    pub length: ErrorStats,
    /// `length` on relations shorter than 5 s.
    pub length_short: ErrorStats,
    /// `length` on relations of 5 s or more.
    pub length_long: ErrorStats,
    /// `translation` on relations shorter than 5 s.
    pub translation_short: Option<ErrorStats>,
    /// `translation` on relations of 5 s or more.
    pub translation_long: Option<ErrorStats>,
}

/// Scores `path` against `relations`. `base_from_path` takes the trajectory's frame (e.g. the
/// laser) to the relations' robot frame (applied only when the trajectory has headings).
pub fn score(path: &[TimedPose], relations: &[Relation], path_in_base: &Pose2) -> RelationScore {
    let headings = path.iter().all(|p| p.yaw.is_some());
    let to_base = path_in_base.inverse();
    let (mut trans, mut rot, mut len) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ts, mut tl, mut ls, mut ll) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut skipped = 0;
    for r in relations {
        let (Some(a), Some(b)) = (interpolate(path, r.t1), interpolate(path, r.t2)) else {
            skipped += 1;
            continue;
        };
        let long = r.t2 - r.t1 >= 5.0;
        let (a, b) = if headings {
            (a.compose(&to_base), b.compose(&to_base))
        } else {
            (a, b)
        };
        let l = (a.dist(&b) - r.delta.x.hypot(r.delta.y)).abs();
        len.push(l);
        if long {
            ll.push(l)
        } else {
            ls.push(l)
        }
        if headings {
            let est = a.between(&b);
            let e = r.delta.between(&est);
            let t = e.x.hypot(e.y);
            trans.push(t);
            rot.push(wrap(e.th).abs().to_degrees());
            if long { tl.push(t) } else { ts.push(t) }
        }
    }
    RelationScore {
        used: len.len(),
        skipped,
        translation: headings.then(|| ErrorStats::of(&trans)),
        rotation_deg: headings.then(|| ErrorStats::of(&rot)),
        length: ErrorStats::of(&len),
        length_short: ErrorStats::of(&ls),
        length_long: ErrorStats::of(&ll),
        translation_short: headings.then(|| ErrorStats::of(&ts)),
        translation_long: headings.then(|| ErrorStats::of(&tl)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_trajectory_scores_zero_and_bad_input_names_the_line() {
        // A robot driving a circle; relations taken from the true poses.
        let truth: Vec<TimedPose> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.5;
                let a = t * 0.05;
                TimedPose {
                    stamp: t,
                    x: 5.0 * a.cos(),
                    y: 5.0 * a.sin(),
                    yaw: Some(wrap(a + std::f64::consts::FRAC_PI_2)),
                }
            })
            .collect();
        let pose = |p: &TimedPose| Pose2::new(p.x, p.y, p.yaw.unwrap());
        let rel: Vec<Relation> = (0..190)
            .map(|k| Relation {
                t1: truth[k].stamp,
                t2: truth[k + 7].stamp,
                delta: pose(&truth[k]).between(&pose(&truth[k + 7])),
            })
            .collect();
        let s = score(&truth, &rel, &Pose2::default());
        assert_eq!(s.used, 190);
        assert!(s.translation.unwrap().mean < 1e-9);
        assert!(s.rotation_deg.unwrap().mean < 1e-9);
        // A heading error of 1° on every pose gives 0 rotation error (relative), but a
        // trajectory scaled by 1.1 gives a translation error of 10 % of each displacement.
        let scaled: Vec<TimedPose> = truth
            .iter()
            .map(|p| TimedPose {
                x: 1.1 * p.x,
                y: 1.1 * p.y,
                ..*p
            })
            .collect();
        let s = score(&scaled, &rel, &Pose2::default());
        let mean_len = rel.iter().map(|r| r.delta.x.hypot(r.delta.y)).sum::<f64>() / 190.0;
        assert!((s.translation.unwrap().mean - 0.1 * mean_len).abs() < 1e-6);
        let e = parse_relations("1 2 3 4\n", "r.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.txt") && e.contains("line 1"), "{e}");
        let e = parse_path_csv("stamp,x,y\n1,2,nan\n", "p.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.csv") && e.contains("line 2"), "{e}");
    }
}
