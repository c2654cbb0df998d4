//! Per-pixel registration of thermal into the RGB frame with depth, the paper's eq. 1-2: every RGB
//! pixel with a depth goes to 3-D through the RGB camera (`P = Z · ray(u, v)`), into the thermal
//! camera (`P_t = R P + t`) and onto its image; the thermal value there (bilinear) is the
//! registered value. Where the thermal camera cannot see the point the result is a hole (0):
//! no depth, behind the thermal camera, outside its model's domain or its image, or hidden behind a
//! nearer surface (a z-buffer in the thermal frame).
//!
//! The work is split so that a fixed rig pays once for what it can: the rays of the RGB pixels
//! ([`RayTable`], per calibration), the map of a frame ([`RegistrationMap`], per depth image), and
//! applying the map to the 8-bit and the raw 16-bit thermal (a gather each). Every step is
//! parallel over rows and deterministic (the z-buffer takes a minimum, which no thread order
//! changes).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use nalgebra::Vector3;
use rayon::prelude::*;

use crate::align::calib::Calibration;
use crate::align::camera::{Camera, Criteria};
use crate::base::raster::{self, Gray8, Gray16, Plane, RasterError};

/// What became of one RGB pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Fate {
    /// The thermal camera sees it: it has a value.
    Visible,
    /// The depth image has no depth there (0).
    NoDepth,
    /// Its ray does not unproject (outside the RGB model's domain).
    NoRay,
    /// The point is behind the thermal camera.
    Behind,
    /// It projects outside the thermal model's domain or the thermal image.
    Outside,
    /// A nearer surface hides it from the thermal camera.
    Occluded,
}

impl Fate {
    /// Every fate, in report order.
    pub const ALL: [Fate; 6] = [Fate::Visible, Fate::NoDepth, Fate::NoRay, Fate::Behind, Fate::Outside, Fate::Occluded];

    /// Lower-case name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Fate::Visible => "visible",
            Fate::NoDepth => "no depth",
            Fate::NoRay => "no ray",
            Fate::Behind => "behind the thermal camera",
            Fate::Outside => "outside the thermal image",
            Fate::Occluded => "occluded",
        }
    }
}

/// How occlusion is judged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegisterOptions {
    /// A point counts as the visible surface when it is at most this much farther from the thermal
    /// camera than the nearest point landing on the same thermal pixel, in metres...
    pub tolerance_m: f64,
    /// ... or this fraction of its distance, or twice its own surface's distance change per thermal
    /// pixel (a floor seen at a grazing angle), whichever is largest.
    pub tolerance_rel: f64,
    /// A margin of mixed pixels, in thermal pixels, around every occluder (0: none). A near
    /// surface then hides what lies within this much of its edge as well, because such thermal
    /// pixels mix both surfaces' radiance; the plain z-buffer of eq. 1-2 (0) matches the geometric
    /// occlusion exactly (docs/CALIBRATION.md).
    pub edge_margin_px: f32,
}

impl Default for RegisterOptions {
    /// 2 cm or 3 % of the distance. One thermal pixel of a 320-px, 92° fisheye spans about 0.5 % of
    /// the distance; a surface at 60° to the ray changes depth by 1.7 times that across it; stereo
    /// depth noise is about 1 % at 2 m. Real occluders stand tens of centimetres before what they
    /// hide, so 3 % does not merge them.
    fn default() -> Self {
        Self { tolerance_m: 0.02, tolerance_rel: 0.03, edge_margin_px: 0.0 }
    }
}

/// Inputs that do not fit together.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// A size does not match what the calibration or the other images say.
    #[error("{what} is {found_w}x{found_h}, but {expected_what} is {expected_w}x{expected_h}")]
    Size {
        /// The image (a file name where known).
        what: String,
        /// Its width.
        found_w: u32,
        /// Its height.
        found_h: u32,
        /// What it must match (e.g. `the calibration's rgb.size`).
        expected_what: String,
        /// The width it must have.
        expected_w: u32,
        /// The height it must have.
        expected_h: u32,
    },
    /// The depth image has no depth anywhere.
    #[error("{what} has no depth anywhere (every pixel is 0)")]
    NoDepth {
        /// The depth image.
        what: String,
    },
    /// The calibration maps the frame onto nothing, or everything onto one point: the image would
    /// be all holes or one value everywhere, so nothing is written.
    #[error("registering with {what} {reason}; check the calibration's values")]
    Collapsed {
        /// The depth image.
        what: String,
        /// What happened.
        reason: String,
    },
    /// An input the frame needs does not exist.
    #[error("{what} has no file for this frame")]
    Missing {
        /// The frame and the folder that lacks it.
        what: String,
    },
    /// A file could not be read or written.
    #[error(transparent)]
    Raster(#[from] RasterError),
}

