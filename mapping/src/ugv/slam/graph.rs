//! The pose graph: planar poses joined by relative-pose constraints, optimised by
//! Levenberg–Marquardt on the sparse normal equations (faer's supernodal sparse Cholesky
//! with a fill-reducing ordering).
//!
//! The error of a constraint `z` between poses `a` and `b` is `z⁻¹ ∘ (a⁻¹ ∘ b)` as
//! (x, y, θ), weighted by a diagonal information; loop-closure constraints carry a Huber
//! kernel (re-weighted each iteration) so that one wrong closure that passed the scan checks
//! cannot pull the whole trajectory with a quadratic force.

use std::collections::HashMap;

use faer::linalg::solvers::SolveCore;
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{Matrix3, Vector3};

use super::SlamError;
use super::pose::{Pose2, wrap};

/// The 3×3 blocks of a sparse symmetric matrix by (row, col) pose, lower triangle.
type Blocks = HashMap<(usize, usize), Matrix3<f64>>;

/// A relative-pose constraint: `b` seen from `a` is `z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    /// From pose.
    pub a: usize,
    /// To pose.
    pub b: usize,
    /// The measured relative pose.
    pub z: Pose2,
    /// Information (inverse variance) of x, y (in `a`'s frame after `z`) and θ.
    pub info: [f64; 3],
    /// Huber threshold on the whitened error norm; `None`: quadratic.
    pub huber: Option<f64>,
}

impl Constraint {
    /// The whitened error (`√(eᵀΩe)`) of this constraint at `poses`.
    pub fn whitened_error(&self, poses: &[Pose2]) -> f64 {
        let e = error(&poses[self.a], &poses[self.b], &self.z);
        (e[0] * e[0] * self.info[0] + e[1] * e[1] * self.info[1] + e[2] * e[2] * self.info[2])
            .sqrt()
    }
}

fn error(a: &Pose2, b: &Pose2, z: &Pose2) -> Vector3<f64> {
    let e = z.between(&a.between(b));
    Vector3::new(e.x, e.y, wrap(e.th))
}

/// What one optimisation did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OptimizeReport {
    /// Iterations run.
    pub iterations: usize,
    /// Weighted squared error before.
    pub initial_chi2: f64,
    /// ... and after.
    pub final_chi2: f64,
}

/// Poses and constraints.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    /// The poses (the first is held fixed).
    pub poses: Vec<Pose2>,
    /// The constraints.
    pub constraints: Vec<Constraint>,
}

impl PoseGraph {
    fn chi2(&self, poses: &[Pose2]) -> f64 {
        self.constraints
            .iter()
            .map(|c| {
                let r = c.whitened_error(poses);
                match c.huber {
                    Some(k) if r > k => 2.0 * k * r - k * k,
                    _ => r * r,
                }
            })
            .sum()
    }

    /// Optimises the poses (at most `max_iterations` Levenberg–Marquardt steps); the first
    /// pose stays where it is.
    pub fn optimize(&mut self, max_iterations: usize) -> Result<OptimizeReport, SlamError> {
        let n = self.poses.len();
        let mut report = OptimizeReport {
            initial_chi2: self.chi2(&self.poses),
            ..OptimizeReport::default()
        };
        report.final_chi2 = report.initial_chi2;
        if n < 2 || self.constraints.is_empty() {
            return Ok(report);
        }
        let mut lambda = 1e-4;
        for _ in 0..max_iterations {
            report.iterations += 1;
            let (blocks, rhs) = self.normal_equations();
            let step = solve(n, &blocks, &rhs, lambda)?;
            let trial: Vec<Pose2> = self
                .poses
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    if i == 0 {
                        *p
                    } else {
                        Pose2::new(
                            p.x + step[3 * i],
                            p.y + step[3 * i + 1],
                            p.th + step[3 * i + 2],
                        )
                    }
                })
                .collect();
            let chi2 = self.chi2(&trial);
            let max_step = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if chi2 <= report.final_chi2 {
                self.poses = trial;
                let gain = report.final_chi2 - chi2;
                report.final_chi2 = chi2;
                lambda = (lambda * 0.3).max(1e-9);
                if max_step < 1e-4 || gain < 1e-6 * chi2.max(1e-12) {
                    break;
                }
            } else {
                lambda *= 10.0;
                if lambda > 1e6 {
                    break;
                }
            }
        }
        Ok(report)
    }

    /// The 3×3 blocks of JᵀΩJ (lower triangle, by (row, col) pose) and JᵀΩe.
    fn normal_equations(&self) -> (Blocks, Vec<f64>) {
        let n = self.poses.len();
        let mut blocks: Blocks = HashMap::with_capacity(n + 2 * self.constraints.len());
        let mut rhs = vec![0.0; 3 * n];
        for c in &self.constraints {
            let (a, b) = (&self.poses[c.a], &self.poses[c.b]);
            let e = error(a, b, &c.z);
            let (sa, ca) = a.th.sin_cos();
            let (sz, cz) = c.z.th.sin_cos();
            // Rzᵀ, Raᵀ and d(Raᵀ)/dθ.
            let rzt = nalgebra::Matrix2::new(cz, sz, -sz, cz);
            let rat = nalgebra::Matrix2::new(ca, sa, -sa, ca);
            let drat = nalgebra::Matrix2::new(-sa, ca, -ca, -sa);
            let dt = nalgebra::Vector2::new(b.x - a.x, b.y - a.y);
            let m = rzt * rat;
            let dth = rzt * drat * dt;
            let mut ja = Matrix3::zeros();
            let mut jb = Matrix3::zeros();
            for r in 0..2 {
                for k in 0..2 {
                    ja[(r, k)] = -m[(r, k)];
                    jb[(r, k)] = m[(r, k)];
                }
                ja[(r, 2)] = dth[r];
            }
            ja[(2, 2)] = -1.0;
            jb[(2, 2)] = 1.0;
            let mut w = 1.0;
            if let Some(k) = c.huber {
                let r = c.whitened_error(&self.poses);
                if r > k {
                    w = k / r;
                }
            }
            let omega = Matrix3::from_diagonal(&Vector3::from(c.info)) * w;
            let ha = ja.transpose() * omega;
            let hb = jb.transpose() * omega;
            let (i, j) = (c.a, c.b);
            *blocks.entry((i, i)).or_insert_with(Matrix3::zeros) += ha * ja;
            *blocks.entry((j, j)).or_insert_with(Matrix3::zeros) += hb * jb;
            // Lower triangle: row block > column block.
            if i != j {
                let (r, col, m) = if j > i {
                    (j, i, hb * ja)
                } else {
                    (i, j, ha * jb)
                };
                *blocks.entry((r, col)).or_insert_with(Matrix3::zeros) += m;
            }
            let ga = ha * e;
            let gb = hb * e;
            for k in 0..3 {
                rhs[3 * i + k] += ga[k];
                rhs[3 * j + k] += gb[k];
            }
        }
        (blocks, rhs)
    }
}

