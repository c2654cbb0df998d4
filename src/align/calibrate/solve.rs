//! Solving a camera and a pair from detected boards, as OpenCV's calibration does it:
//!
//! 1. per view, the board-to-image homography (normalised DLT);
//! 2. Zhang's closed form for the intrinsics (zero skew), or, where it fails, OpenCV's start (the
//!    principal point at the image centre, the focal lengths from the homographies' vanishing
//!    points); per-view poses from `K⁻¹ H`;
//! 3. Levenberg-Marquardt (the `levenberg-marquardt` crate: MINPACK's trust region) on the
//!    intrinsics, the distortion of the chosen model and every view's pose, residuals in pixels;
//!    views whose error is far above the others' are dropped and the camera solved again;
//! 4. for the pair, `thermal_from_rgb` with both cameras' intrinsics fixed (Levenberg-Marquardt over
//!    the extrinsics and each pair's board pose, both cameras' residuals), started from the median
//!    of the per-view relative poses; optionally everything jointly.
//!
//! Rotations are optimised as small Rodrigues corrections to each view's starting rotation, so a
//! board turned by half a turn (a rotation angle near π) is no singularity. Jacobians are central
//! differences, block-sparse: a view's pose moves only that view's residuals.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, Owned, Rotation3, Vector3};

use crate::align::calibrate::board::Board;
use crate::align::calibrate::pose::{Pose, rotation_log};
use crate::align::camera::{Camera, CameraModel};

/// A view's corners in board order, pixels.
pub type Corners = Vec<[f64; 2]>;

/// One pair's corners: RGB, thermal.
type PairCorners = (Corners, Corners);

/// A camera's distortion model, without coefficients: what `--rgb-model` and `--thermal-model` pick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// Pinhole, no distortion.
    None,
    /// OpenCV's k1 k2 p1 p2 k3.
    PlumbBob,
    /// OpenCV's fisheye k1..k4.
    Fisheye,
}

impl ModelKind {
    /// All kinds, in the order the CLI lists them.
    pub const ALL: [ModelKind; 3] = [ModelKind::PlumbBob, ModelKind::Fisheye, ModelKind::None];

    /// The calibration file's name for it.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::None => "none",
            ModelKind::PlumbBob => "plumb_bob",
            ModelKind::Fisheye => "fisheye",
        }
    }

    /// Parses `none`, `plumb_bob` or `fisheye`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Number of distortion coefficients.
    pub fn coefficient_count(self) -> usize {
        match self {
            ModelKind::None => 0,
            ModelKind::PlumbBob => 5,
            ModelKind::Fisheye => 4,
        }
    }

    /// The camera model with these coefficients (zeros where `d` is short).
    pub fn model(self, d: &[f64]) -> CameraModel {
        let at = |i: usize| d.get(i).copied().unwrap_or(0.0);
        match self {
            ModelKind::None => CameraModel::None,
            ModelKind::PlumbBob => CameraModel::PlumbBob([at(0), at(1), at(2), at(3), at(4)]),
            ModelKind::Fisheye => CameraModel::Fisheye([at(0), at(1), at(2), at(3)]),
        }
    }
}

/// Why a camera or pair cannot be solved.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Too few views.
    #[error("{camera}: {usable} usable view(s); at least 3 are needed")]
    TooFewViews {
        /// `rgb`, `thermal` or `pair`.
        camera: &'static str,
        /// How many there were.
        usable: usize,
    },
    /// The views do not constrain the camera.
    #[error("{camera}: the views are degenerate: {reason}")]
    Degenerate {
        /// `rgb` or `thermal`.
        camera: &'static str,
        /// Which degeneracy, with its measure and what to do.
        reason: String,
    },
    /// The solver did not reach a usable answer.
    #[error("{camera}: the solver failed: {reason}")]
    Failed {
        /// `rgb`, `thermal` or `pair`.
        camera: &'static str,
        /// What went wrong.
        reason: String,
    },
}

/// Projects a camera-frame point with intrinsics `[fx, fy, cx, cy, d...]` of `kind`, as
/// [`Camera::project`] does but without its one-to-one domain (the solver explores parameters).
pub fn project(kind: ModelKind, intrinsics: &[f64], p: &Vector3<f64>) -> Option<[f64; 2]> {
    if p.z <= 1e-9 {
        return None;
    }
    let (x, y) = (p.x / p.z, p.y / p.z);
    let d = &intrinsics[4..];
    let (xd, yd) = match kind {
        ModelKind::None => (x, y),
        ModelKind::PlumbBob => {
            let (k1, k2, p1, p2, k3) = (d[0], d[1], d[2], d[3], d[4]);
            let r2 = x * x + y * y;
            let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
            (
                x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
            )
        }
        ModelKind::Fisheye => {
            let r = (x * x + y * y).sqrt();
            let theta = r.atan();
            let t2 = theta * theta;
            let theta_d = theta * (1.0 + d[0] * t2 + d[1] * t2 * t2 + d[2] * t2 * t2 * t2 + d[3] * t2 * t2 * t2 * t2);
            let scale = if r > 1e-8 { theta_d / r } else { 1.0 };
            (x * scale, y * scale)
        }
    };
    Some([intrinsics[0] * xd + intrinsics[2], intrinsics[1] * yd + intrinsics[3]])
}