/// The ray (a point on the z = 1 plane) of every pixel of a camera, NaN where none.
#[derive(Clone, Debug)]
pub struct RayTable {
    size: (u32, u32),
    rays: Vec<[f64; 2]>,
}

impl RayTable {
    /// Unprojects every pixel of `camera` (converged criteria), in parallel.
    pub fn new(camera: &Camera) -> Self {
        let (w, h) = camera.size;
        let mut rays = vec![[f64::NAN; 2]; w as usize * h as usize];
        rays.par_chunks_mut(w.max(1) as usize).enumerate().for_each(|(v, row)| {
            for (u, ray) in row.iter_mut().enumerate() {
                if let Some(r) = camera.unproject(u as f64, v as f64, Criteria::CONVERGED) {
                    *ray = [r.x, r.y];
                }
            }
        });
        Self { size: (w, h), rays }
    }

    /// Width and height.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The ray of pixel `(u, v)`: its point on the z = 1 plane, `None` outside the image or where
    /// the camera has none.
    pub fn ray(&self, u: u32, v: u32) -> Option<[f64; 2]> {
        if u >= self.size.0 || v >= self.size.1 {
            return None;
        }
        let r = self.rays[v as usize * self.size.0 as usize + u as usize];
        r[0].is_finite().then_some(r)
    }
}

/// Where every RGB pixel of one frame looks in the thermal image, and what became of it.
#[derive(Clone, Debug, PartialEq)]
pub struct RegistrationMap {
    rgb_size: (u32, u32),
    thermal_size: (u32, u32),
    fate: Vec<Fate>,
    /// The bilinear taps of every pixel, precomputed so that applying the map is a plain gather;
    /// they also hold each pixel's thermal position (13 bytes a pixel in all: a 100-Mpx frame's map
    /// is 1.3 GB).
    taps: Vec<Tap>,
}

/// Where one registered pixel reads the thermal image: the index of its top-left tap and the
/// weights toward the right and lower taps (the top-left tap is at most the last column and row
/// but one, so the steps to the others depend only on the thermal image's size).
/// `offset == u32::MAX`: a hole.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tap {
    offset: u32,
    a: f32,
    b: f32,
}

const HOLE: Tap = Tap { offset: u32::MAX, a: 0.0, b: 0.0 };

fn tap(q: [f32; 2], w: u32, h: u32) -> Tap {
    let (x0, y0) = ((q[0].floor() as u32).min(w.saturating_sub(2)), (q[1].floor() as u32).min(h.saturating_sub(2)));
    Tap { offset: y0 * w + x0, a: (q[0] - x0 as f32).clamp(0.0, 1.0), b: (q[1] - y0 as f32).clamp(0.0, 1.0) }
}

/// Where the RGB pixels' rays come from: a table made once for many frames, or the camera itself
/// (one frame: no table of 16 bytes a pixel).
#[derive(Clone, Copy, Debug)]
pub enum Rays<'a> {
    /// A table of the RGB camera's rays.
    Table(&'a RayTable),
    /// Unprojected pixel by pixel from the RGB camera.
    Camera(&'a Camera),
}

impl Rays<'_> {
    fn at(&self, u: u32, v: u32) -> Option<[f64; 2]> {
        match self {
            Rays::Table(t) => t.ray(u, v),
            Rays::Camera(c) => c.unproject(u as f64, v as f64, Criteria::CONVERGED).map(|r| [r.x, r.y]),
        }
    }
}

