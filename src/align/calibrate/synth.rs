//! Calibration captures rendered with known geometry, for tests, benchmarks and for a user to try
//! `calibrate` before building a board: the passive board at chosen poses, seen by an RGB camera
//! (`plumb_bob`) and a thermal camera (`fisheye`) a few centimetres apart with a slight rotation,
//! each through its exact distortion, 3x3 supersampled; the thermal blurred, noisy, vignetted and
//! with low contrast that varies across the board and between views.

use std::path::Path;

use nalgebra::{Rotation3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

use crate::align::calib::{Calibration, Extrinsics};
use crate::align::calibrate::board::Board;
use crate::align::calibrate::pose::Pose;
use crate::align::camera::{Camera, CameraModel};
use crate::align::register::RayTable;
use crate::base::filter::gaussian_blur;
use crate::base::raster::{self, Gray8, Gray16, Plane, RasterError, Rgb8};

/// How one image of the board looks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Look {
    /// Level of the black acrylic (dark squares and margin).
    pub dark: f64,
    /// Level of the aluminium squares at the board's centre.
    pub bright: f64,
    /// How much the bright level changes across the board, as a fraction of the contrast
    /// (uneven reflection of the warm person; uneven light in RGB).
    pub contrast_gradient: f64,
    /// Level of the wall behind the board.
    pub surround: f64,
    /// Gaussian blur, pixels.
    pub blur_sigma: f64,
    /// Additive noise, levels.
    pub noise_sigma: f64,
    /// Fraction of the level lost at the image's corners (cos⁴-like falloff, quadratic in radius).
    pub vignetting: f64,
}

impl Look {
    /// A well-lit RGB capture with uneven light.
    pub const RGB: Look = Look {
        dark: 28.0,
        bright: 210.0,
        contrast_gradient: 0.35,
        surround: 120.0,
        blur_sigma: 0.7,
        noise_sigma: 2.0,
        vignetting: 0.25,
    };

    /// A hard LWIR capture: about 20 grey levels of contrast on an 8-bit AGC image, blurred,
    /// noisy and vignetted, the acrylic as warm as the wall.
    pub const THERMAL_HARD: Look = Look {
        dark: 100.0,
        bright: 120.0,
        contrast_gradient: 0.4,
        surround: 100.0,
        blur_sigma: 1.0,
        noise_sigma: 2.0,
        vignetting: 0.3,
    };
}

/// The rig the captures are rendered with: RGB 1280x720 with barrel distortion, thermal 320x256
/// (a FLIR Boson's size) with a fisheye lens of about 52° across, 4.5 cm apart, rotated by about
/// one degree about each axis.
pub fn calibration_rig() -> Calibration {
    let rgb =
        Camera::new(820.0, 818.5, 642.6, 357.1, CameraModel::PlumbBob([-0.12, 0.05, 4e-4, -6e-4, -0.008]), (1280, 720));
    let thermal =
        Camera::new(330.0, 329.2, 160.8, 126.6, CameraModel::Fisheye([0.02, -0.03, 0.01, -0.002]), (320, 256));
    let rotation = *Rotation3::from_euler_angles(0.010, -0.015, 0.006).matrix();
    Calibration {
        rgb,
        thermal,
        thermal_from_rgb: Extrinsics { rotation, translation: Vector3::new(0.045, -0.012, 0.004) },
        depth_scale: crate::align::scene::DEPTH_SCALE,
    }
}