/// The homography from board coordinates `(x, y)` (metres, z = 0) to pixels, by the DLT on
/// Hartley-normalised points; `None` when the points are degenerate.
pub fn homography(object: &[Vector3<f64>], image: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = object.len().min(image.len());
    if n < 4 {
        return None;
    }
    let normaliser = |points: &mut dyn Iterator<Item = (f64, f64)>| -> Matrix3<f64> {
        let pts: Vec<(f64, f64)> = points.collect();
        let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (mx, my) = (mx / pts.len() as f64, my / pts.len() as f64);
        let spread =
            pts.iter().map(|p| ((p.0 - mx).powi(2) + (p.1 - my).powi(2)).sqrt()).sum::<f64>() / pts.len() as f64;
        let s = if spread > 1e-12 { std::f64::consts::SQRT_2 / spread } else { 1.0 };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let tb = normaliser(&mut object[..n].iter().map(|p| (p.x, p.y)));
    let ti = normaliser(&mut image[..n].iter().map(|p| (p[0], p[1])));
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for k in 0..n {
        let b = tb * Vector3::new(object[k].x, object[k].y, 1.0);
        let m = ti * Vector3::new(image[k][0], image[k][1], 1.0);
        let (x, y) = (b.x / b.z, b.y / b.z);
        let (u, v) = (m.x / m.z, m.y / m.z);
        let rows = [[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u], [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v]];
        for (r, row) in rows.iter().enumerate() {
            for (c, &value) in row.iter().enumerate() {
                a[(2 * k + r, c)] = value;
            }
        }
    }
    let h = smallest_right_singular_vector(&a)?;
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = ti.try_inverse()? * hn * tb;
    let scale = h[(2, 2)];
    (scale.abs() > 1e-300 && h.iter().all(|v| v.is_finite())).then(|| h / scale)
}

/// The right singular vector of the smallest singular value (from the eigenvectors of AᵀA, which
/// for these small, well-normalised systems is accurate enough for a starting point).
fn smallest_right_singular_vector(a: &DMatrix<f64>) -> Option<DVector<f64>> {
    let ata = a.transpose() * a;
    let eigen = ata.symmetric_eigen();
    let (i, _) = eigen.eigenvalues.iter().enumerate().min_by(|x, y| x.1.total_cmp(y.1))?;
    Some(eigen.eigenvectors.column(i).into_owned())
}

/// Zhang's closed-form intrinsics (zero skew) from three or more homographies:
/// `(fx, fy, cx, cy)`, or `None` when the system is degenerate or gives no real camera.
pub fn zhang_intrinsics(homographies: &[Matrix3<f64>]) -> Option<(f64, f64, f64, f64)> {
    if homographies.len() < 2 {
        return None;
    }
    let v = |h: &Matrix3<f64>, i: usize, j: usize| {
        let (hi, hj) = (h.column(i), h.column(j));
        [
            hi[0] * hj[0],
            hi[0] * hj[1] + hi[1] * hj[0],
            hi[1] * hj[1],
            hi[2] * hj[0] + hi[0] * hj[2],
            hi[2] * hj[1] + hi[1] * hj[2],
            hi[2] * hj[2],
        ]
    };
    // Scale each homography to unit norm so that all views weigh alike.
    let mut a = DMatrix::<f64>::zeros(2 * homographies.len() + 1, 6);
    for (k, h) in homographies.iter().enumerate() {
        let h = h / h.norm();
        let v12 = v(&h, 0, 1);
        let (v11, v22) = (v(&h, 0, 0), v(&h, 1, 1));
        for c in 0..6 {
            a[(2 * k, c)] = v12[c];
            a[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    // Zero skew: B12 = 0.
    a[(2 * homographies.len(), 1)] = 1.0;
    let b = smallest_right_singular_vector(&a)?;
    let b = if b[0] < 0.0 { -b } else { b };
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let denominator = b11 * b22 - b12 * b12;
    if b11 <= 0.0 || denominator <= 0.0 {
        return None;
    }
    let cy = (b12 * b13 - b11 * b23) / denominator;
    let lambda = b33 - (b13 * b13 + cy * (b12 * b13 - b11 * b23)) / b11;
    if lambda / b11 <= 0.0 {
        return None;
    }
    let fx = (lambda / b11).sqrt();
    let fy = (lambda * b11 / denominator).sqrt();
    let cx = -b13 * fx * fx / lambda;
    [fx, fy, cx, cy].iter().all(|v| v.is_finite()).then_some((fx, fy, cx, cy))
}

/// OpenCV's start (`initIntrinsicParams2D`): the principal point at the image centre, the focal
/// lengths by least squares from each homography's orthogonal vanishing points.
pub fn centred_intrinsics(homographies: &[Matrix3<f64>], size: (u32, u32)) -> Option<(f64, f64, f64, f64)> {
    let (cx, cy) = ((size.0 as f64 - 1.0) / 2.0, (size.1 as f64 - 1.0) / 2.0);
    let centre = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let mut a = DMatrix::<f64>::zeros(2 * homographies.len(), 2);
    let mut b = DVector::<f64>::zeros(2 * homographies.len());
    for (k, h) in homographies.iter().enumerate() {
        let h = centre * h;
        let (h1, h2) = (h.column(0).into_owned(), h.column(1).into_owned());
        let (d1, d2) = ((h1 + h2) * 0.5, (h1 - h2) * 0.5);
        let n = [h1.norm(), h2.norm(), d1.norm(), d2.norm()];
        let (h1, h2, d1, d2) = (h1 / n[0], h2 / n[1], d1 / n[2], d2 / n[3]);
        a[(2 * k, 0)] = h1[0] * h2[0];
        a[(2 * k, 1)] = h1[1] * h2[1];
        b[2 * k] = -h1[2] * h2[2];
        a[(2 * k + 1, 0)] = d1[0] * d2[0];
        a[(2 * k + 1, 1)] = d1[1] * d2[1];
        b[2 * k + 1] = -d1[2] * d2[2];
    }
    let solution = a.clone().svd(true, true).solve(&b, 1e-12).ok()?;
    let (ix, iy) = (solution[0], solution[1]);
    if ix <= 0.0 || iy <= 0.0 {
        return None;
    }
    Some(((1.0 / ix).sqrt(), (1.0 / iy).sqrt(), cx, cy))
}

/// The board's pose from its homography and `K` (Zhang): `r1, r2, t` from `K⁻¹ H`, made a rotation.
pub fn pose_from_homography(h: &Matrix3<f64>, fx: f64, fy: f64, cx: f64, cy: f64) -> Option<Pose> {
    let k_inv = Matrix3::new(1.0 / fx, 0.0, -cx / fx, 0.0, 1.0 / fy, -cy / fy, 0.0, 0.0, 1.0);
    let m = k_inv * h;
    let scale = 1.0 / m.column(0).norm();
    let sign = if m[(2, 2)] * scale < 0.0 { -1.0 } else { 1.0 };
    let r1 = m.column(0) * scale * sign;
    let r2 = m.column(1) * scale * sign;
    let t = m.column(2) * scale * sign;
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1.into_owned(), r2.into_owned(), r3]);
    r.iter().all(|v| v.is_finite()).then(|| Pose::from_matrix(&r, t.into_owned()))
}

/// One camera's result.
#[derive(Clone, Debug)]
pub struct CameraSolution {
    /// The camera.
    pub camera: Camera,
    /// The model's parameters `[fx, fy, cx, cy, d...]` as solved.
    pub intrinsics: Vec<f64>,
    /// The model.
    pub kind: ModelKind,
    /// Board to camera, per view used (indices into the views given).
    pub poses: Vec<(usize, Pose)>,
    /// RMS reprojection error per view used, pixels.
    pub per_view_rms: Vec<(usize, f64)>,
    /// Views dropped as outliers, with their error in the first solve.
    pub dropped: Vec<(usize, f64)>,
    /// RMS reprojection error over every point of the views used: `sqrt(Σ|e|² / N)`.
    pub rms: f64,
}

/// How views are judged before solving.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveOptions {
    /// A view is dropped when its RMS error is above this many times the median and above
    /// `outlier_floor_px`.
    pub outlier_factor: f64,
    /// Errors below this never make a view an outlier, pixels.
    pub outlier_floor_px: f64,
    /// Least spread of the board normals, degrees, below which the views count as all parallel.
    pub min_tilt_spread_deg: f64,
    /// Least relative spread of distances, `(max - min) / median`, below which the views count as
    /// all at one distance.
    pub min_distance_spread: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self { outlier_factor: 3.0, outlier_floor_px: 0.75, min_tilt_spread_deg: 5.0, min_distance_spread: 0.05 }
    }
}

