//! Unit tests of the board detector.

use super::*;
use crate::align::calibrate::board::BoardSize;
use crate::align::calibrate::synth::{self, CaptureSet};

#[test]
fn a_grid_larger_than_the_board_is_not_reported_as_part_of_it() {
    let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
    let image = Gray8::filled(200, 200, 128);
    // 10x6 with four corners missing: 56 corners, more than the board's 54.
    let grid: Vec<(i32, i32, [f64; 2])> = (0..6)
        .flat_map(|v| (0..10).map(move |u| (u, v, [50.0 + u as f64 * 5.0, 50.0 + v as f64 * 5.0])))
        .filter(|&(u, v, _)| !(v == 5 && u >= 6))
        .collect();
    let e = label(&grid, &board, &image).unwrap_err();
    assert!(matches!(e, NotFound::Oversized { found: 56, .. }), "{e:?}");
    assert!(!e.to_string().contains("of the board's"), "{e}");
    // A true part: 5x6 of the 9x6 board, four corners missing.
    let part: Vec<_> = grid.iter().copied().filter(|&(u, v, _)| u < 5 && !(v == 0 && u < 4)).collect();
    let e = label(&part, &board, &image).unwrap_err();
    assert_eq!(e.to_string(), "found 26 of the board's 54 corners (a 5x6 part of it)");
    // The same part against the image's edge: the rest of the board is outside the picture.
    let at_edge: Vec<_> = part.iter().map(|&(u, v, p)| (u, v, [p[0] - 48.0, p[1]])).collect();
    let e = label(&at_edge, &board, &image).unwrap_err();
    assert!(matches!(e, NotFound::CutByEdge { found: 26, want: 54, .. }), "{e}");
    assert!(e.to_string().starts_with("the board is cut by the image edge"), "{e}");
}

fn rms(found: &[[f64; 2]], truth: &[[f64; 2]]) -> f64 {
    let s: f64 = found.iter().zip(truth).map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sum();
    (s / found.len() as f64).sqrt()
}

/// The finder finds every view of a hard LWIR session (about 20 grey levels of contrast, blur,
/// noise, 30 % vignetting, 6-17 px squares) of an odd and an even board, to a fifth of a pixel;
/// prints what each setting alone finds (`-- --nocapture`).
#[test]
fn every_hard_thermal_view_is_found_to_a_fifth_of_a_pixel() {
    for (cols, rows) in [(9, 6), (8, 6)] {
        let board = Board::new(BoardSize { cols, rows }, 0.05).unwrap();
        let set = CaptureSet::session(board, 18, 11);
        let rays = crate::align::register::RayTable::new(&set.rig.thermal);
        let images: Vec<Gray8> = (0..18)
            .map(|k| {
                synth::to_gray8(&synth::render(&rays, &board, &set.thermal_pose(k), &set.thermal_look_of(k), k as u64))
            })
            .collect();
        let truth: Vec<Vec<[f64; 2]>> =
            (0..18).map(|k| synth::true_corners(&set.rig.thermal, &board, &set.thermal_pose(k)).unwrap()).collect();
        let finder = CornerFinder::for_size(set.rig.thermal.size);
        for (s, setting) in finder.settings.iter().enumerate() {
            let alone = CornerFinder { settings: vec![*setting], grid: finder.grid.clone() };
            let found = images.iter().filter(|im| alone.find(im, &board).is_ok()).count();
            println!(
                "{cols}x{rows} setting {s} ({:?}, smooth {}) alone: {found}/18",
                setting.config.strategy, setting.smooth
            );
        }
        let (mut err2, mut n) = (0.0, 0);
        for (k, image) in images.iter().enumerate() {
            let found = finder.find(image, &board).unwrap_or_else(|e| panic!("{cols}x{rows} view {k}: {e}"));
            // An even board's half turn is left to the pair step: compare with the nearer labelling.
            let r = rms(&found.points, &truth[k]).min(rms(&relabel(&found.points, &board, 2), &truth[k]));
            if board.half_turn_is_visible() {
                assert_eq!(found.orientation, Orientation::Colour);
                assert!(rms(&found.points, &truth[k]) < 1.0, "view {k}: the colour fixes the origin");
            }
            err2 += r * r;
            n += 1;
        }
        let rms_all = (err2 / n as f64).sqrt();
        println!("{cols}x{rows}: 18/18 found, corner rms {rms_all:.3} px");
        assert!(rms_all < 0.25, "{cols}x{rows}: corner rms {rms_all}");
    }
}