/// Board poses (board to RGB camera) for a calibration session of `count` views, as a careful
/// person captures them: the board's centre over a 3x3 grid out to the edges of the thermal field of
/// view, at 0.9 to 2.2 m (squares of 6-17 thermal pixels), tilted 10-35° about varying axes, rolled up to ±20°, and every corner at least a square
/// inside both images. Deterministic for a `seed`.
pub fn board_poses(rig: &Calibration, board: &Board, count: usize, seed: u64) -> Vec<Pose> {
    let mut rng = SmallRng::seed_from_u64(seed);
    let thermal_from_rgb = Pose::from_matrix(&rig.thermal_from_rgb.rotation, rig.thermal_from_rgb.translation);
    let centre =
        Vector3::new((board.cols - 1) as f64 * board.square / 2.0, (board.rows - 1) as f64 * board.square / 2.0, 0.0);
    let (tw, th) = (rig.thermal.size.0 as f64, rig.thermal.size.1 as f64);
    let mut poses = Vec::with_capacity(count);
    let (mut attempts, mut attempts_here) = (0, 0);
    while poses.len() < count && attempts < 100_000 {
        attempts += 1;
        attempts_here += 1;
        let k = poses.len();
        // Cycle the 3x3 grid of positions, with a little jitter; a position where the board does
        // not fit both views (a rig whose RGB sees less than its thermal) moves towards the centre.
        let (gx, gy) = ((k % 3) as f64, ((k / 3) % 3) as f64);
        let inwards = 1.0 - 0.9 * (attempts_here as f64 / 400.0).min(1.0);
        let u = tw * (0.5 + (-0.38 + 0.38 * gx) * inwards) + rng.random_range(-0.05..0.05) * tw * inwards;
        let v = th * (0.5 + (-0.38 + 0.38 * gy) * inwards) + rng.random_range(-0.05..0.05) * th * inwards;
        let distance = rng.random_range(0.9..2.2);
        let tilt = rng.random_range(10f64..35.0).to_radians();
        let tilt_axis = rng.random_range(0.0..std::f64::consts::TAU);
        let roll = rng.random_range(-20f64..20.0).to_radians();
        let Some(ray) = rig.thermal.unproject(u, v, crate::align::camera::Criteria::CONVERGED) else {
            continue;
        };
        let direction = thermal_from_rgb.rotation.inverse() * Vector3::new(ray.x, ray.y, 1.0).normalize();
        let tilt_rotation = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0)),
            tilt,
        );
        let rotation = tilt_rotation * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
        let translation = direction * distance - rotation * centre;
        let pose = Pose { rotation, translation };
        if fits(rig, &thermal_from_rgb, board, &pose) {
            poses.push(pose);
            attempts_here = 0;
        }
    }
    poses
}

/// Whether every corner of the board, and a square's margin around them, is inside both images.
fn fits(rig: &Calibration, thermal_from_rgb: &Pose, board: &Board, pose: &Pose) -> bool {
    let s = board.square;
    let outline: Vec<Vector3<f64>> = (-1..=board.cols as i64)
        .flat_map(|i| (-1..=board.rows as i64).map(move |j| Vector3::new(i as f64 * s, j as f64 * s, 0.0)))
        .collect();
    let inside = |camera: &Camera, p: &Vector3<f64>| {
        camera.project(p).is_some_and(|q| {
            q.x >= 2.0 && q.y >= 2.0 && q.x <= camera.size.0 as f64 - 3.0 && q.y <= camera.size.1 as f64 - 3.0
        })
    };
    outline.iter().all(|b| {
        let p = pose.apply(b);
        inside(&rig.rgb, &p) && inside(&rig.thermal, &thermal_from_rgb.apply(&p))
    })
}

/// The exact image positions of the board's inner corners (row-major), `None` where one does
/// not project.
pub fn true_corners(camera: &Camera, board: &Board, camera_from_board: &Pose) -> Option<Vec<[f64; 2]>> {
    board.object_points().iter().map(|p| camera.project(&camera_from_board.apply(p)).map(|q| [q.x, q.y])).collect()
}

