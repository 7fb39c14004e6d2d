//! Planar rigid transforms (SE(2)): a position and a heading.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// A planar pose: `x`, `y` in metres, heading `th` in radians (in (-π, π]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub th: f64,
}

/// `a` wrapped into (-π, π].
pub fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

impl Pose2 {
    /// The pose at (`x`, `y`) with heading `th` (wrapped).
    pub fn new(x: f64, y: f64, th: f64) -> Self {
        Pose2 { x, y, th: wrap(th) }
    }

    /// `self ∘ other`: `other` expressed in the frame of `self`, taken to the outer frame.
    pub fn compose(&self, o: &Pose2) -> Pose2 {
        let (s, c) = self.th.sin_cos();
        Pose2::new(
            self.x + c * o.x - s * o.y,
            self.y + s * o.x + c * o.y,
            self.th + o.th,
        )
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.th.sin_cos();
        Pose2::new(-c * self.x - s * self.y, s * self.x - c * self.y, -self.th)
    }

    /// `self⁻¹ ∘ other`: `other` in the frame of `self`.
    pub fn between(&self, o: &Pose2) -> Pose2 {
        self.inverse().compose(o)
    }

    /// A point of this frame in the outer frame.
    pub fn apply(&self, p: (f64, f64)) -> (f64, f64) {
        let (s, c) = self.th.sin_cos();
        (self.x + c * p.0 - s * p.1, self.y + s * p.0 + c * p.1)
    }

    /// Distance between the positions.
    pub fn dist(&self, o: &Pose2) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }

    /// `true` when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.th.is_finite()
    }

    /// The planar part of a 3D transform (its translation's x, y and its yaw).
    pub fn from_isometry(iso: &Isometry3<f64>) -> Pose2 {
        let t = iso.translation.vector;
        Pose2::new(t.x, t.y, iso.rotation.euler_angles().2)
    }

    /// The 3D transform of this planar pose (z = 0, rotation about z).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Vector3::new(self.x, self.y, 0.0).into(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.th),
        )
    }

    /// Linear interpolation of position and shortest-arc interpolation of heading, `s` in
    /// [0, 1].
    pub fn lerp(&self, o: &Pose2, s: f64) -> Pose2 {
        Pose2::new(
            self.x + s * (o.x - self.x),
            self.y + s * (o.y - self.y),
            self.th + s * wrap(o.th - self.th),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_inverse_between_agree() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(-0.5, 3.0, -2.9);
        let d = a.between(&b);
        let back = a.compose(&d);
        assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
        assert!(wrap(back.th - b.th).abs() < 1e-12);
        let id = a.compose(&a.inverse());
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.th.abs() < 1e-12);
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
