//! Synthetic PST900-layout datasets with ground truth, deterministic per seed.
//!
//! Each frame is a dark, textured underground scene lit unevenly by LEDs, with some of the four
//! PST900 artifacts drawn as plausible shapes in their typical colours. The thermal image is
//! derived from a simulated raw signal: the survivor is warm, the extinguisher and drill colder than
//! ambient (the contrast inversion the paper mentions), with a hole strip on the left and speckles of
//! value 0 as registered thermal has. `thermal_raw` holds the 16-bit counts, `depth` the distance at
//! 2560 units per metre.

use std::path::Path;

use rayon::prelude::*;

use crate::base::raster::{self, Plane, RasterError};
use crate::dataset::DEPTH_UNITS_PER_METRE;

/// Options for [`generate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SynthOptions {
    /// Number of frames.
    pub frames: usize,
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Seed: equal seeds give byte-identical datasets.
    pub seed: u64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self { frames: 8, width: 1280, height: 720, seed: 1 }
    }
}

/// SplitMix64: tiny, fast, and good enough for procedural content.
#[derive(Clone, Debug)]
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Smooth value noise in [0, 1] on a lattice of `cell` pixels.
fn value_noise(seed: u64, x: f32, y: f32) -> f32 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let lattice = |ix: i64, iy: i64| {
        let h =
            mix(seed ^ (ix as u64).wrapping_mul(0x9E37_79B9) ^ (iy as u64).wrapping_mul(0x85EB_CA6B).rotate_left(17));
        (h >> 40) as f32 / (1u64 << 24) as f32
    };
    let (ix, iy) = (xi as i64, yi as i64);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let top = lattice(ix, iy) + (lattice(ix + 1, iy) - lattice(ix, iy)) * sx;
    let bottom = lattice(ix, iy + 1) + (lattice(ix + 1, iy + 1) - lattice(ix, iy + 1)) * sx;
    top + (bottom - top) * sy
}

