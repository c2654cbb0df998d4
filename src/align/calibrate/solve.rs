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

mod pair;

pub use pair::{Landing, PairSolution, calibrate_pair, landing_difference, relabel};

#[cfg(test)]
mod tests;