/// Calibrates one camera of `size` and model `kind` from the views where the board was found
/// (`views[k] = Some(corners in board order)`).
pub fn calibrate_camera(
    name: &'static str,
    board: &Board,
    views: &[Option<Vec<[f64; 2]>>],
    kind: ModelKind,
    size: (u32, u32),
    options: &SolveOptions,
) -> Result<CameraSolution, SolveError> {
    let object = board.object_points();
    let used: Vec<usize> = (0..views.len()).filter(|&k| views[k].is_some()).collect();
    if used.len() < 3 {
        return Err(SolveError::TooFewViews { camera: name, usable: used.len() });
    }
    let points = |k: usize| views[k].as_deref().unwrap_or(&[]);
    let homographies: Vec<Matrix3<f64>> =
        used.iter()
            .map(|&k| homography(&object, points(k)))
            .collect::<Option<_>>()
            .ok_or_else(|| SolveError::Degenerate { camera: name, reason: "a view's corners are collinear".into() })?;
    let start = zhang_intrinsics(&homographies)
        .filter(|&(fx, fy, cx, cy)| {
            let (w, h) = (size.0 as f64, size.1 as f64);
            fx > 0.1 * w
                && fy > 0.1 * w
                && fx < 20.0 * w
                && (fx / fy - 1.0).abs() < 0.3
                && cx > 0.0
                && cx < w
                && cy > 0.0
                && cy < h
        })
        .or_else(|| centred_intrinsics(&homographies, size))
        .ok_or_else(|| SolveError::Degenerate {
            camera: name,
            reason: "the board homographies give no real camera (are all boards parallel?)".into(),
        })?;
    let poses: Vec<Pose> = homographies
        .iter()
        .map(|h| pose_from_homography(h, start.0, start.1, start.2, start.3))
        .collect::<Option<_>>()
        .ok_or_else(|| SolveError::Failed { camera: name, reason: "no pose from a homography".into() })?;
    check_spread(name, &poses, options)?;
    let mut intrinsics = vec![start.0, start.1, start.2, start.3];
    intrinsics.resize(4 + kind.coefficient_count(), 0.0);
    let first = refine_camera(name, kind, size, &object, &used, views, intrinsics, poses)?;
    // Outliers: far above the median error.
    let mut errors: Vec<f64> = first.per_view_rms.iter().map(|e| e.1).collect();
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let limit = (options.outlier_factor * median).max(options.outlier_floor_px);
    let dropped: Vec<(usize, f64)> = first.per_view_rms.iter().copied().filter(|&(_, e)| e > limit).collect();
    if dropped.is_empty() || used.len() - dropped.len() < 3 {
        return Ok(first);
    }
    let kept: Vec<usize> = used.iter().copied().filter(|k| !dropped.iter().any(|d| d.0 == *k)).collect();
    let kept_poses = first.poses.iter().filter(|p| kept.contains(&p.0)).map(|p| p.1).collect();
    let mut second = refine_camera(name, kind, size, &object, &kept, views, first.intrinsics.clone(), kept_poses)?;
    second.dropped = dropped;
    Ok(second)
}

/// Refuses views that cannot fix a camera: boards all parallel, or all at one distance.
fn check_spread(name: &'static str, poses: &[Pose], options: &SolveOptions) -> Result<(), SolveError> {
    let normals: Vec<Vector3<f64>> = poses.iter().map(|p| p.rotation * Vector3::z()).collect();
    let spread = normals
        .iter()
        .flat_map(|a| normals.iter().map(move |b| a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()))
        .fold(0.0, f64::max);
    if spread < options.min_tilt_spread_deg {
        return Err(SolveError::Degenerate {
            camera: name,
            reason: format!(
                "all boards are parallel (their normals differ by at most {spread:.1}°; tilt the board by 15-45° about different axes between views)"
            ),
        });
    }
    let mut distances: Vec<f64> = poses.iter().map(|p| p.translation.norm()).collect();
    distances.sort_by(f64::total_cmp);
    let median = distances[distances.len() / 2];
    let range = distances[distances.len() - 1] - distances[0];
    if range < options.min_distance_spread * median {
        return Err(SolveError::Degenerate {
            camera: name,
            reason: format!(
                "all boards are at one distance ({median:.2} m, within {:.0} mm; capture some nearer and some farther)",
                range * 1000.0
            ),
        });
    }
    Ok(())
}

/// Levenberg-Marquardt on one camera.
#[allow(clippy::too_many_arguments)]
fn refine_camera(
    name: &'static str,
    kind: ModelKind,
    size: (u32, u32),
    object: &[Vector3<f64>],
    used: &[usize],
    views: &[Option<Vec<[f64; 2]>>],
    intrinsics: Vec<f64>,
    poses: Vec<Pose>,
) -> Result<CameraSolution, SolveError> {
    let observed: Vec<Vec<[f64; 2]>> = used.iter().map(|&k| views[k].clone().unwrap_or_default()).collect();
    let problem = MonoProblem {
        kind,
        object: object.to_vec(),
        observed,
        references: poses.iter().map(|p| p.rotation).collect(),
        params: pack_mono(&intrinsics, &poses),
        intrinsic_count: intrinsics.len(),
    };
    let (problem, report) = solver().minimize(problem);
    if !problem.params.iter().all(|v| v.is_finite()) {
        return Err(SolveError::Failed { camera: name, reason: format!("{:?}", report.termination) });
    }
    let (intrinsics, poses) = problem.unpack();
    let mut per_view_rms = Vec::new();
    let (mut total, mut n) = (0.0, 0usize);
    for (v, pose) in poses.iter().enumerate() {
        let e2 = view_squared_errors(kind, &intrinsics, pose, object, &problem.observed[v]);
        total += e2.iter().sum::<f64>();
        n += e2.len();
        per_view_rms.push((used[v], (e2.iter().sum::<f64>() / e2.len().max(1) as f64).sqrt()));
    }
    let model = kind.model(&intrinsics[4..]);
    let camera = Camera::new(intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], model, size);
    Ok(CameraSolution {
        camera,
        intrinsics,
        kind,
        poses: used.iter().copied().zip(poses).collect(),
        per_view_rms,
        dropped: Vec::new(),
        rms: (total / n.max(1) as f64).sqrt(),
    })
}