pub(crate) fn check_size(
    what: &str,
    found: (u32, u32),
    expected_what: &str,
    expected: (u32, u32),
) -> Result<(), RegisterError> {
    if found == expected {
        return Ok(());
    }
    Err(RegisterError::Size {
        what: what.to_owned(),
        found_w: found.0,
        found_h: found.1,
        expected_what: expected_what.to_owned(),
        expected_w: expected.0,
        expected_h: expected.1,
    })
}

impl RegistrationMap {
    /// [`RegistrationMap::build`] with the RGB camera's ray table made here: for a one-off
    /// calibration (a verifier's corrected one, a test); runs that reuse a calibration keep theirs.
    pub fn for_calibration(
        calib: &Calibration,
        depth: &Gray16,
        depth_name: &str,
        options: &RegisterOptions,
    ) -> Result<Self, RegisterError> {
        Self::build_with(calib, Rays::Camera(&calib.rgb), depth, depth_name, options)
    }

    /// The map of a frame from its depth (aligned to RGB, in `calib.depth_scale` units, 0 = none).
    /// `rays` must be the RGB camera's; `depth_name` names the depth image in errors.
    pub fn build(
        calib: &Calibration,
        rays: &RayTable,
        depth: &Gray16,
        depth_name: &str,
        options: &RegisterOptions,
    ) -> Result<Self, RegisterError> {
        check_size("the ray table", rays.size, "the calibration's rgb.size", calib.rgb.size)?;
        Self::build_with(calib, Rays::Table(rays), depth, depth_name, options)
    }

    /// [`Self::build`] with the rays from a table or straight from the RGB camera.
    pub fn build_with(
        calib: &Calibration,
        rays: Rays<'_>,
        depth: &Gray16,
        depth_name: &str,
        options: &RegisterOptions,
    ) -> Result<Self, RegisterError> {
        check_size(depth_name, depth.size(), "the calibration's rgb.size", calib.rgb.size)?;
        if depth.pixels().iter().all(|&d| d == 0) {
            return Err(RegisterError::NoDepth { what: depth_name.to_owned() });
        }
        let (w, _) = calib.rgb.size;
        let thermal = &calib.thermal;
        let (tw, th) = thermal.size;
        let r = calib.thermal_from_rgb.rotation;
        let t = calib.thermal_from_rgb.translation;
        let n = depth.pixels().len();
        // Pass A: each pixel's thermal position and distance.
        let mut xy = vec![[0f32; 2]; n];
        let mut fate = vec![Fate::NoDepth; n];
        let mut z = vec![f32::INFINITY; n];
        let width = w.max(1) as usize;
        xy.par_chunks_mut(width).zip(fate.par_chunks_mut(width)).zip(z.par_chunks_mut(width)).enumerate().for_each(
            |(v, ((xy_row, fate_row), z_row))| {
                for u in 0..xy_row.len() {
                    let i = v * width + u;
                    let d = depth.pixels()[i];
                    if d == 0 {
                        continue;
                    }
                    let Some([x, y]) = rays.at(u as u32, v as u32) else {
                        fate_row[u] = Fate::NoRay;
                        continue;
                    };
                    let depth_m = d as f64 / calib.depth_scale;
                    let p = r * Vector3::new(x * depth_m, y * depth_m, depth_m) + t;
                    if p.z <= 1e-6 {
                        fate_row[u] = Fate::Behind;
                        continue;
                    }
                    match thermal.project(&p) {
                        Some(q) if q.x >= 0.0 && q.y >= 0.0 && q.x <= (tw - 1) as f64 && q.y <= (th - 1) as f64 => {
                            xy_row[u] = [q.x as f32, q.y as f32];
                            // Distance from the thermal camera's centre: what hides what.
                            z_row[u] = p.norm() as f32;
                            fate_row[u] = Fate::Visible;
                        }
                        _ => fate_row[u] = Fate::Outside,
                    }
                }
            },
        );
        collapse_check(&xy, &fate, depth_name)?;
        // Pass B: the nearest distance reaching each thermal pixel: the pixel a point lands in,
        // and with an edge margin the pixels within that margin too. Positive floats order like
        // their bit patterns, so an atomic minimum on the bits is a minimum on the distances, and
        // the result is the same in any thread order.
        let reach = 0.5 + options.edge_margin_px.clamp(0.0, 16.0);
        let zbuf: Vec<AtomicU32> =
            (0..tw as usize * th as usize).map(|_| AtomicU32::new(f32::INFINITY.to_bits())).collect();
        (0..n).into_par_iter().filter(|&i| fate[i] == Fate::Visible).for_each(|i| {
            let [qx, qy] = xy[i];
            let bits = z[i].to_bits();
            for (cx, cy) in cells(qx, qy, reach, tw, th) {
                zbuf[cy * tw as usize + cx].fetch_min(bits, Ordering::Relaxed);
            }
        });
        // Pass C: visible only when no nearer surface lands on the nearest thermal pixel. A surface
        // seen at a grazing angle spans a range of distances within one thermal pixel; its own
        // slope (distance change per thermal pixel, from the RGB neighbour on the same surface,
        // i.e. the smoother side) widens the tolerance by the two pixels a sample's splat covers.
        let h = calib.rgb.size.1 as usize;
        let candidate = |i: usize| fate[i] == Fate::Visible;
        let slope = |i: usize, j: usize| {
            let (a, b) = (xy[i], xy[j]);
            let step = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt().max(0.05);
            (z[i] - z[j]).abs() / step
        };
        let side = |i: usize, neighbours: [Option<usize>; 2]| {
            neighbours.iter().flatten().filter(|&&j| candidate(j)).map(|&j| slope(i, j)).fold(f32::INFINITY, f32::min)
        };
        let fate: Vec<Fate> = (0..n)
            .into_par_iter()
            .map(|i| {
                if !candidate(i) {
                    return fate[i];
                }
                let (u, v) = (i % width, i / width);
                let across = side(i, [(u > 0).then(|| i - 1), (u + 1 < width).then(|| i + 1)]);
                let down = side(i, [(v > 0).then(|| i - width), (v + 1 < h).then(|| i + width)]);
                let own_slope = [across, down].into_iter().filter(|s| s.is_finite()).fold(0.0f32, f32::max);
                let q = xy[i];
                let (cx, cy) =
                    ((q[0].round() as usize).min(tw as usize - 1), (q[1].round() as usize).min(th as usize - 1));
                let nearest = f32::from_bits(zbuf[cy * tw as usize + cx].load(Ordering::Relaxed)) as f64;
                let dist = z[i] as f64;
                let tolerance = options.tolerance_m.max(options.tolerance_rel * dist).max(2.0 * own_slope as f64);
                if dist > nearest + tolerance { Fate::Occluded } else { Fate::Visible }
            })
            .collect();
        drop((z, zbuf));
        let taps = fate
            .par_iter()
            .zip(xy.par_iter())
            .map(|(&f, &q)| if f == Fate::Visible { tap(q, tw, th) } else { HOLE })
            .collect();
        Ok(Self { rgb_size: calib.rgb.size, thermal_size: thermal.size, fate, taps })
    }

