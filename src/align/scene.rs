//! A synthetic RGB-thermal rig looking at a scene of known geometry, rendered by ray casting: a
//! back wall, a floor, a box and a sphere that hides part of the box from the thermal camera only,
//! each with a smooth known temperature. It gives the depth a stereo camera would measure, the
//! thermal image the thermal camera would take (fisheye, a few centimetres to the side, slightly
//! rotated), and the exact answer of registration: the temperature of the surface point every RGB
//! pixel sees, or a hole where the thermal camera cannot see that point. Tests, benchmarks and the
//! user guide's picture use it; no real rig with published depth and native thermal exists.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rayon::prelude::*;

use crate::align::calib::{Calibration, Extrinsics};
use crate::align::camera::{Camera, CameraModel, Criteria};
use std::path::Path;

use crate::base::raster::{self, Gray8, Gray16, Plane, RasterError, Rgb8};

/// Depth units per metre of the scene's depth image (PST900's).
pub const DEPTH_SCALE: f64 = 2560.0;

/// Raw counts of temperature `t` (0..255 on the 8-bit scale): raw has detail finer than 8 bits.
pub fn raw_counts(t: f64) -> u16 {
    (20_000.0 + 37.3 * t).round().clamp(1.0, 65_535.0) as u16
}

/// A rendered rig and scene.
pub struct Scene {
    /// The rig's calibration (what registration is given).
    pub calib: Calibration,
    /// The colour image (shading of the same geometry).
    pub rgb: Rgb8,
    /// Depth aligned to RGB (Z along the optical axis, [`DEPTH_SCALE`] units per metre; 0 = none).
    pub depth: Gray16,
    /// The thermal camera's 8-bit image in its own frame.
    pub thermal8: Gray8,
    /// The thermal camera's raw 16-bit image in its own frame.
    pub thermal16: Gray16,
    /// The exact registered temperature per RGB pixel (NaN: a hole the thermal camera cannot see).
    pub truth: Vec<f64>,
    /// RGB pixels within two pixels of a depth discontinuity, where a registration at the thermal
    /// camera's resolution cannot be exact.
    pub edge_band: Vec<bool>,
}

#[derive(Clone, Copy, PartialEq)]
enum Surface {
    Wall,
    Floor,
    Box,
    Sphere,
}

const SPHERE_CENTRE: [f64; 3] = [0.35, 0.05, 1.4];
const SPHERE_RADIUS: f64 = 0.22;
const BOX_MIN: [f64; 3] = [-0.15, -0.3, 2.2];
const BOX_MAX: [f64; 3] = [0.45, 0.5, 2.6];

/// The first surface a ray hits (origin `o`, direction `d`, RGB camera coordinates): its distance
/// along `d` (in units of `|d|`) and which surface.
fn cast(o: Vector3<f64>, d: Vector3<f64>) -> Option<(f64, Surface)> {
    let mut best: Option<(f64, Surface)> = None;
    let mut take = |s: f64, what: Surface| {
        if s > 1e-9 && best.is_none_or(|(b, _)| s < b) {
            best = Some((s, what));
        }
    };
    // Back wall z = 6 (slightly tilted: z = 6 + 0.2 x).
    let (n, k) = (Vector3::new(-0.2, 0.0, 1.0), 6.0);
    if n.dot(&d).abs() > 1e-12 {
        take((k - n.dot(&o)) / n.dot(&d), Surface::Wall);
    }
    // Floor y = 1.1 (y points down), in front of the wall.
    if d.y.abs() > 1e-12 {
        let s = (1.1 - o.y) / d.y;
        let p = o + d * s;
        if p.z < 6.0 + 0.2 * p.x {
            take(s, Surface::Floor);
        }
    }
    // The box (slab method).
    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if o[a] < BOX_MIN[a] || o[a] > BOX_MAX[a] {
                near = f64::INFINITY;
            }
        } else {
            let (s1, s2) = ((BOX_MIN[a] - o[a]) / d[a], (BOX_MAX[a] - o[a]) / d[a]);
            near = near.max(s1.min(s2));
            far = far.min(s1.max(s2));
        }
    }
    if near <= far {
        take(near, Surface::Box);
    }
    // The sphere.
    let c = Vector3::from(SPHERE_CENTRE);
    let oc = o - c;
    let (a, b, cc) = (d.dot(&d), 2.0 * oc.dot(&d), oc.dot(&oc) - SPHERE_RADIUS * SPHERE_RADIUS);
    let disc = b * b - 4.0 * a * cc;
    if disc >= 0.0 {
        take((-b - disc.sqrt()) / (2.0 * a), Surface::Sphere);
    }
    best
}

