//! Rigid poses as OpenCV's calibration uses them: a board point `X` is `R X + t` in camera
//! coordinates, with `R` stored as a Rodrigues vector (axis times angle) in the solver.

use nalgebra::{Matrix3, Rotation3, Vector3};

/// A rigid transform `x -> R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// The rotation.
    pub rotation: Rotation3<f64>,
    /// The translation, metres.
    pub translation: Vector3<f64>,
}

impl Pose {
    /// The identity.
    pub fn identity() -> Self {
        Self { rotation: Rotation3::identity(), translation: Vector3::zeros() }
    }

    /// From a Rodrigues vector and a translation.
    pub fn from_rodrigues(r: Vector3<f64>, t: Vector3<f64>) -> Self {
        Self { rotation: Rotation3::from_scaled_axis(r), translation: t }
    }

    /// The Rodrigues vector of the rotation.
    pub fn rodrigues(&self) -> Vector3<f64> {
        rotation_log(&self.rotation)
    }

    /// From a matrix that is nearly a rotation (made orthonormal by SVD) and a translation.
    pub fn from_matrix(m: &Matrix3<f64>, t: Vector3<f64>) -> Self {
        Self { rotation: nearest_rotation(m), translation: t }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// `self` after `first`: `x -> self(first(x))`.
    pub fn after(&self, first: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * first.rotation,
            translation: self.rotation * first.translation + self.translation,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let r = self.rotation.inverse();
        Pose { rotation: r, translation: -(r * self.translation) }
    }

    /// Angle of the rotation between two poses, radians.
    pub fn angle_to(&self, other: &Pose) -> f64 {
        rotation_angle(&(self.rotation.inverse() * other.rotation))
    }
}

/// A rotation's angle in `[0, π]`, from both its symmetric and skew parts (`acos` of the trace
/// alone is NaN or imprecise near 0 for a matrix a rounding error from orthonormal).
pub fn rotation_angle(r: &Rotation3<f64>) -> f64 {
    let m = r.matrix();
    let skew = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    skew.norm().atan2((m.trace() - 1.0) * 0.5)
}

/// A rotation's Rodrigues vector (axis times angle), precise near the identity.
pub fn rotation_log(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let skew = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let sin = skew.norm();
    let angle = sin.atan2((m.trace() - 1.0) * 0.5);
    if sin < 1e-12 && angle < 1.0 {
        return skew;
    }
    if angle > std::f64::consts::PI - 1e-6 {
        // Near a half turn the skew part vanishes: nalgebra finds the axis from the symmetric part.
        return r.scaled_axis();
    }
    skew * (angle / sin)
}

/// The rotation nearest to `m` in the Frobenius norm (`U Vᵀ` of its SVD, with the sign of the last
/// singular vector flipped when that would be a reflection).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Rotation3::identity();
    };
    let mut r = u * v_t;
    if r.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        r = u * v_t;
    }
    Rotation3::from_matrix_unchecked(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composition_inverse_and_rodrigues_round_trip() {
        let a = Pose::from_rodrigues(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.5, 0.1, 2.0));
        let b = Pose::from_rodrigues(Vector3::new(-0.05, 0.02, 0.01), Vector3::new(0.05, 0.0, 0.0));
        let p = Vector3::new(0.3, -0.1, 0.7);
        assert!((b.after(&a).apply(&p) - b.apply(&a.apply(&p))).norm() < 1e-12);
        assert!((a.inverse().apply(&a.apply(&p)) - p).norm() < 1e-12);
        assert!((a.rodrigues() - Vector3::new(0.1, -0.2, 0.3)).norm() < 1e-12);
        let noisy = a.rotation.matrix() * 1.01;
        assert!((nearest_rotation(&noisy).matrix() - a.rotation.matrix()).norm() < 1e-12);
        let exact = Pose::from_rodrigues(Vector3::new(1e-9, 0.0, 0.0), Vector3::zeros());
        assert!((exact.rodrigues() - Vector3::new(1e-9, 0.0, 0.0)).norm() < 1e-20);
        assert_eq!(a.angle_to(&a), 0.0);
        let half = Pose::from_rodrigues(Vector3::new(0.0, 0.0, std::f64::consts::PI), Vector3::zeros());
        assert!((Pose::identity().angle_to(&half) - std::f64::consts::PI).abs() < 1e-9);
        let reflected = -a.rotation.matrix();
        assert!((nearest_rotation(&reflected).matrix().determinant() - 1.0).abs() < 1e-9);
    }
}