/// The solver's settings: tight tolerances (the problems are small), bounded work.
fn solver() -> LevenbergMarquardt<f64> {
    LevenbergMarquardt::new().with_ftol(1e-12).with_xtol(1e-12).with_gtol(1e-12).with_patience(60)
}

/// Squared reprojection error of each corner of one view, pixels².
fn view_squared_errors(
    kind: ModelKind,
    intrinsics: &[f64],
    pose: &Pose,
    object: &[Vector3<f64>],
    observed: &[[f64; 2]],
) -> Vec<f64> {
    object
        .iter()
        .zip(observed)
        .map(|(p, o)| match project(kind, intrinsics, &pose.apply(p)) {
            Some(q) => (q[0] - o[0]).powi(2) + (q[1] - o[1]).powi(2),
            None => f64::INFINITY,
        })
        .collect()
}

/// A projection that fails inside the solver counts as this far off, so the step is refused.
const FAILED_RESIDUAL_PX: f64 = 1e4;

fn pack_mono(intrinsics: &[f64], poses: &[Pose]) -> DVector<f64> {
    let mut p = intrinsics.to_vec();
    for pose in poses {
        p.extend_from_slice(&[0.0, 0.0, 0.0]);
        p.extend(pose.translation.iter());
    }
    DVector::from_vec(p)
}

/// The pose of a 6-vector `(δr, t)` relative to its reference rotation.
fn pose_of(reference: &Rotation3<f64>, p: &[f64]) -> Pose {
    Pose {
        rotation: Rotation3::from_scaled_axis(Vector3::new(p[0], p[1], p[2])) * reference,
        translation: Vector3::new(p[3], p[4], p[5]),
    }
}

/// Residuals (x, y per corner) of one view into `out`.
fn view_residuals(
    kind: ModelKind,
    intrinsics: &[f64],
    pose: &Pose,
    object: &[Vector3<f64>],
    observed: &[[f64; 2]],
    out: &mut [f64],
) {
    for (k, (p, o)) in object.iter().zip(observed).enumerate() {
        let (ex, ey) = match project(kind, intrinsics, &pose.apply(p)) {
            Some(q) if q[0].is_finite() && q[1].is_finite() => (q[0] - o[0], q[1] - o[1]),
            _ => (FAILED_RESIDUAL_PX, FAILED_RESIDUAL_PX),
        };
        out[2 * k] = ex;
        out[2 * k + 1] = ey;
    }
}

/// The scale of intrinsic parameter `c` (`fx fy cx cy` in pixels, then coefficients).
fn intrinsic_typical(c: usize) -> f64 {
    if c < 4 { 1.0 } else { 0.1 }
}

/// Central-difference step for a parameter.
fn step(value: f64, typical: f64) -> f64 {
    1e-6 * value.abs().max(typical)
}

struct MonoProblem {
    kind: ModelKind,
    object: Vec<Vector3<f64>>,
    observed: Vec<Vec<[f64; 2]>>,
    references: Vec<Rotation3<f64>>,
    params: DVector<f64>,
    intrinsic_count: usize,
}

impl MonoProblem {
    fn unpack(&self) -> (Vec<f64>, Vec<Pose>) {
        let n = self.intrinsic_count;
        let intrinsics = self.params.as_slice()[..n].to_vec();
        let poses = (0..self.observed.len())
            .map(|v| pose_of(&self.references[v], &self.params.as_slice()[n + 6 * v..n + 6 * v + 6]))
            .collect();
        (intrinsics, poses)
    }

    fn residuals_with(&self, params: &[f64], out: &mut [f64]) {
        let n = self.intrinsic_count;
        let rows = 2 * self.object.len();
        for v in 0..self.observed.len() {
            let pose = pose_of(&self.references[v], &params[n + 6 * v..n + 6 * v + 6]);
            view_residuals(
                self.kind,
                &params[..n],
                &pose,
                &self.object,
                &self.observed[v],
                &mut out[v * rows..(v + 1) * rows],
            );
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for MonoProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.params.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut out = vec![0.0; 2 * self.object.len() * self.observed.len()];
        self.residuals_with(self.params.as_slice(), &mut out);
        Some(DVector::from_vec(out))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let n = self.intrinsic_count;
        let rows = 2 * self.object.len();
        let m = rows * self.observed.len();
        let mut jacobian = DMatrix::<f64>::zeros(m, self.params.len());
        let mut params = self.params.as_slice().to_vec();
        let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
        // Intrinsics move every residual.
        for c in 0..n {
            let h = step(params[c], intrinsic_typical(c));
            let x = params[c];
            params[c] = x + h;
            self.residuals_with(&params, &mut plus);
            params[c] = x - h;
            self.residuals_with(&params, &mut minus);
            params[c] = x;
            for r in 0..m {
                jacobian[(r, c)] = (plus[r] - minus[r]) / (2.0 * h);
            }
        }
        // A view's pose moves only its own residuals.
        let (mut plus, mut minus) = (vec![0.0; rows], vec![0.0; rows]);
        for v in 0..self.observed.len() {
            for q in 0..6 {
                let c = n + 6 * v + q;
                let h = step(params[c], if q < 3 { 0.01 } else { 0.1 });
                let x = params[c];
                params[c] = x + h;
                let pose = pose_of(&self.references[v], &params[n + 6 * v..n + 6 * v + 6]);
                view_residuals(self.kind, &params[..n], &pose, &self.object, &self.observed[v], &mut plus);
                params[c] = x - h;
                let pose = pose_of(&self.references[v], &params[n + 6 * v..n + 6 * v + 6]);
                view_residuals(self.kind, &params[..n], &pose, &self.object, &self.observed[v], &mut minus);
                params[c] = x;
                for r in 0..rows {
                    jacobian[(v * rows + r, c)] = (plus[r] - minus[r]) / (2.0 * h);
                }
            }
        }
        Some(jacobian)
    }
}

/// The pair's result.
#[derive(Clone, Debug)]
pub struct PairSolution {
    /// Thermal camera from RGB camera.
    pub thermal_from_rgb: Pose,
    /// The RGB intrinsics (changed only by a joint refinement).
    pub rgb: Vec<f64>,
    /// The thermal intrinsics (changed only by a joint refinement).
    pub thermal: Vec<f64>,
    /// Pairs used (view indices), with their board-to-RGB pose.
    pub poses: Vec<(usize, Pose)>,
    /// Per pair used: RMS over both images' corners, pixels.
    pub per_view_rms: Vec<(usize, f64)>,
    /// RMS over both cameras' corners of all pairs used: `sqrt(Σ|e|² / (2 N))`.
    pub rms: f64,
    /// Pairs whose thermal labels were turned to agree with the other pairs (even-sum boards), and
    /// by how many quarter turns.
    pub relabelled: Vec<(usize, u8)>,
    /// Pairs dropped because no relabelling agreed with the others, with the angle, degrees.
    pub inconsistent: Vec<(usize, f64)>,
}

/// The symmetry of the board that turns it by `quarters` quarter turns about its centre, as a
/// transform of board coordinates (a square board has four, another two: `quarters` 0 or 2).
fn board_symmetry(board: &Board, quarters: u8) -> Pose {
    let centre =
        Vector3::new((board.cols - 1) as f64 * board.square / 2.0, (board.rows - 1) as f64 * board.square / 2.0, 0.0);
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2 * quarters as f64);
    Pose { rotation: turn, translation: centre - turn * centre }
}

