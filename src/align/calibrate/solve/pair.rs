//! The pair: `thermal_from_rgb` with both cameras' intrinsics fixed (Levenberg-Marquardt over the
//! extrinsics and each pair's board pose, both cameras' residuals), started from the median of the
//! per-view relative poses, board symmetries resolved between the two cameras' labellings, and how
//! far one camera's corners land from the other's.

use super::*;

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