    /// RGB and thermal image sizes.
    pub fn sizes(&self) -> ((u32, u32), (u32, u32)) {
        (self.rgb_size, self.thermal_size)
    }

    /// What became of each RGB pixel.
    pub fn fates(&self) -> &[Fate] {
        &self.fate
    }

    /// The thermal coordinates of pixel `i` (row-major), where it is visible.
    pub fn thermal_xy(&self, i: usize) -> Option<[f32; 2]> {
        if self.fate.get(i) != Some(&Fate::Visible) {
            return None;
        }
        let t = self.taps.get(i)?;
        let w = self.thermal_size.0.max(1);
        Some([(t.offset % w) as f32 + t.a, (t.offset / w) as f32 + t.b])
    }

    /// How many pixels met each fate.
    pub fn counts(&self) -> Vec<(Fate, usize)> {
        Fate::ALL.iter().map(|&f| (f, self.fate.iter().filter(|&&x| x == f).count())).collect()
    }

    /// 255 where the registered thermal is a hole, 0 where it has a value.
    pub fn hole_mask(&self) -> Gray8 {
        let px = self.fate.iter().map(|&f| if f == Fate::Visible { 0 } else { 255 }).collect();
        Plane::from_pixels(self.rgb_size.0, self.rgb_size.1, px).unwrap_or_else(|| Plane::filled(0, 0, 0))
    }