/// Relabels corners by a board symmetry: the point that index `(i, j)` now names is the one the
/// board turned by `quarters` puts there.
pub fn relabel(points: &[[f64; 2]], board: &Board, quarters: u8) -> Vec<[f64; 2]> {
    let (c, r) = (board.cols, board.rows);
    (0..r)
        .flat_map(|j| (0..c).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (a, b) = match quarters % 4 {
                0 => (i, j),
                1 => (r - 1 - j, i),
                2 => (c - 1 - i, r - 1 - j),
                _ => (j, c - 1 - i),
            };
            points[board.index(a, b)]
        })
        .collect()
}

/// Solves `thermal_from_rgb` for pairs seen by both cameras. With `joint`, both cameras' intrinsics
/// are refined with it.
pub fn calibrate_pair(
    board: &Board,
    rgb: &CameraSolution,
    thermal: &CameraSolution,
    rgb_views: &[Option<Vec<[f64; 2]>>],
    thermal_views: &[Option<Vec<[f64; 2]>>],
    joint: bool,
) -> Result<PairSolution, SolveError> {
    let thermal_pose = |k: usize| thermal.poses.iter().find(|p| p.0 == k).map(|p| p.1);
    let pairs: Vec<(usize, Pose, Pose)> =
        rgb.poses.iter().filter_map(|&(k, prgb)| thermal_pose(k).map(|pt| (k, prgb, pt))).collect();
    if pairs.len() < 3 {
        return Err(SolveError::TooFewViews { camera: "pair", usable: pairs.len() });
    }
    // The symmetries a view's labels may be off by. Where colour fixed them (odd-sum boards), a
    // half turn is still tried: a thermal camera that shows the board inverted (dark squares hot,
    // a printed board warmed from behind) labels every view half-turned, and the pairs then agree
    // only as turned; one view whose colour was misjudged is turned back the same way.
    let turns: Vec<u8> = if board.is_square() { vec![0, 1, 2, 3] } else { vec![0, 2] };
    // Per pair and per relabelling of its thermal view, the relative pose it implies.
    let candidates: Vec<Vec<Pose>> = pairs
        .iter()
        .map(|(_, prgb, pt)| {
            turns.iter().map(|&q| pt.after(&board_symmetry(board, q)).after(&prgb.inverse())).collect()
        })
        .collect();
    // Consensus: the candidate that most pairs agree with (within 3°), then their median.
    let agree = 3f64.to_radians();
    let support_within = |c: &Pose, tolerance: f64| {
        candidates.iter().filter(|alts| alts.iter().any(|a| a.angle_to(c) < tolerance)).count()
    };
    let support = |c: &Pose| support_within(c, agree);
    // The best-supported candidate among the pairs' labelling `q`.
    let best_of = |q: usize| candidates.iter().filter_map(|alts| alts.get(q)).max_by_key(|c| support(c)).copied();
    let seed = if board.half_turn_is_visible() {
        // The colours' own labelling unless the turned one is plainly what the pairs agree on
        // (more pairs within the acceptance angle): two views with nearly the same board normal
        // agree by chance when turned, a whole inverted camera's views all do.
        let (own, turned) = (best_of(0), best_of(1));
        let accepted = |c: &Option<Pose>| c.map_or(0, |c| support_within(&c, 10f64.to_radians()));
        if accepted(&turned) > accepted(&own) { turned } else { own }
    } else {
        candidates.iter().flatten().max_by_key(|c| support(c)).copied()
    }
    .unwrap_or_else(Pose::identity);
    let mut relabelled = Vec::new();
    let mut inconsistent = Vec::new();
    let mut chosen: Vec<(usize, u8, Pose)> = Vec::new();
    for (p, alts) in candidates.iter().enumerate() {
        let (q, best) = alts
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.angle_to(&seed).total_cmp(&b.1.angle_to(&seed)))
            .map(|(q, c)| (turns[q], *c))
            .unwrap_or((0, seed));
        let angle = best.angle_to(&seed);
        if angle > 10f64.to_radians() {
            inconsistent.push((pairs[p].0, angle.to_degrees()));
            continue;
        }
        if q != 0 {
            relabelled.push((pairs[p].0, q));
        }
        chosen.push((p, q, best));
    }
    if chosen.len() < 3 {
        return Err(SolveError::TooFewViews { camera: "pair", usable: chosen.len() });
    }
    let start = median_pose(&chosen.iter().map(|c| c.2).collect::<Vec<_>>());
    let object = board.object_points();
    let observed: Vec<PairCorners> = chosen
        .iter()
        .map(|&(p, q, _)| {
            let k = pairs[p].0;
            let r = rgb_views[k].clone().unwrap_or_default();
            let t = relabel(thermal_views[k].as_deref().unwrap_or(&[]), board, q);
            (r, t)
        })
        .collect();
    let used: Vec<usize> = chosen.iter().map(|c| pairs[c.0].0).collect();
    let rgb_poses: Vec<Pose> = chosen.iter().map(|c| pairs[c.0].1).collect();
    let problem = StereoProblem::new(rgb, thermal, object.clone(), observed, start, &rgb_poses, joint);
    let (problem, report) = solver().minimize(problem);
    if !problem.params.iter().all(|v| v.is_finite()) {
        return Err(SolveError::Failed { camera: "pair", reason: format!("{:?}", report.termination) });
    }
    let (rgb_intrinsics, thermal_intrinsics, extrinsics, poses) = problem.unpack();
    let mut per_view_rms = Vec::new();
    let (mut total, mut n) = (0.0, 0usize);
    for (v, pose) in poses.iter().enumerate() {
        let (r, t) = &problem.observed[v];
        let mut e2 = view_squared_errors(rgb.kind, &rgb_intrinsics, pose, &object, r);
        e2.extend(view_squared_errors(thermal.kind, &thermal_intrinsics, &extrinsics.after(pose), &object, t));
        total += e2.iter().sum::<f64>();
        n += e2.len();
        per_view_rms.push((used[v], (e2.iter().sum::<f64>() / e2.len().max(1) as f64).sqrt()));
    }
    Ok(PairSolution {
        thermal_from_rgb: extrinsics,
        rgb: rgb_intrinsics,
        thermal: thermal_intrinsics,
        poses: used.iter().copied().zip(poses).collect(),
        per_view_rms,
        rms: (total / n.max(1) as f64).sqrt(),
        relabelled,
        inconsistent,
    })
}