/// The temperature of a surface point, on the 8-bit scale: smooth, changing by a few levels per
/// thermal pixel (so that a calibration one pixel off shows), objects warmer than the room.
fn temperature(p: Vector3<f64>, what: Surface) -> f64 {
    match what {
        Surface::Wall => 70.0 + 40.0 * (4.0 * p.x).sin() * (3.0 * p.y).cos(),
        Surface::Floor => 55.0 + 25.0 * (3.0 * p.z + 2.0 * p.x).sin(),
        Surface::Box => 150.0 + 30.0 * (12.0 * p.y).sin() + 12.0 * (9.0 * p.x).cos(),
        Surface::Sphere => 215.0 + 25.0 * ((p.y - SPHERE_CENTRE[1]) / SPHERE_RADIUS),
    }
}

/// The rig: RGB `size` with mild barrel distortion, thermal at half the width (fisheye, about 92°
/// across), 5 cm to the side, about 1° rotated about each axis.
pub fn rig(size: (u32, u32)) -> Calibration {
    let (w, h) = (size.0 as f64, size.1 as f64);
    let f = 0.55 * w;
    let rgb = Camera::new(
        f,
        f,
        (w - 1.0) / 2.0 + 0.3,
        (h - 1.0) / 2.0 - 0.2,
        CameraModel::PlumbBob([-0.05, 0.01, 5e-4, -3e-4, 0.0]),
        size,
    );
    let (tw, th) = ((size.0 / 2).max(8), (size.0 * 2 / 5).max(8));
    let ft = tw as f64 / 2.0 / 0.8;
    let thermal = Camera::new(
        ft,
        ft,
        (tw as f64 - 1.0) / 2.0 + 0.4,
        (th as f64 - 1.0) / 2.0 - 0.3,
        CameraModel::Fisheye([0.03, -0.012, 0.004, -0.0007]),
        (tw, th),
    );
    let rotation: Matrix3<f64> = *Rotation3::from_euler_angles(0.012, -0.017, 0.009).matrix();
    Calibration {
        rgb,
        thermal,
        thermal_from_rgb: Extrinsics { rotation, translation: Vector3::new(0.05, -0.01, 0.002) },
        depth_scale: DEPTH_SCALE,
    }
}

