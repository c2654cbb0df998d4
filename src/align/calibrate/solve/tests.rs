//! Unit tests of the calibration solver.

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
    let camera = |s: &CameraSolution, i: &[f64], size| Camera::new(i[0], i[1], i[2], i[3], s.kind.model(&i[4..]), size);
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
        let rgb = calibrate_camera("rgb", &board, &rgb_views, ModelKind::PlumbBob, set.rig.rgb.size, &options).unwrap();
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
    let all: Vec<Option<Corners>> = thermal_views.iter().map(|v| v.as_ref().map(|p| relabel(p, &board, 2))).collect();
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
    let rgb =
        calibrate_camera("rgb", &board, &rgb_views, ModelKind::PlumbBob, set.rig.rgb.size, &SolveOptions::default())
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
    let err = calibrate_camera("rgb", &board, &parallel, ModelKind::PlumbBob, rig.rgb.size, &SolveOptions::default())
        .unwrap_err();
    assert!(err.to_string().contains("degenerate"), "{err}");
    let two = &rgb_views[..2];
    assert_eq!(
        calibrate_camera("rgb", &board, two, ModelKind::PlumbBob, rig.rgb.size, &SolveOptions::default()).unwrap_err(),
        SolveError::TooFewViews { camera: "rgb", usable: 2 }
    );
}