    fn apply<T: Copy + Send + Sync + Default + Into<f32>>(
        &self,
        thermal: &Plane<T>,
        thermal_name: &str,
        value: impl Fn(f32) -> T + Sync,
    ) -> Result<Plane<T>, RegisterError> {
        check_size(thermal_name, thermal.size(), "the calibration's thermal.size", self.thermal_size)?;
        let src = thermal.pixels();
        let (tw, th) = self.thermal_size;
        let (r, d) = (usize::from(tw > 1), if th > 1 { tw as usize } else { 0 });
        let mut px = vec![T::default(); self.taps.len()];
        let width = self.rgb_size.0.max(1) as usize;
        px.par_chunks_mut(width).zip(self.taps.par_chunks(width)).for_each(|(out, taps)| {
            for (o, t) in out.iter_mut().zip(taps) {
                if t.offset == u32::MAX {
                    continue;
                }
                let i = t.offset as usize;
                let at = |j: usize| -> f32 { src[j].into() };
                let top = at(i) + t.a * (at(i + r) - at(i));
                let bottom = at(i + d) + t.a * (at(i + d + r) - at(i + d));
                *o = value(top + t.b * (bottom - top));
            }
        });
        Ok(Plane::from_pixels(self.rgb_size.0, self.rgb_size.1, px)
            .unwrap_or_else(|| Plane::filled(0, 0, T::default())))
    }

    /// The 8-bit thermal registered into the RGB frame (bilinear; holes 0, values at least 1).
    pub fn apply_u8(&self, thermal: &Gray8, thermal_name: &str) -> Result<Gray8, RegisterError> {
        self.apply(thermal, thermal_name, |v| v.round_ties_even().clamp(1.0, 255.0) as u8)
    }

    /// The raw 16-bit thermal registered into the RGB frame, interpolated from the counts themselves
    /// (never through 8 bits; holes 0, values at least 1).
    pub fn apply_u16(&self, thermal: &Gray16, thermal_name: &str) -> Result<Gray16, RegisterError> {
        self.apply(thermal, thermal_name, |v| v.round_ties_even().clamp(1.0, 65535.0) as u16)
    }
}

/// Refuses a map where no pixel with depth lands in the thermal image, or where every one lands
/// within a single thermal pixel (an overflowing projection puts all on the principal point).
fn collapse_check(xy: &[[f32; 2]], fate: &[Fate], depth_name: &str) -> Result<(), RegisterError> {
    let with_depth = fate.iter().filter(|&&f| f != Fate::NoDepth).count();
    // One pass, no copy of the landed positions: their count, first one and extent.
    let (mut landed, mut first) = (0usize, [0f32; 2]);
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for (_, q) in fate.iter().zip(xy).filter(|(f, _)| **f == Fate::Visible) {
        if landed == 0 {
            first = *q;
        }
        landed += 1;
        for axis in 0..2 {
            lo[axis] = lo[axis].min(q[axis]);
            hi[axis] = hi[axis].max(q[axis]);
        }
    }
    let collapsed = |reason: String| Err(RegisterError::Collapsed { what: depth_name.to_owned(), reason });
    if landed == 0 {
        return collapsed(format!("no pixel of the {with_depth} with depth lands inside the thermal image"));
    }
    if landed >= 16 && hi[0] - lo[0] < 1.0 && hi[1] - lo[1] < 1.0 {
        return collapsed(format!(
            "all {landed} pixels that land do so within one thermal pixel (at {:.1}, {:.1})",
            first[0], first[1]
        ));
    }
    Ok(())
}

/// The (up to four) thermal pixels a bilinear sample at `(x, y)` reads.
/// The thermal pixels whose centres lie within `reach` (Chebyshev) of `(x, y)`: 0.5 is the pixel
/// the point lands in.
fn cells(x: f32, y: f32, reach: f32, w: u32, h: u32) -> impl Iterator<Item = (usize, usize)> {
    let span = |c: f32, n: u32| {
        let lo = (c - reach).ceil().max(0.0) as usize;
        let hi = ((c + reach).floor().max(0.0) as usize).min(n as usize - 1);
        // The nearest pixel always counts (a point exactly between two pixels reaches both).
        let nearest = (c.round().max(0.0) as usize).min(n as usize - 1);
        lo.min(nearest)..=hi.max(nearest)
    };
    let (xs, ys) = (span(x, w), span(y, h));
    ys.flat_map(move |cy| xs.clone().map(move |cx| (cx, cy)))
}

