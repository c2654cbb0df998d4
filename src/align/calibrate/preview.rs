//! Looking at a calibration: an image with its lens distortion removed (what a pinhole camera with
//! the same focal lengths and principal point would see), so that the board's lines come out
//! straight when the distortion was solved right.

use crate::align::camera::Camera;
use crate::base::raster::{Gray8, Plane};

/// `image` (taken by `camera`) as the distortion-free pinhole with the same `K` sees it; pixels
/// that see outside the image (or outside the model's one-to-one domain) are 0.
pub fn undistort(camera: &Camera, image: &Gray8) -> Gray8 {
    let (w, h) = image.size();
    let mut out = vec![0u8; w as usize * h as usize];
    for v in 0..h {
        for u in 0..w {
            let ray =
                nalgebra::Vector3::new((u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy, 1.0);
            let Some(p) = camera.project(&ray) else { continue };
            if let Some(value) = bilinear(image, p.x, p.y) {
                out[v as usize * w as usize + u as usize] = value;
            }
        }
    }
    Plane::from_pixels(w, h, out).unwrap_or_else(|| Plane::filled(w, h, 0))
}

/// The image at a sub-pixel position (pixel centres at integers), `None` outside it.
fn bilinear(image: &Gray8, x: f64, y: f64) -> Option<u8> {
    let (w, h) = image.size();
    if !(x >= 0.0 && y >= 0.0 && x <= w as f64 - 1.0 && y <= h as f64 - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor().min(w as f64 - 2.0).max(0.0) as u32, y.floor().min(h as f64 - 2.0).max(0.0) as u32);
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |u: u32, v: u32| image.get(u.min(w - 1) as i64, v.min(h - 1) as i64).unwrap_or(0) as f64;
    let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
    let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
    Some((top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::calibrate::board::{Board, BoardSize};
    use crate::align::calibrate::synth::{self, CaptureSet};

    #[test]
    fn undistorting_with_the_true_camera_puts_the_board_corners_where_a_pinhole_would() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let mut set = CaptureSet::session(board, 3, 4);
        set.thermal_look.noise_sigma = 0.0;
        set.thermal_look.vignetting = 0.0;
        set.thermal_look.bright = 220.0;
        set.thermal_look.dark = 30.0;
        set.thermal_look.surround = 30.0;
        let (_, thermal) = &set.render_all()[1];
        let camera = &set.rig.thermal;
        let flat = undistort(camera, &synth::to_gray8(thermal));
        let pinhole = Camera::new(
            camera.fx,
            camera.fy,
            camera.cx,
            camera.cy,
            crate::align::camera::CameraModel::None,
            camera.size,
        );
        let want = synth::true_corners(&pinhole, &board, &set.thermal_pose(1)).unwrap();
        let found = crate::align::calibrate::find_board(&flat, &board).unwrap();
        let rms =
            (found.points.iter().zip(&want).map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sum::<f64>()
                / want.len() as f64)
                .sqrt();
        assert!(rms < 0.3, "{rms}");
    }
}