fn fbm(seed: u64, x: f32, y: f32, octaves: u32) -> f32 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 1.0, 0.0);
    for o in 0..octaves {
        sum += amp * value_noise(seed.wrapping_add(o as u64 * 7919), x * freq, y * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Extinguisher,
    Backpack,
    Drill,
    Survivor,
}

impl Kind {
    fn class_id(self) -> u8 {
        match self {
            Kind::Extinguisher => 1,
            Kind::Backpack => 2,
            Kind::Drill => 3,
            Kind::Survivor => 4,
        }
    }
}

/// One artifact placed in a frame. `s` is its scale in pixels.
#[derive(Clone, Copy, Debug)]
struct Object {
    kind: Kind,
    cx: f32,
    cy: f32,
    s: f32,
    depth_m: f32,
    tint: [f32; 3],
    mirrored: bool,
}

fn in_rect(x: f32, y: f32, x0: f32, y0: f32, x1: f32, y1: f32) -> bool {
    x >= x0 && x < x1 && y >= y0 && y < y1
}

fn in_round_rect(x: f32, y: f32, x0: f32, y0: f32, x1: f32, y1: f32, r: f32) -> bool {
    if !in_rect(x, y, x0, y0, x1, y1) {
        return false;
    }
    let qx = (x0 + r - x).max(x - (x1 - r)).max(0.0);
    let qy = (y0 + r - y).max(y - (y1 - r)).max(0.0);
    qx * qx + qy * qy <= r * r
}

fn in_ellipse(x: f32, y: f32, cx: f32, cy: f32, rx: f32, ry: f32) -> bool {
    let (dx, dy) = ((x - cx) / rx, (y - cy) / ry);
    dx * dx + dy * dy <= 1.0
}

impl Object {
    /// Colour (before lighting) and relative thermal signal at `(x, y)`, if the object covers it.
    fn sample(&self, x: f32, y: f32) -> Option<([f32; 3], f32)> {
        let s = self.s;
        let mut u = (x - self.cx) / s;
        let v = (y - self.cy) / s;
        if self.mirrored {
            u = -u;
        }
        match self.kind {
            Kind::Extinguisher => {
                // Upright red cylinder with a black valve and hose.
                let body = in_round_rect(u, v, -0.22, -0.55, 0.22, 1.0, 0.2);
                let valve = in_rect(u, v, -0.08, -0.75, 0.08, -0.55) || in_rect(u, v, -0.08, -0.82, 0.3, -0.72);
                let hose = in_rect(u, v, 0.22, -0.7, 0.3, 0.4);
                if body {
                    // Cylindrical shading: bright highlight left of centre.
                    let shade = 0.55 + 0.45 * (1.0 - ((u + 0.07) / 0.25).powi(2)).max(0.0);
                    let label_band = in_rect(u, v, -0.22, 0.1, 0.22, 0.45);
                    let c = if label_band { [0.85, 0.82, 0.7] } else { self.tint };
                    Some(([c[0] * shade, c[1] * shade, c[2] * shade], -0.55))
                } else if valve || hose {
                    Some(([0.08, 0.08, 0.09], -0.35))
                } else {
                    None
                }
            }
            Kind::Backpack => {
                let bag = in_round_rect(u, v, -0.5, -0.6, 0.5, 0.65, 0.22);
                let pocket = in_round_rect(u, v, -0.32, 0.15, 0.32, 0.55, 0.1);
                let strap = (u - -0.25).abs() < 0.05 || (u - 0.25).abs() < 0.05;
                let handle = in_ellipse(u, v, 0.0, -0.62, 0.18, 0.1) && !in_ellipse(u, v, 0.0, -0.62, 0.11, 0.05);
                if bag {
                    let t = self.tint;
                    let k = if pocket {
                        1.25
                    } else if strap && v < 0.15 {
                        0.6
                    } else {
                        1.0
                    };
                    let shade = 0.75 + 0.25 * (1.0 - u.abs() / 0.5);
                    Some(([t[0] * k * shade, t[1] * k * shade, t[2] * k * shade], 0.05))
                } else if handle {
                    Some(([0.06, 0.06, 0.07], 0.0))
                } else {
                    None
                }
            }
            Kind::Drill => {
                // Orange body with a barrel, a grey chuck, a pistol grip and a black battery.
                let barrel = in_round_rect(u, v, -0.55, -0.3, 0.45, 0.02, 0.12);
                let chuck = in_rect(u, v, 0.45, -0.22, 0.7, -0.06);
                let grip = in_round_rect(u - 0.25 * (v + 0.02), v, -0.2, 0.0, 0.05, 0.5, 0.06);
                let battery = in_round_rect(u, v, -0.32, 0.5, 0.14, 0.68, 0.04);
                if barrel || grip {
                    let shade = 0.7 + 0.3 * (1.0 - ((v + 0.2) / 0.3).abs()).max(0.0);
                    Some(([self.tint[0] * shade, self.tint[1] * shade, self.tint[2] * shade], -0.25))
                } else if chuck {
                    Some(([0.35, 0.35, 0.37], -0.4))
                } else if battery {
                    Some(([0.07, 0.07, 0.07], -0.15))
                } else {
                    None
                }
            }
            Kind::Survivor => {
                // A manikin lying on its side: head, torso, arm, legs.
                let head = in_ellipse(u, v, -1.05, -0.1, 0.22, 0.24);
                let torso = in_round_rect(u, v, -0.85, -0.35, 0.15, 0.3, 0.15);
                let arm = in_round_rect(u, v, -0.7, 0.2, 0.05, 0.4, 0.08);
                let legs =
                    in_round_rect(u, v, 0.1, -0.28, 1.25, -0.02, 0.1) || in_round_rect(u, v, 0.1, 0.02, 1.2, 0.27, 0.1);
                if head {
                    Some(([0.78, 0.6, 0.46], 1.0))
                } else if torso || arm || legs {
                    let shade = 0.8 + 0.2 * value_noise(7, u * 6.0, v * 6.0);
                    Some((
                        [self.tint[0] * shade, self.tint[1] * shade, self.tint[2] * shade],
                        if legs { 0.75 } else { 0.9 },
                    ))
                } else {
                    None
                }
            }
        }
    }
}

fn place_objects(rng: &mut Rng, w: f32, h: f32) -> Vec<Object> {
    let mut kinds = [Kind::Extinguisher, Kind::Backpack, Kind::Drill, Kind::Survivor];
    // Shuffle and keep 1..=4 of them; about one frame in seven shows none, as in PST900.
    for i in (1..kinds.len()).rev() {
        kinds.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
    let count = if rng.unit() < 0.14 { 0 } else { 1 + (rng.next_u64() % 3) as usize };
    let mut objects: Vec<Object> = Vec::new();
    for &kind in kinds.iter().take(count) {
        let depth_m = rng.range(2.0, 7.0);
        let s = h * 0.9 / depth_m
            * match kind {
                Kind::Extinguisher => 0.55,
                Kind::Backpack => 0.5,
                Kind::Drill => 0.35,
                Kind::Survivor => 0.45,
            };
        let tint = match kind {
            Kind::Extinguisher => [0.78, 0.07, 0.06],
            Kind::Backpack => {
                [[0.12, 0.18, 0.42], [0.25, 0.28, 0.12], [0.55, 0.1, 0.12]][(rng.next_u64() % 3) as usize]
            }
            Kind::Drill => [0.95, 0.45, 0.05],
            Kind::Survivor => [0.2, 0.26, 0.45],
        };
        // Try a few positions that keep the object inside and apart from the others.
        let mut best = None;
        for _ in 0..12 {
            let cx = rng.range(0.15 * w, 0.85 * w);
            let cy = rng.range(0.45 * h, 0.85 * h);
            let clear = objects.iter().all(|o| ((o.cx - cx).powi(2) + (o.cy - cy).powi(2)).sqrt() > (o.s + s) * 0.9);
            best = Some((cx, cy));
            if clear {
                break;
            }
        }
        if let Some((cx, cy)) = best {
            objects.push(Object { kind, cx, cy, s, depth_m, tint, mirrored: rng.unit() < 0.5 });
        }
    }
    // Far objects first, so nearer ones occlude them.
    objects.sort_by(|a, b| b.depth_m.total_cmp(&a.depth_m));
    objects
}

/// One generated frame.
pub struct SynthFrame {
    /// Colour.
    pub rgb: raster::Rgb8,
    /// 8-bit AGC thermal, holes 0.
    pub thermal: raster::Gray8,
    /// Raw 16-bit counts, holes 0.
    pub thermal_raw: raster::Gray16,
    /// Depth, 2560 units per metre.
    pub depth: raster::Gray16,
    /// Ground-truth class ids.
    pub labels: raster::Labels,
}

/// Generates frame `index` of the dataset with `seed`.
pub fn synth_frame(width: u32, height: u32, seed: u64, index: usize) -> SynthFrame {
    let mut rng = Rng(mix(seed ^ mix(index as u64 + 1)));
    let (w, h) = (width as f32, height as f32);
    let objects = place_objects(&mut rng, w, h);
    let lights: Vec<(f32, f32, f32)> = (0..1 + (rng.next_u64() % 2) as usize)
        .map(|_| (rng.range(0.1 * w, 0.9 * w), rng.range(0.05 * h, 0.6 * h), rng.range(0.25, 0.5) * w))
        .collect();
    let tex_seed = rng.next_u64();
    let horizon = rng.range(0.35, 0.55) * h;
    let n = (width * height) as usize;
    let mut rgb = vec![[0u8; 3]; n];
    let mut labels = vec![0u8; n];
    let mut signal = vec![0f32; n];
    let mut depth = vec![0u16; n];
    let scale = 720.0 / h;
    rgb.par_chunks_mut(width as usize)
        .zip(labels.par_chunks_mut(width as usize))
        .zip(signal.par_chunks_mut(width as usize))
        .zip(depth.par_chunks_mut(width as usize))
        .enumerate()
        .for_each(|(y, (((rgb_row, label_row), signal_row), depth_row))| {
            let yf = y as f32 + 0.5;
            for x in 0..width as usize {
                let xf = x as f32 + 0.5;
                let light: f32 = 0.18
                    + lights
                        .iter()
                        .map(|&(lx, ly, r)| 0.95 * (-((xf - lx).powi(2) + (yf - ly).powi(2)) / (r * r)).exp())
                        .sum::<f32>();
                let ground = yf > horizon;
                let rock = fbm(tex_seed, xf * scale / 40.0, yf * scale / 40.0, 4);
                let grit = value_noise(tex_seed ^ 0xABCD, xf * scale / 2.5, yf * scale / 2.5);
                let base = if ground { [0.30, 0.27, 0.23] } else { [0.26, 0.25, 0.24] };
                let k = (0.55 + 0.7 * rock + 0.15 * grit) * light.min(1.25);
                let mut color = [base[0] * k, base[1] * k, base[2] * k];
                let ambient = 0.32 * fbm(tex_seed ^ 0x5151, xf * scale / 160.0, yf * scale / 160.0, 2) - 0.16;
                let mut sig = ambient + 0.08 * light + 0.03 * grit;
                let mut dist =
                    if ground { 1.5 + 10.0 * ((h - yf) / (h - horizon)).powf(1.6) } else { 12.0 + 3.0 * rock };
                let mut class = 0;
                for o in &objects {
                    if let Some((c, t)) = o.sample(xf, yf) {
                        color = [c[0] * light.min(1.2), c[1] * light.min(1.2), c[2] * light.min(1.2)];
                        sig = t + 0.05 * grit;
                        dist = o.depth_m;
                        class = o.kind.class_id();
                    }
                }
                rgb_row[x] = color.map(|c| (c * 255.0).clamp(0.0, 255.0) as u8);
                label_row[x] = class;
                signal_row[x] = sig;
                depth_row[x] = (dist * DEPTH_UNITS_PER_METRE).min(65535.0) as u16;
            }
        });
    // Thermal optics are blurrier than the colour camera: a separable box blur of ~3 px at 1280 wide.
    let radius = ((w / 640.0) * 1.5).round().max(1.0) as usize;
    let signal = box_blur(&signal, width as usize, height as usize, radius);
    let mut raw: Vec<u16> = signal
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let noise = (mix(tex_seed ^ i as u64) >> 61) as f32 - 3.5;
            (22000.0 + s * 2400.0 + noise).clamp(1.0, 65535.0) as u16
        })
        .collect();
    // Holes: a strip on the left where the thermal field of view ends, and speckle blobs from
    // parallax and many-to-one projection.
    let strip = (w * 0.014).round() as u32;
    for y in 0..height {
        for x in 0..strip {
            raw[(y * width + x) as usize] = 0;
        }
    }
    let blobs = (w * h / 6000.0) as usize;
    for _ in 0..blobs {
        let bx = rng.range(0.0, w) as i64;
        let by = rng.range(0.0, h) as i64;
        let r = rng.range(0.5, 2.5 * w / 1280.0 + 0.5);
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (bx + dx, by + dy);
                if x >= 0 && y >= 0 && x < width as i64 && y < height as i64 && ((dx * dx + dy * dy) as f32) <= r * r {
                    raw[(y as u32 * width + x as u32) as usize] = 0;
                }
            }
        }
    }
    let raw_plane =
        Plane::from_pixels(width, height, std::mem::take(&mut raw)).unwrap_or_else(|| Plane::filled(width, height, 0));
    // AGC: the camera's 8-bit output is a percentile stretch of the raw counts; holes stay 0.
    let window = crate::render::thermal::percentile_window(&raw_plane, 0.5, 99.5)
        .unwrap_or(crate::render::thermal::Window16 { lo: 0, hi: 65535 });
    let span = (window.hi as f32 - window.lo as f32).max(1.0);
    let thermal: Vec<u8> = raw_plane
        .pixels()
        .iter()
        .map(|&v| {
            if v == 0 {
                0
            } else {
                (1.0 + 254.0 * ((v as f32 - window.lo as f32) / span).clamp(0.0, 1.0)).round() as u8
            }
        })
        .collect();
    SynthFrame {
        rgb: Plane::from_pixels(width, height, rgb).unwrap_or_else(|| Plane::filled(width, height, [0; 3])),
        thermal: Plane::from_pixels(width, height, thermal).unwrap_or_else(|| Plane::filled(width, height, 0)),
        thermal_raw: raw_plane,
        depth: Plane::from_pixels(width, height, depth).unwrap_or_else(|| Plane::filled(width, height, 0)),
        labels: Plane::from_pixels(width, height, labels).unwrap_or_else(|| Plane::filled(width, height, 0)),
    }
}