/// Renders one grey image of the board: each pixel the mean of 3x3 samples of the exact scene
/// through the camera's distortion, then blurred, vignetted, noised (seeded) but not quantised.
pub fn render(rays: &RayTable, board: &Board, camera_from_board: &Pose, look: &Look, seed: u64) -> Plane<f32> {
    let (w, h) = rays.size();
    let normal = camera_from_board.rotation * Vector3::z();
    let plane_offset = normal.dot(&camera_from_board.translation);
    let board_from_camera = camera_from_board.inverse();
    let (bw, bh) = ((board.cols + 1) as f64 * board.square, (board.rows + 1) as f64 * board.square);
    let margin = 0.6 * board.square;
    let level = |x: f64, y: f64| -> f64 {
        let sample = ray_at(rays, x, y).and_then(|[rx, ry]| {
            let d = Vector3::new(rx, ry, 1.0);
            let along = normal.dot(&d);
            let s = plane_offset / along;
            (along.abs() > 1e-12 && s > 0.0).then(|| board_from_camera.apply(&(d * s)))
        });
        let Some(b) = sample else {
            return look.surround;
        };
        match board.is_bright(b.x, b.y) {
            Some(true) => {
                // Contrast changes linearly across the board (uneven reflection / light).
                let across = ((b.x + board.square) / bw - 0.5) + 0.5 * ((b.y + board.square) / bh - 0.5);
                look.dark + (look.bright - look.dark) * (1.0 + look.contrast_gradient * across)
            }
            Some(false) => look.dark,
            None => {
                let inside_x = b.x >= -board.square - margin && b.x <= bw - board.square + margin;
                let inside_y = b.y >= -board.square - margin && b.y <= bh - board.square + margin;
                if inside_x && inside_y { look.dark } else { look.surround }
            }
        }
    };
    let offsets = [-1.0 / 3.0, 0.0, 1.0 / 3.0];
    let mut pixels = vec![0f32; w as usize * h as usize];
    pixels.par_chunks_mut(w.max(1) as usize).enumerate().for_each(|(v, row)| {
        for (u, out) in row.iter_mut().enumerate() {
            let mut sum = 0.0;
            for dy in offsets {
                for dx in offsets {
                    sum += level(u as f64 + dx, v as f64 + dy);
                }
            }
            *out = (sum / 9.0) as f32;
        }
    });
    let plane = Plane::from_pixels(w, h, pixels).unwrap_or_else(|| Plane::filled(w, h, 0.0));
    let mut blurred = if look.blur_sigma > 0.05 { gaussian_blur(&plane, look.blur_sigma as f32) } else { plane };
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let corner_r2 = cx * cx + cy * cy;
    let mut rng = SmallRng::seed_from_u64(seed);
    for (i, p) in blurred.pixels_mut().iter_mut().enumerate() {
        let (u, v) = ((i % w as usize) as f64, (i / w as usize) as f64);
        let r2 = ((u - cx).powi(2) + (v - cy).powi(2)) / corner_r2.max(1.0);
        let noise = look.noise_sigma * standard_normal(&mut rng);
        *p = (*p as f64 * (1.0 - look.vignetting * r2) + noise) as f32;
    }
    blurred
}