/// A robust mean of poses: the component-wise median of the translations and of the rotations'
/// Rodrigues vectors relative to the first (OpenCV's stereo start).
fn median_pose(poses: &[Pose]) -> Pose {
    let reference = poses[0].rotation;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let rel: Vec<Vector3<f64>> = poses.iter().map(|p| rotation_log(&(p.rotation * reference.inverse()))).collect();
    let r = Vector3::new(
        median(rel.iter().map(|v| v.x).collect()),
        median(rel.iter().map(|v| v.y).collect()),
        median(rel.iter().map(|v| v.z).collect()),
    );
    let t = Vector3::new(
        median(poses.iter().map(|p| p.translation.x).collect()),
        median(poses.iter().map(|p| p.translation.y).collect()),
        median(poses.iter().map(|p| p.translation.z).collect()),
    );
    Pose { rotation: Rotation3::from_scaled_axis(r) * reference, translation: t }
}

struct StereoProblem {
    rgb_kind: ModelKind,
    thermal_kind: ModelKind,
    object: Vec<Vector3<f64>>,
    observed: Vec<PairCorners>,
    /// Reference rotations: the extrinsics' first, then each pair's.
    references: Vec<Rotation3<f64>>,
    /// `[rgb intrinsics (joint only), thermal intrinsics (joint only)], extrinsics (6), poses (6 each)`.
    params: DVector<f64>,
    rgb_fixed: Vec<f64>,
    thermal_fixed: Vec<f64>,
    joint: bool,
}

impl StereoProblem {
    fn new(
        rgb: &CameraSolution,
        thermal: &CameraSolution,
        object: Vec<Vector3<f64>>,
        observed: Vec<PairCorners>,
        extrinsics: Pose,
        poses: &[Pose],
        joint: bool,
    ) -> Self {
        let mut params = Vec::new();
        if joint {
            params.extend_from_slice(&rgb.intrinsics);
            params.extend_from_slice(&thermal.intrinsics);
        }
        let mut references = vec![extrinsics.rotation];
        params.extend_from_slice(&[0.0, 0.0, 0.0]);
        params.extend(extrinsics.translation.iter());
        for p in poses {
            references.push(p.rotation);
            params.extend_from_slice(&[0.0, 0.0, 0.0]);
            params.extend(p.translation.iter());
        }
        Self {
            rgb_kind: rgb.kind,
            thermal_kind: thermal.kind,
            object,
            observed,
            references,
            params: DVector::from_vec(params),
            rgb_fixed: rgb.intrinsics.clone(),
            thermal_fixed: thermal.intrinsics.clone(),
            joint,
        }
    }

    fn intrinsic_len(&self) -> (usize, usize) {
        if self.joint { (self.rgb_fixed.len(), self.thermal_fixed.len()) } else { (0, 0) }
    }

    /// `(rgb intrinsics, thermal intrinsics, extrinsics, poses)` of a parameter vector.
    fn split<'a>(&'a self, params: &'a [f64]) -> (&'a [f64], &'a [f64], Pose, usize) {
        let (nr, nt) = self.intrinsic_len();
        let (rgb, thermal) = if self.joint {
            (&params[..nr], &params[nr..nr + nt])
        } else {
            (&self.rgb_fixed[..], &self.thermal_fixed[..])
        };
        let e = nr + nt;
        (rgb, thermal, pose_of(&self.references[0], &params[e..e + 6]), e + 6)
    }

    fn unpack(&self) -> (Vec<f64>, Vec<f64>, Pose, Vec<Pose>) {
        let p = self.params.as_slice();
        let (rgb, thermal, extrinsics, first) = self.split(p);
        let poses = (0..self.observed.len())
            .map(|v| pose_of(&self.references[v + 1], &p[first + 6 * v..first + 6 * v + 6]))
            .collect();
        (rgb.to_vec(), thermal.to_vec(), extrinsics, poses)
    }

    /// Residuals of pair `v` (RGB then thermal) into `out`.
    fn pair_residuals(&self, params: &[f64], v: usize, out: &mut [f64]) {
        let (rgb, thermal, extrinsics, first) = self.split(params);
        let pose = pose_of(&self.references[v + 1], &params[first + 6 * v..first + 6 * v + 6]);
        let half = 2 * self.object.len();
        let (r, t) = &self.observed[v];
        view_residuals(self.rgb_kind, rgb, &pose, &self.object, r, &mut out[..half]);
        view_residuals(self.thermal_kind, thermal, &extrinsics.after(&pose), &self.object, t, &mut out[half..]);
    }

    fn residuals_with(&self, params: &[f64], out: &mut [f64]) {
        let rows = 4 * self.object.len();
        for v in 0..self.observed.len() {
            self.pair_residuals(params, v, &mut out[v * rows..(v + 1) * rows]);
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for StereoProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.params.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.params.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut out = vec![0.0; 4 * self.object.len() * self.observed.len()];
        self.residuals_with(self.params.as_slice(), &mut out);
        Some(DVector::from_vec(out))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let rows = 4 * self.object.len();
        let m = rows * self.observed.len();
        let (nr, nt) = self.intrinsic_len();
        let shared = nr + nt + 6;
        let mut jacobian = DMatrix::<f64>::zeros(m, self.params.len());
        let mut params = self.params.as_slice().to_vec();
        let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
        for c in 0..shared {
            let typical = match c {
                c if c < nr => intrinsic_typical(c),
                c if c < nr + nt => intrinsic_typical(c - nr),
                _ => 0.01,
            };
            let h = step(params[c], typical);
            let x = params[c];
            params[c] = x + h;
            self.residuals_with(&params, &mut plus);
            params[c] = x - h;
            self.residuals_with(&params, &mut minus);
            params[c] = x;
            for r in 0..m {
                jacobian[(r, c)] = (plus[r] - minus[r]) / (2.0 * h);
            }
        }
        let (mut plus, mut minus) = (vec![0.0; rows], vec![0.0; rows]);
        for v in 0..self.observed.len() {
            for q in 0..6 {
                let c = shared + 6 * v + q;
                let h = step(params[c], if q < 3 { 0.01 } else { 0.1 });
                let x = params[c];
                params[c] = x + h;
                self.pair_residuals(&params, v, &mut plus);
                params[c] = x - h;
                self.pair_residuals(&params, v, &mut minus);
                params[c] = x;
                for r in 0..rows {
                    jacobian[(v * rows + r, c)] = (plus[r] - minus[r]) / (2.0 * h);
                }
            }
        }
        Some(jacobian)
    }
}