/// Renders the scene for the rig of [`rig`] at RGB `size`.
pub fn render(size: (u32, u32)) -> Scene {
    let calib = rig(size);
    let (w, h) = size;
    let n = w as usize * h as usize;
    let r = calib.thermal_from_rgb.rotation;
    let t = calib.thermal_from_rgb.translation;
    let thermal_centre = -(r.transpose() * t);
    // RGB: what each pixel sees.
    let seen: Vec<Option<(Vector3<f64>, Surface)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (u, v) = ((i % w as usize) as f64, (i / w as usize) as f64);
            let ray = calib.rgb.unproject(u, v, Criteria::CONVERGED)?;
            let d = Vector3::new(ray.x, ray.y, 1.0);
            cast(Vector3::zeros(), d).map(|(s, what)| (d * s, what))
        })
        .collect();
    // A patch with no depth (a stereo matcher's failure on a featureless spot).
    let no_depth = |i: usize| {
        let (u, v) = (i % w as usize, i / w as usize);
        u * 10 >= w as usize && u * 10 < w as usize * 2 && v * 10 >= h as usize * 7 && v * 10 < h as usize * 8
    };
    let depth_px: Vec<u16> = (0..n)
        .map(|i| match seen[i] {
            Some((p, _)) if !no_depth(i) => (p.z * DEPTH_SCALE).round().clamp(1.0, 65_535.0) as u16,
            _ => 0,
        })
        .collect();
    let rgb_px: Vec<[u8; 3]> = seen
        .iter()
        .map(|s| match s {
            Some((p, what)) => {
                let shade = (200.0 / (1.0 + 0.15 * p.norm())) as u8;
                match what {
                    Surface::Wall => [shade, shade, shade],
                    Surface::Floor => [shade / 2, shade / 2, shade / 3],
                    Surface::Box => [shade, shade / 3, shade / 4],
                    Surface::Sphere => [shade / 4, shade / 2, shade],
                }
            }
            None => [0, 0, 0],
        })
        .collect();
    // The exact answer: the temperature of the point, where the thermal camera sees it.
    let thermal = &calib.thermal;
    let (tw, th) = thermal.size;
    let truth: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let Some((p, what)) = seen[i] else { return f64::NAN };
            if no_depth(i) {
                return f64::NAN;
            }
            let pt = r * p + t;
            let inside = thermal
                .project(&pt)
                .is_some_and(|q| q.x >= 0.0 && q.y >= 0.0 && q.x <= (tw - 1) as f64 && q.y <= (th - 1) as f64);
            // Visible when the ray from the thermal camera to the point hits nothing before it.
            let to_p = p - thermal_centre;
            let first = cast(thermal_centre, to_p).map_or(f64::INFINITY, |(s, _)| s);
            if inside && first > 1.0 - 1e-6 { temperature(p, what) } else { f64::NAN }
        })
        .collect();
    // The thermal camera's own images.
    let thermal_t: Vec<f64> = (0..tw as usize * th as usize)
        .into_par_iter()
        .map(|i| {
            let (u, v) = ((i % tw as usize) as f64, (i / tw as usize) as f64);
            let Some(ray) = thermal.unproject(u, v, Criteria::CONVERGED) else { return 0.0 };
            let d = r.transpose() * Vector3::new(ray.x, ray.y, 1.0);
            cast(thermal_centre, d).map_or(0.0, |(s, what)| temperature(thermal_centre + d * s, what))
        })
        .collect();
    let thermal8 = thermal_t.iter().map(|&v| v.round().clamp(1.0, 255.0) as u8).collect();
    let thermal16 = thermal_t.iter().map(|&v| raw_counts(v)).collect();
    // Depth discontinuities: a relative jump of over 5 % to a pixel within two pixels.
    let z = |x: i64, y: i64| {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            return None;
        }
        seen[y as usize * w as usize + x as usize].map(|(p, _)| p.z)
    };
    let edge_band = (0..n)
        .map(|i| {
            let (x, y) = ((i % w as usize) as i64, (i / w as usize) as i64);
            let Some(here) = z(x, y) else { return true };
            (-2..=2).any(|dy| (-2..=2).any(|dx| z(x + dx, y + dy).is_none_or(|o| (o - here).abs() > 0.05 * here)))
        })
        .collect();
    Scene {
        rgb: Plane::from_pixels(w, h, rgb_px).unwrap_or_else(|| Plane::filled(w, h, [0; 3])),
        depth: Plane::from_pixels(w, h, depth_px).unwrap_or_else(|| Plane::filled(w, h, 0)),
        thermal8: Plane::from_pixels(tw, th, thermal8).unwrap_or_else(|| Plane::filled(tw, th, 0)),
        thermal16: Plane::from_pixels(tw, th, thermal16).unwrap_or_else(|| Plane::filled(tw, th, 0)),
        truth,
        edge_band,
        calib,
    }
}

/// How far a slipped frame's native thermal is moved, in thermal pixels (to the right).
pub const SLIP_PX: u32 = 4;