fn box_blur(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let pass = |src: &[f32], stride_along: usize, stride_across: usize, len: usize, count: usize| {
        let mut out = vec![0f32; src.len()];
        for line in 0..count {
            let at = |i: usize| line * stride_across + i * stride_along;
            let mut sum = 0.0;
            let mut n = 0.0;
            for i in 0..=r.min(len - 1) {
                sum += src[at(i)];
                n += 1.0;
            }
            for i in 0..len {
                out[at(i)] = sum / n;
                if i + r + 1 < len {
                    sum += src[at(i + r + 1)];
                    n += 1.0;
                }
                if i >= r {
                    sum -= src[at(i - r)];
                    n -= 1.0;
                }
            }
        }
        out
    };
    let horizontal = pass(src, 1, w, w, h);
    pass(&horizontal, w, 1, h, w)
}

/// Name of frame `index` in a dataset made with `seed`, in PST900's naming pattern.
pub fn frame_name(seed: u64, index: usize) -> String {
    format!("{:02}_synth{seed}_rect_rgb_frame{index:010}", 90 + index / 1000 % 10)
}

/// Split of frame `index`: every fourth frame is test, the rest train.
pub fn frame_split(index: usize) -> &'static str {
    if index % 4 == 3 { "test" } else { "train" }
}