/// The files of one `register` run.
#[derive(Clone, Debug)]
pub struct RegisterFiles {
    /// Colour image (checks its size against the calibration).
    pub rgb: PathBuf,
    /// Depth aligned to RGB, 16-bit.
    pub depth: PathBuf,
    /// Thermal in its own frame, 8-bit or 16-bit.
    pub thermal: PathBuf,
    /// Where the registered thermal goes (same bit depth as `thermal`).
    pub out: PathBuf,
    /// Where the hole mask goes (255 = hole), if wanted.
    pub holes: Option<PathBuf>,
    /// A raw 16-bit thermal to register too, and where it goes.
    pub raw: Option<(PathBuf, PathBuf)>,
}

/// Registers one frame's files: reads and checks everything, computes, and only then writes
/// (each file atomically), so a failure leaves nothing behind. Returns the map (for its counts).
pub fn register_files(
    calib: &Calibration,
    files: &RegisterFiles,
    options: &RegisterOptions,
) -> Result<RegistrationMap, RegisterError> {
    let name = |p: &Path| p.display().to_string();
    let (rw, rh, _) = raster::read_png_header(&files.rgb)?;
    check_size(&name(&files.rgb), (rw, rh), "the calibration's rgb.size", calib.rgb.size)?;
    let depth = raster::read_gray16(&files.depth)?;
    check_size(&name(&files.depth), depth.size(), &name(&files.rgb), (rw, rh))?;
    let (tw, th, thermal_color) = raster::read_png_header(&files.thermal)?;
    let thermal_16 = thermal_color == image::ColorType::L16;
    check_size(&name(&files.thermal), (tw, th), "the calibration's thermal.size", calib.thermal.size)?;
    // The inputs are decoded before the map's buffers are sized by the calibration: a header that
    // declares a size its data do not hold fails here, having allocated nothing for the map.
    enum In {
        Eight(Gray8),
        Sixteen(Gray16),
    }
    let thermal = if thermal_16 {
        In::Sixteen(raster::read_gray16(&files.thermal)?)
    } else {
        In::Eight(raster::read_gray8(&files.thermal)?)
    };
    let raw_in = match &files.raw {
        Some((input, output)) => {
            let img = raster::read_gray16(input)?;
            check_size(&name(input), img.size(), "the calibration's thermal.size", calib.thermal.size)?;
            Some((img, input, output))
        }
        None => None,
    };
    // One frame: rays straight from the camera, no table.
    let map = RegistrationMap::build_with(calib, Rays::Camera(&calib.rgb), &depth, &name(&files.depth), options)?;
    // Everything is computed before anything is written.
    enum Out {
        Eight(Gray8),
        Sixteen(Gray16),
    }
    let main = match &thermal {
        In::Sixteen(img) => Out::Sixteen(map.apply_u16(img, &name(&files.thermal))?),
        In::Eight(img) => Out::Eight(map.apply_u8(img, &name(&files.thermal))?),
    };
    let raw = match &raw_in {
        Some((img, input, output)) => Some((map.apply_u16(img, &name(input))?, *output)),
        None => None,
    };
    match &main {
        Out::Eight(img) => raster::save_gray8(&files.out, img)?,
        Out::Sixteen(img) => raster::save_gray16(&files.out, img)?,
    }
    if let Some((img, output)) = raw {
        raster::save_gray16(output, &img)?;
    }
    if let Some(holes) = &files.holes {
        raster::save_gray8(holes, &map.hole_mask())?;
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::calib::Extrinsics;
    use crate::align::camera::CameraModel;
    use nalgebra::Matrix3;

    fn rig(thermal_model: CameraModel, t: Vector3<f64>) -> Calibration {
        Calibration {
            rgb: Camera::new(80.0, 80.0, 47.5, 31.5, CameraModel::None, (96, 64)),
            thermal: Camera::new(40.0, 40.0, 23.5, 15.5, thermal_model, (48, 32)),
            thermal_from_rgb: Extrinsics { rotation: Matrix3::identity(), translation: t },
            depth_scale: 1000.0,
        }
    }

    #[test]
    fn a_calibration_that_maps_nothing_in_or_everything_onto_one_pixel_is_refused() {
        let depth = Plane::filled(96, 64, 2560u16);
        // Ten kilometres to the side: no pixel lands in the thermal image.
        let far = rig(CameraModel::None, Vector3::new(1e4, 0.0, 0.0));
        let e = RegistrationMap::for_calibration(&far, &depth, "d.png", &RegisterOptions::default()).unwrap_err();
        assert!(e.to_string().contains("no pixel of the 6144 with depth lands inside"), "{e}");
        // A thermal focal length so short every ray lands on the principal point.
        let mut point = rig(CameraModel::None, Vector3::zeros());
        point.thermal = Camera::new(1e-9, 1e-9, 23.5, 15.5, CameraModel::None, (48, 32));
        let e = RegistrationMap::for_calibration(&point, &depth, "d.png", &RegisterOptions::default()).unwrap_err();
        assert!(e.to_string().contains("within one thermal pixel") && e.to_string().contains("d.png"), "{e}");
    }

    #[test]
    fn the_same_camera_at_half_resolution_samples_where_it_should() {
        // Same optical centre (t = 0), thermal at half the focal length: RGB pixel (u, v) looks at
        // thermal ((u - 47.5) / 2 + 23.5, (v - 31.5) / 2 + 15.5) whatever the depth.
        let calib = rig(CameraModel::None, Vector3::zeros());
        // A slanted wall, 0.5 to 1.5 m away.
        let depth = Plane::from_pixels(96, 64, (0..96 * 64).map(|i| 500 + (i % 96) as u16 * 10).collect()).unwrap();
        let map =
            RegistrationMap::build(&calib, &RayTable::new(&calib.rgb), &depth, "d.png", &RegisterOptions::default())
                .unwrap();
        for (u, v) in [(1usize, 1usize), (47, 31), (94, 62), (10, 50)] {
            let q = map.thermal_xy(v * 96 + u).unwrap();
            let want = [(u as f32 - 47.5) / 2.0 + 23.5, (v as f32 - 31.5) / 2.0 + 15.5];
            assert!((q[0] - want[0]).abs() < 1e-4 && (q[1] - want[1]).abs() < 1e-4, "({u}, {v}): {q:?} vs {want:?}");
        }
        // A thermal ramp comes out as the ramp at those places, 8 and 16 bits alike.
        let ramp8 = Plane::from_pixels(48, 32, (0..48 * 32).map(|i| (10 + (i % 48) * 5) as u8).collect()).unwrap();
        let out = map.apply_u8(&ramp8, "t.png").unwrap();
        // RGB (47, 31) looks at thermal x = 23.25: between ramp values 125 and 130.
        assert_eq!(out.get(47, 31), Some((10.0f32 + 23.25 * 5.0).round_ties_even() as u8));
        let ramp16 =
            Plane::from_pixels(48, 32, (0..48 * 32).map(|i| (20000 + (i % 48) * 37) as u16).collect()).unwrap();
        let raw = map.apply_u16(&ramp16, "t16.png").unwrap();
        assert_eq!(raw.get(47, 31), Some(20860), "raw counts interpolated (20000 + 23.25 x 37), not 8-bit");
        // The outermost RGB rows and columns look a quarter pixel past the thermal image's edge.
        let outside = map.counts().into_iter().find(|&(f, _)| f == Fate::Outside).unwrap().1;
        assert_eq!(outside, 2 * 96 + 2 * 64 - 4, "{:?}", map.counts());
    }

    #[test]
    fn occlusion_holes_match_the_geometric_occlusion_and_a_margin_grows_them() {
        let s = crate::align::scene::render((640, 360));
        let iou = |margin: f32| {
            let options = RegisterOptions { edge_margin_px: margin, ..RegisterOptions::default() };
            let map = RegistrationMap::for_calibration(&s.calib, &s.depth, "depth", &options).unwrap();
            let (mut both, mut either) = (0usize, 0usize);
            for (i, fate) in map.fates().iter().enumerate() {
                // Holes the depth decides (no depth, out of view) are the same either way.
                if s.depth.pixels()[i] == 0 {
                    continue;
                }
                let (hole, truth) = (*fate != Fate::Visible, s.truth[i].is_nan());
                both += usize::from(hole && truth);
                either += usize::from(hole || truth);
            }
            both as f64 / either.max(1) as f64
        };
        let (plain, half, margin) = (iou(0.0), iou(0.5), iou(1.0));
        eprintln!(
            "hole IoU against the true occlusion: {plain:.3} (no margin), {half:.3} (0.5 px: the four bilinear taps), {margin:.3} (1 px)"
        );
        assert!(plain > 0.83, "{plain}");
        assert!(half < plain, "{half} vs {plain}");
        assert!(margin < plain, "a margin grows the holes beyond the geometric occlusion: {margin} vs {plain}");
    }

    #[test]
    fn holes_for_no_depth_outside_the_view_and_behind_a_nearer_surface() {
        // The thermal camera 0.2 m to the right; a near box (0.5 m) in front of a far wall (4 m).
        let calib = rig(CameraModel::None, Vector3::new(-0.2, 0.0, 0.0));
        let mut d = vec![4000u16; 96 * 64];
        for v in 20..44 {
            for u in 40..56 {
                d[v * 96 + u] = 500;
            }
        }
        d[0] = 0;
        let depth = Plane::from_pixels(96, 64, d).unwrap();
        let map =
            RegistrationMap::build(&calib, &RayTable::new(&calib.rgb), &depth, "d.png", &RegisterOptions::default())
                .unwrap();
        let fate = |u: usize, v: usize| map.fates()[v * 96 + u];
        assert_eq!(fate(0, 0), Fate::NoDepth);
        assert_eq!(fate(47, 31), Fate::Visible, "the box itself is seen");
        // Seen from 0.2 m to the right, the near box shifts 16 thermal px left and the wall 2 px:
        // the box lands on thermal x 3.75..11.75, where RGB columns 12..28 of the wall land too.
        let row: Vec<Fate> = (0..96).map(|u| fate(u, 31)).collect();
        assert!((14..27).all(|u| row[u] == Fate::Occluded), "{row:?}");
        assert!((30..40).all(|u| row[u] == Fate::Visible), "{row:?}");
        assert!((0..96).any(|u| fate(u, 10) == Fate::Outside), "the wall's left edge is out of the thermal view");
        let mask = map.hole_mask();
        assert_eq!(mask.get(0, 0), Some(255));
        assert_eq!(mask.get(47, 31), Some(0));
        let out = map.apply_u8(&Plane::filled(48, 32, 0u8), "t.png").unwrap();
        assert_eq!(out.get(47, 31), Some(1), "a visible 0 stays distinguishable from a hole");
    }

    #[test]
    fn the_map_is_the_same_on_every_run_and_sizes_are_checked() {
        let calib = rig(CameraModel::Fisheye([0.03, -0.01, 0.0, 0.0]), Vector3::new(0.05, -0.01, 0.002));
        let depth =
            Plane::from_pixels(96, 64, (0..96 * 64).map(|i| 300 + ((i * 7919) % 5000) as u16).collect()).unwrap();
        let rays = RayTable::new(&calib.rgb);
        let a = RegistrationMap::build(&calib, &rays, &depth, "d.png", &RegisterOptions::default()).unwrap();
        for _ in 0..5 {
            assert_eq!(RegistrationMap::build(&calib, &rays, &depth, "d.png", &RegisterOptions::default()).unwrap(), a);
        }
        let small = Plane::filled(48, 64, 1000u16);
        let err = RegistrationMap::build(&calib, &rays, &small, "d.png", &RegisterOptions::default()).unwrap_err();
        assert!(err.to_string().contains("d.png is 48x64, but the calibration's rgb.size is 96x64"), "{err}");
        let zero = Plane::filled(96, 64, 0u16);
        let err = RegistrationMap::build(&calib, &rays, &zero, "d.png", &RegisterOptions::default()).unwrap_err();
        assert!(err.to_string().contains("d.png has no depth anywhere"), "{err}");
        let err = a.apply_u8(&Plane::filled(40, 32, 9u8), "t.png").unwrap_err();
        assert!(err.to_string().contains("t.png is 40x32, but the calibration's thermal.size is 48x32"), "{err}");
    }
}