/// How far apart two calibrations put RGB pixels in the thermal image (see [`landing_difference`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landing {
    /// RMS distance, thermal pixels.
    pub rms: f64,
    /// 99th percentile, thermal pixels.
    pub p99: f64,
    /// Largest, thermal pixels.
    pub max: f64,
    /// Samples compared.
    pub count: usize,
}

/// How far apart two calibrations put RGB pixels in the thermal image: for RGB pixels on a grid
/// (every `step` px) at each depth (metres along the RGB optical axis), the distance in thermal
/// pixels between where `a` and `b` land them, over the samples both land inside the thermal
/// image. This is what a registration feels of a calibration's error.
pub fn landing_difference(
    a: &crate::align::calib::Calibration,
    b: &crate::align::calib::Calibration,
    depths: &[f64],
    step: u32,
) -> Landing {
    use crate::align::camera::Criteria;
    let land = |c: &crate::align::calib::Calibration, u: u32, v: u32, z: f64| -> Option<[f64; 2]> {
        let ray = c.rgb.unproject(u as f64, v as f64, Criteria::CONVERGED)?;
        let p = Vector3::new(ray.x * z, ray.y * z, z);
        let q = c.thermal_from_rgb.rotation * p + c.thermal_from_rgb.translation;
        let t = c.thermal.project(&q)?;
        let (w, h) = (c.thermal.size.0 as f64, c.thermal.size.1 as f64);
        (t.x >= 0.0 && t.y >= 0.0 && t.x <= w - 1.0 && t.y <= h - 1.0).then_some([t.x, t.y])
    };
    let step = step.max(1) as usize;
    let mut distances = Vec::new();
    for &z in depths {
        for v in (0..a.rgb.size.1).step_by(step) {
            for u in (0..a.rgb.size.0).step_by(step) {
                if let (Some(p), Some(q)) = (land(a, u, v, z), land(b, u, v, z)) {
                    distances.push((p[0] - q[0]).hypot(p[1] - q[1]));
                }
            }
        }
    }
    distances.sort_by(f64::total_cmp);
    let count = distances.len();
    let rms = (distances.iter().map(|d| d * d).sum::<f64>() / count.max(1) as f64).sqrt();
    let p99 = distances.get((count * 99 / 100).min(count.saturating_sub(1))).copied().unwrap_or(0.0);
    Landing { rms, p99, max: distances.last().copied().unwrap_or(0.0), count }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::calib::{Calibration, Extrinsics};
    use crate::align::calibrate::board::BoardSize;
    use crate::align::calibrate::synth::{self, CaptureSet};
    use rand::rngs::SmallRng;
    use rand::{Rng, SeedableRng};

    /// Exact corners of a synthetic session plus Gaussian-ish noise of `sigma` px.
    fn corners(set: &CaptureSet, sigma: f64, seed: u64) -> (Vec<Option<Corners>>, Vec<Option<Corners>>) {
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut noisy = |points: Vec<[f64; 2]>| -> Vec<[f64; 2]> {
            points
                .into_iter()
                .map(|p| {
                    let n: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
                    let m: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
                    [p[0] + sigma * n, p[1] + sigma * m]
                })
                .collect()
        };
        let mut rgb = Vec::new();
        let mut thermal = Vec::new();
        for k in 0..set.poses.len() {
            rgb.push(synth::true_corners(&set.rig.rgb, &set.board, &set.poses[k]).map(&mut noisy));
            thermal.push(synth::true_corners(&set.rig.thermal, &set.board, &set.thermal_pose(k)).map(&mut noisy));
        }
        (rgb, thermal)
    }

    fn solved(set: &CaptureSet, rgb: &CameraSolution, thermal: &CameraSolution, pair: &PairSolution) -> Calibration {
        let camera =
            |s: &CameraSolution, i: &[f64], size| Camera::new(i[0], i[1], i[2], i[3], s.kind.model(&i[4..]), size);
        Calibration {
            rgb: camera(rgb, &pair.rgb, set.rig.rgb.size),
            thermal: camera(thermal, &pair.thermal, set.rig.thermal.size),
            thermal_from_rgb: Extrinsics {
                rotation: *pair.thermal_from_rgb.rotation.matrix(),
                translation: pair.thermal_from_rgb.translation,
            },
            depth_scale: set.rig.depth_scale,
        }
    }

    #[test]
    fn projection_is_the_cameras() {
        let rig = synth::calibration_rig();
        for camera in [&rig.rgb, &rig.thermal] {
            let kind = match camera.model {
                CameraModel::PlumbBob(_) => ModelKind::PlumbBob,
                CameraModel::Fisheye(_) => ModelKind::Fisheye,
                CameraModel::None => ModelKind::None,
            };
            let mut intrinsics = vec![camera.fx, camera.fy, camera.cx, camera.cy];
            intrinsics.extend(camera.model.coefficients());
            for p in [Vector3::new(0.1, -0.2, 1.0), Vector3::new(-0.4, 0.25, 1.3), Vector3::new(0.0, 0.0, 2.0)] {
                let want = camera.project(&p).unwrap();
                let got = project(kind, &intrinsics, &p).unwrap();
                assert!((got[0] - want.x).abs() < 1e-9 && (got[1] - want.y).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn zhang_recovers_a_pinhole_exactly_from_exact_homographies() {
        let rig = synth::calibration_rig();
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let pinhole = Camera::new(800.0, 790.0, 630.0, 370.0, CameraModel::None, (1280, 720));
        let poses = synth::board_poses(&rig, &board, 6, 1);
        let object = board.object_points();
        let hs: Vec<Matrix3<f64>> = poses
            .iter()
            .map(|p| homography(&object, &synth::true_corners(&pinhole, &board, p).unwrap()).unwrap())
            .collect();
        let (fx, fy, cx, cy) = zhang_intrinsics(&hs).unwrap();
        assert!((fx - 800.0).abs() < 1e-3 && (fy - 790.0).abs() < 1e-3, "{fx} {fy}");
        assert!((cx - 630.0).abs() < 1e-3 && (cy - 370.0).abs() < 1e-3, "{cx} {cy}");
        let pose = pose_from_homography(&hs[2], fx, fy, cx, cy).unwrap();
        let dr = (pose.rotation.matrix() - poses[2].rotation.matrix()).norm();
        let dt = (pose.translation - poses[2].translation).norm();
        assert!(dr < 1e-6 && dt < 1e-6, "{dr} {dt}");
        let (fx, fy, ..) = centred_intrinsics(&hs, (1280, 720)).unwrap();
        assert!((fx - 800.0).abs() < 40.0 && (fy - 790.0).abs() < 40.0, "OpenCV's start is near: {fx} {fy}");
    }

    #[test]
    fn noisy_corners_give_the_true_rig_to_a_small_fraction_of_a_pixel() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 18, 5);
        let depths = [0.7, 1.5, 3.0, 6.0];
        let options = SolveOptions::default();
        for (sigma, joint, rms_limit, p99_limit) in
            [(0.0, false, 1e-9, 1e-9), (0.05, false, 0.15, 0.4), (0.05, true, 0.05, 0.2)]
        {
            let (rgb_views, thermal_views) = corners(&set, sigma, 9);
            let rgb =
                calibrate_camera("rgb", &board, &rgb_views, ModelKind::PlumbBob, set.rig.rgb.size, &options).unwrap();
            let thermal =
                calibrate_camera("thermal", &board, &thermal_views, ModelKind::Fisheye, set.rig.thermal.size, &options)
                    .unwrap();
            assert!(rgb.rms <= 1.5 * sigma + 1e-9 && thermal.rms <= 1.5 * sigma + 1e-9, "{} {}", rgb.rms, thermal.rms);
            assert!(rgb.dropped.is_empty() && thermal.dropped.is_empty());
            let pair = calibrate_pair(&board, &rgb, &thermal, &rgb_views, &thermal_views, joint).unwrap();
            assert!(pair.relabelled.is_empty() && pair.inconsistent.is_empty());
            let landing = landing_difference(&set.rig, &solved(&set, &rgb, &thermal, &pair), &depths, 16);
            assert!(landing.count > 5000, "{landing:?}");
            assert!(
                landing.rms < rms_limit && landing.p99 < p99_limit,
                "corner noise {sigma} px, joint {joint}: {landing:?}"
            );
        }
    }

    #[test]
    fn an_even_board_half_turned_in_one_image_of_a_pair_is_relabelled_by_pose_consistency() {
        let board = Board::new(BoardSize { cols: 8, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 10, 2);
        let (rgb_views, mut thermal_views) = corners(&set, 0.03, 4);
        thermal_views[3] = thermal_views[3].as_ref().map(|p| relabel(p, &board, 2));
        let options = SolveOptions::default();
        let rgb = calibrate_camera("rgb", &board, &rgb_views, ModelKind::PlumbBob, set.rig.rgb.size, &options).unwrap();
        let thermal =
            calibrate_camera("thermal", &board, &thermal_views, ModelKind::Fisheye, set.rig.thermal.size, &options)
                .unwrap();
        let pair = calibrate_pair(&board, &rgb, &thermal, &rgb_views, &thermal_views, false).unwrap();
        assert_eq!(pair.relabelled, vec![(3, 2)]);
        assert!(pair.rms < 0.08, "{}", pair.rms);
    }

    /// An odd board's colour fixes each view's labels, but an inverted thermal camera turns them
    /// all, and a misjudged view turns one: the pairs' agreement turns them back.
    #[test]
    fn an_odd_board_turned_in_every_thermal_view_or_in_one_is_relabelled_by_pose_consistency() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 8, 6);
        let (rgb_views, thermal_views) = corners(&set, 0.03, 4);
        let options = SolveOptions::default();
        let rgb = calibrate_camera("rgb", &board, &rgb_views, ModelKind::PlumbBob, set.rig.rgb.size, &options).unwrap();
        let solve = |thermal_views: &[Option<Corners>]| {
            let thermal =
                calibrate_camera("thermal", &board, thermal_views, ModelKind::Fisheye, set.rig.thermal.size, &options)
                    .unwrap();
            calibrate_pair(&board, &rgb, &thermal, &rgb_views, thermal_views, false).unwrap()
        };
        let mut one = thermal_views.clone();
        one[5] = one[5].as_ref().map(|p| relabel(p, &board, 2));
        let pair = solve(&one);
        assert_eq!(pair.relabelled, vec![(5, 2)]);
        assert!(pair.rms < 0.08, "{}", pair.rms);
        let all: Vec<Option<Corners>> =
            thermal_views.iter().map(|v| v.as_ref().map(|p| relabel(p, &board, 2))).collect();
        let pair = solve(&all);
        assert_eq!(pair.relabelled.len(), set.poses.len(), "{:?}", pair.relabelled);
        assert!(pair.rms < 0.08, "{}", pair.rms);
    }

    #[test]
    fn a_view_with_wrong_corners_is_dropped_and_degenerate_views_are_refused() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 8, 3);
        let (mut rgb_views, _) = corners(&set, 0.05, 1);
        // A view whose corners were found 6 px off in one half.
        if let Some(points) = rgb_views[5].as_mut() {
            points.iter_mut().skip(27).for_each(|p| p[0] += 6.0);
        }
        let rgb = calibrate_camera(
            "rgb",
            &board,
            &rgb_views,
            ModelKind::PlumbBob,
            set.rig.rgb.size,
            &SolveOptions::default(),
        )
        .unwrap();
        assert_eq!(rgb.dropped.iter().map(|d| d.0).collect::<Vec<_>>(), vec![5]);
        assert!(rgb.rms < 0.1, "{}", rgb.rms);
        // All boards parallel: the same pose moved sideways.
        let rig = &set.rig;
        let parallel: Vec<Option<Vec<[f64; 2]>>> = (0..5)
            .map(|k| {
                let mut pose = set.poses[0];
                pose.rotation = Rotation3::identity();
                pose.translation = Vector3::new(-0.25 + 0.02 * k as f64, -0.15, 1.0 + 0.3 * k as f64);
                synth::true_corners(&rig.rgb, &board, &pose)
            })
            .collect();
        let err =
            calibrate_camera("rgb", &board, &parallel, ModelKind::PlumbBob, rig.rgb.size, &SolveOptions::default())
                .unwrap_err();
        assert!(err.to_string().contains("degenerate"), "{err}");
        let two = &rgb_views[..2];
        assert_eq!(
            calibrate_camera("rgb", &board, two, ModelKind::PlumbBob, rig.rgb.size, &SolveOptions::default())
                .unwrap_err(),
            SolveError::TooFewViews { camera: "rgb", usable: 2 }
        );
    }
}