/// Solves (H + λ·diag(H)) Δ = −g with pose 0 held fixed.
fn solve(
    n: usize,
    blocks: &HashMap<(usize, usize), Matrix3<f64>>,
    rhs: &[f64],
    lambda: f64,
) -> Result<Vec<f64>, SlamError> {
    let dim = 3 * n;
    let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(blocks.len() * 9 + 3);
    for (&(bi, bj), m) in blocks {
        if bi == 0 || bj == 0 {
            continue;
        }
        for r in 0..3 {
            for c in 0..3 {
                let (row, col) = (3 * bi + r, 3 * bj + c);
                if row < col {
                    continue;
                }
                let mut v = m[(r, c)];
                if row == col {
                    v += lambda * v.abs().max(1e-6) + 1e-9;
                }
                triplets.push(Triplet::new(row, col, v));
            }
        }
    }
    for k in 0..3 {
        triplets.push(Triplet::new(k, k, 1.0));
    }
    let h = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &triplets)
        .map_err(|e| SlamError::Solver(format!("building the normal equations: {e:?}")))?;
    let llt = h
        .sp_cholesky(faer::Side::Lower)
        .map_err(|e| SlamError::Solver(format!("sparse Cholesky: {e:?}")))?;
    let mut b = faer::Mat::<f64>::from_fn(dim, 1, |i, _| if i < 3 { 0.0 } else { -rhs[i] });
    llt.solve_in_place_with_conj(faer::Conj::No, b.as_mut());
    let out: Vec<f64> = (0..dim).map(|i| b[(i, 0)]).collect();
    if out.iter().any(|v| !v.is_finite()) {
        return Err(SlamError::Solver("the step is not finite".into()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_loop_closes_and_a_false_closure_is_held_by_the_kernel() {
        // A robot drives a 10 m square four times with a biased odometry (1° too much turn per
        // step); a closure to the start each lap pulls it back.
        let truth: Vec<Pose2> = (0..160)
            .map(|k| {
                let side = (k / 10) % 4;
                let s = (k % 10) as f64;
                let th = side as f64 * std::f64::consts::FRAC_PI_2;
                let start = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)][side];
                let (dx, dy) = (th.cos(), th.sin());
                Pose2::new(start.0 + dx * s, start.1 + dy * s, th)
            })
            .collect();
        let mut g = PoseGraph::default();
        g.poses.push(truth[0]);
        for k in 1..truth.len() {
            let mut z = truth[k - 1].between(&truth[k]);
            z.th += 1f64.to_radians();
            let prev = g.poses[k - 1];
            g.poses.push(prev.compose(&z));
            g.constraints.push(Constraint {
                a: k - 1,
                b: k,
                z,
                info: [100.0, 100.0, 1000.0],
                huber: None,
            });
        }
        for lap in 1..4 {
            g.constraints.push(Constraint {
                a: 0,
                b: 40 * lap,
                z: truth[0].between(&truth[40 * lap]),
                info: [400.0, 400.0, 4000.0],
                huber: Some(3.0),
            });
        }
        // A false closure: pose 20 claimed to be at pose 100's place 5 m away.
        g.constraints.push(Constraint {
            a: 20,
            b: 100,
            z: Pose2::new(5.0, 0.0, 0.0),
            info: [400.0, 400.0, 4000.0],
            huber: Some(3.0),
        });
        let before = g.poses[120].dist(&truth[120]);
        let rep = g.optimize(30).unwrap();
        assert!(rep.final_chi2 < rep.initial_chi2);
        let after = g.poses[120].dist(&truth[120]);
        assert!(before > 3.0 && after < 1.0, "{before} -> {after}");
        // The false closure is the one the optimised graph disagrees with most.
        let errors: Vec<f64> = g
            .constraints
            .iter()
            .filter(|c| c.huber.is_some())
            .map(|c| c.whitened_error(&g.poses))
            .collect();
        let (last, rest) = errors.split_last().unwrap();
        assert!(rest.iter().all(|e| e < last), "{errors:?}");
    }
}