/// Writes the registration demo: a PST900-layout dataset at `root` whose `train/` split holds
/// `frames` captures of the scene by the rig at RGB `size` (`rgb/`, `depth/`, and the thermal
/// camera's own `thermal_native/` and `thermal_raw_native/`, no registered thermal yet) and the
/// rig's `calibration.json`. The frames in `slipped` have their native thermal moved [`SLIP_PX`]
/// pixels right, as a frame whose thermal was grabbed late: registration puts it off, and the
/// alignment check finds it. `rgbt-label synth-rig` writes it.
pub fn write_rig_dataset(
    root: &Path,
    frames: usize,
    size: (u32, u32),
    slipped: &[usize],
) -> Result<Scene, RasterError> {
    let scene = render(size);
    let split = root.join("train");
    for folder in ["rgb", "depth", "thermal_native", "thermal_raw_native"] {
        let dir = split.join(folder);
        std::fs::create_dir_all(&dir).map_err(|source| RasterError::Io { path: dir.clone(), source })?;
    }
    let (tw, th) = scene.thermal8.size();
    let slip = |img: &[u16]| -> Vec<u16> {
        (0..(tw * th) as usize)
            .map(|i| if i as u32 % tw >= SLIP_PX { img[i - SLIP_PX as usize] } else { img[i] })
            .collect()
    };
    let t8: Vec<u16> = scene.thermal8.pixels().iter().map(|&v| u16::from(v)).collect();
    let slipped8 = Gray8::from_pixels(tw, th, slip(&t8).into_iter().map(|v| v as u8).collect());
    let slipped16 = Gray16::from_pixels(tw, th, slip(scene.thermal16.pixels()));
    let width = frames.saturating_sub(1).to_string().len();
    for n in 0..frames {
        let file = |folder: &str| split.join(folder).join(format!("frame{n:0width$}.png"));
        raster::save_rgb8(&file("rgb"), &scene.rgb)?;
        raster::save_gray16(&file("depth"), &scene.depth)?;
        match (slipped.contains(&n), &slipped8, &slipped16) {
            (true, Some(t8), Some(t16)) => {
                raster::save_gray8(&file("thermal_native"), t8)?;
                raster::save_gray16(&file("thermal_raw_native"), t16)?;
            }
            _ => {
                raster::save_gray8(&file("thermal_native"), &scene.thermal8)?;
                raster::save_gray16(&file("thermal_raw_native"), &scene.thermal16)?;
            }
        }
    }
    let calib = root.join(super::batch::DATASET_CALIBRATION_FILE);
    raster::write_file_atomic(&calib, scene.calib.to_json().as_bytes())
        .map_err(|source| RasterError::Io { path: calib.clone(), source })?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::register::{RayTable, RegisterOptions, RegistrationMap};

    /// Mean absolute error of a registration against the truth, over pixels both call visible and
    /// away from depth edges; and how many pixels disagree about being a hole, away from edges.
    fn score(scene: &Scene, calib: &Calibration) -> (f64, usize, usize) {
        let map = RegistrationMap::build(
            calib,
            &RayTable::new(&calib.rgb),
            &scene.depth,
            "depth",
            &RegisterOptions::default(),
        )
        .unwrap();
        let out = map.apply_u8(&scene.thermal8, "thermal").unwrap();
        let (mut sum, mut count, mut disagree) = (0.0, 0usize, 0usize);
        for (i, &truth) in scene.truth.iter().enumerate() {
            if scene.edge_band[i] {
                continue;
            }
            let got = out.pixels()[i];
            match (truth.is_nan(), got == 0) {
                (false, false) => {
                    sum += (got as f64 - truth).abs();
                    count += 1;
                }
                (true, true) => {}
                _ => disagree += 1,
            }
        }
        (sum / count.max(1) as f64, count, disagree)
    }

    #[test]
    fn registration_recovers_the_scene_and_a_wrong_calibration_is_clearly_worse() {
        let scene = render((320, 180));
        let holes = scene.truth.iter().filter(|t| t.is_nan()).count();
        assert!(holes > 500, "the scene has holes to find ({holes})");
        let (mae, count, disagree) = score(&scene, &scene.calib);
        assert!(count > 30_000, "{count} pixels compared");
        assert!(mae < 1.0, "MAE {mae:.3} levels");
        assert!(disagree * 200 < count, "{disagree} pixels disagree about holes");
        // The registered raw counts follow the raw image, not 8 bits times 257.
        let map = RegistrationMap::build(
            &scene.calib,
            &RayTable::new(&scene.calib.rgb),
            &scene.depth,
            "depth",
            &RegisterOptions::default(),
        )
        .unwrap();
        let raw = map.apply_u16(&scene.thermal16, "raw").unwrap();
        let i = (0..scene.truth.len()).find(|&i| !scene.truth[i].is_nan() && !scene.edge_band[i]).unwrap();
        let counts = raw.pixels()[i] as f64;
        assert!((counts - (20_000.0 + 37.3 * scene.truth[i])).abs() < 40.0, "{counts} vs {}", scene.truth[i]);
        // One pixel off in the thermal c_x, or the fisheye distortion ignored: clearly worse.
        let mut shifted = scene.calib.clone();
        shifted.thermal.cx += 1.0;
        shifted.thermal = Camera::new(
            shifted.thermal.fx,
            shifted.thermal.fy,
            shifted.thermal.cx,
            shifted.thermal.cy,
            shifted.thermal.model,
            shifted.thermal.size,
        );
        let (mae_shift, _, _) = score(&scene, &shifted);
        let mut pinhole = scene.calib.clone();
        let th = &pinhole.thermal;
        pinhole.thermal = Camera::new(th.fx, th.fy, th.cx, th.cy, CameraModel::Fisheye([0.0; 4]), th.size);
        let (mae_no_distortion, _, _) = score(&scene, &pinhole);
        println!(
            "MAE {mae:.3} levels over {count} px ({disagree} hole disagreements); c_x + 1 px {mae_shift:.3}; fisheye ignored {mae_no_distortion:.3}"
        );
        assert!(mae_shift > 3.0 * mae, "c_x + 1 px: MAE {mae_shift:.3} vs {mae:.3}");
        assert!(mae_no_distortion > 3.0 * mae, "fisheye ignored: MAE {mae_no_distortion:.3} vs {mae:.3}");
    }
}