/// Writes a PST900-layout dataset to `out` (created if needed). Frames are generated in parallel.
pub fn generate(out: &Path, options: &SynthOptions) -> Result<(), RasterError> {
    let SynthOptions { frames, width, height, seed } = *options;
    for split in ["train", "test"] {
        for folder in ["rgb", "thermal", "thermal_raw", "depth", "labels"] {
            let dir = out.join(split).join(folder);
            if (0..frames).any(|i| frame_split(i) == split) {
                std::fs::create_dir_all(&dir).map_err(|source| RasterError::Write { path: dir.clone(), source })?;
            }
        }
    }
    (0..frames).into_par_iter().try_for_each(|i| {
        let f = synth_frame(width, height, seed, i);
        let dir = out.join(frame_split(i));
        let file = format!("{}.png", frame_name(seed, i));
        raster::save_rgb8(&dir.join("rgb").join(&file), &f.rgb)?;
        raster::save_gray8(&dir.join("thermal").join(&file), &f.thermal)?;
        raster::save_gray16(&dir.join("thermal_raw").join(&file), &f.thermal_raw)?;
        raster::save_gray16(&dir.join("depth").join(&file), &f.depth)?;
        raster::save_labels(&dir.join("labels").join(&file), &f.labels)
    })
}

/// The sample dataset shipped in `assets/sample`, looked up next to the binary first, then in the
/// source tree the binary was built from.
pub fn sample_dataset() -> Option<std::path::PathBuf> {
    let beside_exe = std::env::current_exe().ok().and_then(|e| e.parent().map(|d| d.join("assets/sample")));
    let in_source = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample");
    [beside_exe, Some(in_source)].into_iter().flatten().find(|p| p.is_dir())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_deterministic_and_plausible() {
        let a = synth_frame(320, 180, 7, 2);
        let b = synth_frame(320, 180, 7, 2);
        assert_eq!(a.rgb, b.rgb);
        assert_eq!(a.thermal_raw, b.thermal_raw);
        let c = synth_frame(320, 180, 8, 2);
        assert_ne!(a.rgb, c.rgb);
        // Hole strip on the left, both in raw and in 8-bit thermal.
        assert!((0..180).all(|y| a.thermal.pixels()[y * 320] == 0 && a.thermal_raw.pixels()[y * 320] == 0));
        let holes = crate::render::thermal::hole_count(&a.thermal);
        assert!(holes > 180 && holes < 320 * 180 / 10, "{holes}");
        assert!(a.labels.pixels().iter().all(|&v| v <= 4));
    }

    #[test]
    fn survivor_is_warm_and_extinguisher_cold() {
        let (mut warm, mut cold, mut found) = (0.0, 0.0, (0, 0));
        let mut ambient = (0.0, 0);
        for i in 0..24 {
            let f = synth_frame(256, 144, 3, i);
            for (&l, &t) in f.labels.pixels().iter().zip(f.thermal.pixels()) {
                if t == 0 {
                    continue;
                }
                match l {
                    4 => {
                        warm += t as f64;
                        found.0 += 1;
                    }
                    1 => {
                        cold += t as f64;
                        found.1 += 1;
                    }
                    0 => {
                        ambient.0 += t as f64;
                        ambient.1 += 1;
                    }
                    _ => {}
                }
            }
        }
        assert!(found.0 > 0 && found.1 > 0, "24 frames should show both classes");
        let bg = ambient.0 / ambient.1 as f64;
        assert!(warm / found.0 as f64 > bg + 40.0, "survivor warmer than ambient");
        assert!(cold / (found.1 as f64) < bg - 15.0, "extinguisher colder than ambient");
    }
}