/// A standard normal sample (Box-Muller).
fn standard_normal(rng: &mut SmallRng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The ray through a sub-pixel position, bilinear between the four pixels around it (the
/// distortion is smooth: the interpolation error is far below a thousandth of a pixel).
fn ray_at(rays: &RayTable, x: f64, y: f64) -> Option<[f64; 2]> {
    let (w, h) = rays.size();
    let x = x.clamp(0.0, w as f64 - 1.0);
    let y = y.clamp(0.0, h as f64 - 1.0);
    let (x0, y0) = (x.floor().min(w as f64 - 2.0).max(0.0), y.floor().min(h as f64 - 2.0).max(0.0));
    let (fx, fy) = (x - x0, y - y0);
    let (u, v) = (x0 as u32, y0 as u32);
    let (a, b, c, d) = (rays.ray(u, v)?, rays.ray(u + 1, v)?, rays.ray(u, v + 1)?, rays.ray(u + 1, v + 1)?);
    let lerp = |i: usize| (a[i] * (1.0 - fx) + b[i] * fx) * (1.0 - fy) + (c[i] * (1.0 - fx) + d[i] * fx) * fy;
    Some([lerp(0), lerp(1)])
}

/// Rounds a rendered plane to 8 bits.
pub fn to_gray8(plane: &Plane<f32>) -> Gray8 {
    let pixels = plane.pixels().iter().map(|&v| v.round().clamp(0.0, 255.0) as u8).collect();
    Plane::from_pixels(plane.width(), plane.height(), pixels).unwrap_or_else(|| Plane::filled(1, 1, 0))
}

/// Maps a rendered 8-bit-scale plane to raw 16-bit counts (a Boson-like `7000 + 40 x level`).
pub fn to_gray16(plane: &Plane<f32>) -> Gray16 {
    let pixels =
        plane.pixels().iter().map(|&v| (7000.0 + 40.0 * v as f64).round().clamp(0.0, 65535.0) as u16).collect();
    Plane::from_pixels(plane.width(), plane.height(), pixels).unwrap_or_else(|| Plane::filled(1, 1, 0))
}

/// Grey to RGB with a faint warm tint (so the RGB really is colour).
pub fn to_rgb8(plane: &Plane<f32>) -> Rgb8 {
    let pixels = plane
        .pixels()
        .iter()
        .map(|&v| {
            let g = v as f64;
            [
                (g * 1.02).round().clamp(0.0, 255.0) as u8,
                g.round().clamp(0.0, 255.0) as u8,
                (g * 0.95).round().clamp(0.0, 255.0) as u8,
            ]
        })
        .collect();
    Plane::from_pixels(plane.width(), plane.height(), pixels).unwrap_or_else(|| Plane::filled(1, 1, [0; 3]))
}

/// What to render.
#[derive(Clone, Debug)]
pub struct CaptureSet {
    /// The rig.
    pub rig: Calibration,
    /// The board.
    pub board: Board,
    /// Board to RGB camera, per view.
    pub poses: Vec<Pose>,
    /// The RGB look.
    pub rgb_look: Look,
    /// The thermal look; each view's contrast is scaled by `thermal_contrast[view]`.
    pub thermal_look: Look,
    /// Per-view factor on the thermal contrast (low and varying).
    pub thermal_contrast: Vec<f64>,
    /// Write the thermal as raw 16-bit counts instead of 8-bit.
    pub thermal_16bit: bool,
}

impl CaptureSet {
    /// A session of `count` views of `board` on [`calibration_rig`] with the hard thermal look,
    /// each view's contrast 0.7-1.3 times the look's.
    pub fn session(board: Board, count: usize, seed: u64) -> Self {
        Self::session_for(calibration_rig(), board, count, seed)
    }

    /// [`CaptureSet::session`] with another rig (e.g. `synth-rig`'s, so that its captures
    /// calibrate the demo dataset).
    pub fn session_for(rig: Calibration, board: Board, count: usize, seed: u64) -> Self {
        let poses = board_poses(&rig, &board, count, seed);
        let mut rng = SmallRng::seed_from_u64(seed ^ 0x5eed);
        let thermal_contrast = (0..poses.len()).map(|_| rng.random_range(0.7..1.3)).collect();
        Self {
            rig,
            board,
            poses,
            rgb_look: Look::RGB,
            thermal_look: Look::THERMAL_HARD,
            thermal_contrast,
            thermal_16bit: false,
        }
    }

    /// Board to thermal camera for view `k`.
    pub fn thermal_pose(&self, k: usize) -> Pose {
        let e = &self.rig.thermal_from_rgb;
        Pose::from_matrix(&e.rotation, e.translation).after(&self.poses[k])
    }

    /// The thermal look of view `k`.
    pub fn thermal_look_of(&self, k: usize) -> Look {
        let mut look = self.thermal_look;
        let factor = self.thermal_contrast.get(k).copied().unwrap_or(1.0);
        look.bright = look.dark + (look.bright - look.dark) * factor;
        look
    }

    /// Renders every view: RGB and thermal planes (8-bit scale, not quantised).
    pub fn render_all(&self) -> Vec<(Plane<f32>, Plane<f32>)> {
        let (rgb_rays, thermal_rays) = (RayTable::new(&self.rig.rgb), RayTable::new(&self.rig.thermal));
        (0..self.poses.len())
            .map(|k| {
                let rgb = render(&rgb_rays, &self.board, &self.poses[k], &self.rgb_look, 2 * k as u64 + 1);
                let thermal = render(
                    &thermal_rays,
                    &self.board,
                    &self.thermal_pose(k),
                    &self.thermal_look_of(k),
                    2 * k as u64 + 2,
                );
                (rgb, thermal)
            })
            .collect()
    }

    /// Writes `dir/rgb/view_NN.png` and `dir/thermal/view_NN.png` for every view and
    /// `dir/truth.json` (the true calibration, in the calibration file's format).
    pub fn write(&self, dir: &Path) -> Result<(), RasterError> {
        let io = |path: &Path, source| RasterError::Write { path: path.to_owned(), source };
        for sub in ["rgb", "thermal"] {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        }
        for (k, (rgb, thermal)) in self.render_all().iter().enumerate() {
            let name = format!("view_{k:02}.png");
            raster::save_rgb8(&dir.join("rgb").join(&name), &to_rgb8(rgb))?;
            let thermal_path = dir.join("thermal").join(&name);
            if self.thermal_16bit {
                raster::save_gray16(&thermal_path, &to_gray16(thermal))?;
            } else {
                raster::save_gray8(&thermal_path, &to_gray8(thermal))?;
            }
        }
        let truth = dir.join("truth.json");
        raster::write_file_atomic(&truth, self.rig.to_json().as_bytes()).map_err(|e| io(&truth, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::calibrate::board::BoardSize;

    #[test]
    fn poses_keep_the_whole_board_in_both_images_and_squares_are_6_to_17_thermal_pixels() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let set = CaptureSet::session(board, 18, 7);
        assert_eq!(set.poses.len(), 18);
        for k in 0..18 {
            let t = true_corners(&set.rig.thermal, &board, &set.thermal_pose(k)).unwrap();
            let step = ((t[1][0] - t[0][0]).powi(2) + (t[1][1] - t[0][1]).powi(2)).sqrt();
            assert!((5.8..20.0).contains(&step), "view {k}: {step} px squares");
            assert!(t.iter().all(|p| p[0] > 0.0 && p[1] > 0.0 && p[0] < 319.0 && p[1] < 255.0));
        }
    }

    #[test]
    fn a_rendered_board_is_bright_and_dark_where_the_squares_are() {
        let board = Board::new(BoardSize { cols: 9, rows: 6 }, 0.05).unwrap();
        let mut set = CaptureSet::session(board, 1, 3);
        set.thermal_look.noise_sigma = 0.0;
        set.thermal_look.vignetting = 0.0;
        let (_, thermal) = &set.render_all()[0];
        let corners = true_corners(&set.rig.thermal, &board, &set.thermal_pose(0)).unwrap();
        // The centre of square (0, 0) (between corners (0,0), (1,0), (0,1), (1,1)) is bright.
        let [a, b, c, d] = [corners[0], corners[1], corners[9], corners[10]];
        let (x, y) = ((a[0] + b[0] + c[0] + d[0]) / 4.0, (a[1] + b[1] + c[1] + d[1]) / 4.0);
        let bright = thermal.get(x.round() as i64, y.round() as i64).unwrap();
        // Its neighbour (1, 0) is dark.
        let e = corners[2];
        let f = corners[11];
        let (x2, y2) = ((b[0] + e[0] + d[0] + f[0]) / 4.0, (b[1] + e[1] + d[1] + f[1]) / 4.0);
        let dark = thermal.get(x2.round() as i64, y2.round() as i64).unwrap();
        assert!(bright > dark + 8.0, "bright {bright} dark {dark}");
    }
}
