//! Finding the board's inner corners in one image, with the board's own indices.
//!
//! X-corners come from the `chess-corners` crate (ChESS or Radon response, saddle-point subpixel
//! refinement) and the grid from `calib-targets-chessboard` (Delaunay + axis-driven labelling that
//! never labels a corner wrongly but may miss some). A view counts only when the whole board is
//! found: exactly `cols x rows` corners on a `cols x rows` (or, turned a quarter, `rows x cols`)
//! grid. Several detector settings are tried in turn, cheapest first, until one finds the whole
//! board; thermal images are first stretched to their own range (their contrast is often a few grey
//! levels) and small images are upsampled 2x for the ChESS ring.
//!
//! Indices: the grid's labels are first put on the image axes (`i` along the grid direction
//! nearest to image +x), which RGB and thermal of one pair agree on because the rig's cameras are
//! only slightly rotated against each other. A board with `cols + rows` odd then fixes its origin
//! by colour: square `(0, 0)` (between corners `(0,0)`, `(1,0)`, `(0,1)`, `(1,1)`) is the bright
//! aluminium in both modalities (the passive board has no inversion), so a half-turned board is
//! relabelled. On an even-sum board the half turn is invisible; the pair step then checks each
//! pair against the others ([`crate::align::calibrate::solve`]).

use calib_targets_chessboard::{ChessboardDetector, ChessboardParams, DetectorConfig, GrayImageView};
use chess_corners::{ImageRefiner, UpscaleConfig};

use crate::align::calibrate::board::Board;
use crate::align::calibrate::solve::relabel;
use crate::base::raster::{Gray8, Gray16, Plane};

/// How a view's corner indices were fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Orientation {
    /// By the squares' colours (odd `cols + rows`): the labels are the physical corners'.
    Colour,
    /// By the image axes only (even `cols + rows`): a half turn of the board is not seen here.
    Axes,
}

/// The board found in one image.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardCorners {
    /// Image positions (pixels, OpenCV's convention) of the inner corners, in board order
    /// ([`Board::index`]).
    pub points: Vec<[f64; 2]>,
    /// How the indices were fixed.
    pub orientation: Orientation,
    /// Mean grey level of the bright squares minus the dark ones, in the detector's (stretched)
    /// image: how visible the board was.
    pub contrast: f64,
    /// Which detector setting found it (an index into [`CornerFinder::settings`]).
    pub setting: usize,
}

/// Why the board was not found in an image.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NotFound {
    /// No corner grid at all.
    #[error("no chessboard grid found (out of view, blurred, or too little contrast between the squares)")]
    NoGrid,
    /// A part of the board up to the image's edge: the rest is outside the picture.
    #[error(
        "the board is cut by the image edge: {found} of its {want} corners are in the picture (a \
         {seen_cols}x{seen_rows} part reaching the edge); keep the whole board in view"
    )]
    CutByEdge {
        /// Corners in the picture.
        found: usize,
        /// Corners on the board.
        want: usize,
        /// The part's extent along image x.
        seen_cols: u32,
        /// The part's extent along image y.
        seen_rows: u32,
    },
    /// A grid, but not the whole board.
    #[error("found {found} of the board's {want} corners (a {seen_cols}x{seen_rows} part of it)")]
    Partial {
        /// Corners labelled.
        found: usize,
        /// Corners on the board.
        want: usize,
        /// The part's extent along image x.
        seen_cols: u32,
        /// The part's extent along image y.
        seen_rows: u32,
    },
    /// An incomplete grid that spans more than the board: corners beyond its edge (the background,
    /// a second pattern) joined it, so it cannot be told which part is the board.
    #[error(
        "a grid of {found} corners spanning {seen_cols}x{seen_rows} is larger than the {cols}x{rows} board: \
         corners beyond its edge (background texture, another pattern) joined it; check the board size or \
         move the board away from patterned background"
    )]
    Oversized {
        /// Corners labelled.
        found: usize,
        /// The grid's extent along image x.
        seen_cols: u32,
        /// The grid's extent along image y.
        seen_rows: u32,
        /// The board's columns.
        cols: u32,
        /// The board's rows.
        rows: u32,
    },
    /// A complete grid of another size: the board given does not match what is seen.
    #[error("a complete {seen_cols}x{seen_rows} grid is seen, but the board is {cols}x{rows}")]
    WrongSize {
        /// Grid extent along image x.
        seen_cols: u32,
        /// Grid extent along image y.
        seen_rows: u32,
        /// The board's columns.
        cols: u32,
        /// The board's rows.
        rows: u32,
    },
    /// The squares do not alternate bright/dark as a board's do.
    #[error("the squares found do not alternate bright and dark (contrast {contrast:.1} grey levels)")]
    NoContrast {
        /// Bright minus dark, grey levels.
        contrast: f64,
    },
}

/// One way of looking for corners: a pre-smoothing and an X-corner detector setting.
#[derive(Clone, Copy, Debug)]
pub struct Setting {
    /// Gaussian pre-smoothing, pixels (0: none). Noise on a low-contrast LWIR image drowns the
    /// X-corner response; smoothing by about a pixel restores it (measured in docs/PERFORMANCE.md).
    pub smooth: f32,
    /// The `chess-corners` detector.
    pub config: DetectorConfig,
}

/// The detector settings tried in turn.
#[derive(Clone, Debug)]
pub struct CornerFinder {
    /// Settings, in the order they are tried.
    pub settings: Vec<Setting>,
    /// Grid recovery parameters.
    pub grid: ChessboardParams,
}

impl CornerFinder {
    /// The settings for an image of `size`. Thermal-sized images (under 800 px): ChESS at 2x
    /// (squares can be 6 px) on the image smoothed by 1 px, then the Radon detector (relative
    /// threshold: low contrast does not matter) smoothed by 1.2 px. Larger (RGB) images: ChESS
    /// as is, then smoothed, then Radon. Every setting refines with a saddle-point fit.
    pub fn for_size(size: (u32, u32)) -> Self {
        let small = size.0.max(size.1) < 800;
        let upscale = if small { UpscaleConfig::Fixed(2) } else { UpscaleConfig::Disabled };
        let chess = DetectorConfig::chess()
            .with_threshold(15.0)
            .with_upscale(upscale)
            .with_refiner(ImageRefiner::saddle_point());
        let radon = DetectorConfig::radon()
            .with_upscale(upscale)
            .with_threshold(0.12)
            .with_radon(|r| r.response_blur_radius = 2)
            .with_refiner(ImageRefiner::saddle_point());
        let mut grid = ChessboardParams::default();
        // Low-contrast thermal corners are weak; the grid's own geometry checks keep precision.
        grid.min_corner_strength = 0.0;
        let settings = if small {
            vec![Setting { smooth: 1.0, config: chess }, Setting { smooth: 1.2, config: radon }]
        } else {
            vec![
                Setting { smooth: 0.0, config: chess },
                Setting { smooth: 1.0, config: chess },
                Setting { smooth: 1.0, config: radon },
                // Crinkled foil and glare put X-corners inside the squares; a wider blur leaves
                // only the squares' own corners.
                Setting { smooth: 2.5, config: chess },
                Setting { smooth: 2.5, config: radon },
            ]
        };
        Self { settings, grid }
    }

    /// Finds `board` in a capture's values (any range: levels, raw counts, palette positions): on
    /// the image stretched to its 0.5-99.5 % range first, then, where that fails, on the image with
    /// its low frequencies removed ([`local_contrast`]: a hot spot, uneven warmth or lighting). X-corners
    /// do not depend on which squares are bright, so neither polarity needs its own pass; the
    /// pair step settles a thermal camera's polarity for the whole set
    /// ([`crate::align::calibrate::solve::calibrate_pair`]).
    pub fn find_in(&self, values: &Plane<f32>, board: &Board) -> Result<BoardCorners, NotFound> {
        let k = super::large::reduction(values.size());
        if k > 1 {
            // Found on a reduced copy, then refined at full resolution ([`super::large`]).
            let small = super::large::box_reduce(values, k);
            let mut found = CornerFinder::for_size(small.size()).find_in(&small, board)?;
            let (lo, hi) = quantile_range(&small, 0.005, 0.995).unwrap_or((0.0, 255.0));
            let full = super::large::stretch_between(values, lo, hi);
            let seeds: Vec<[f64; 2]> = found.points.iter().map(|&p| super::large::to_full(p, k)).collect();
            found.points = super::large::refine_at_full(&full, &seeds, k);
            return Ok(found);
        }
        let plain = stretch_plane(values, 0.005, 0.995);
        let mut best = match self.find(&plain, board) {
            Ok(found) => return Ok(found),
            // Every setting saw a part reaching the image's edge: the next line of corners lies
            // outside the picture, and removing the low frequencies will not bring it in.
            Err(e @ NotFound::CutByEdge { .. }) => return Err(e),
            Err(e) if more_corners_than_the_board(&e) => return Err(e),
            Err(e) => e,
        };
        let longest = values.width().max(values.height()) as f32;
        for (variant, divisor) in [16.0, 40.0].into_iter().enumerate() {
            let flat = local_contrast(values, (longest / divisor).max(3.0));
            match self.find(&flat, board) {
                Ok(mut found) => {
                    found.setting += (variant + 1) * self.settings.len();
                    return Ok(found);
                }
                Err(e) if rank(&e) > rank(&best) => best = e,
                Err(_) => {}
            }
        }
        Err(best)
    }

    /// Finds `board` in an 8-bit image. Stretches it to its 0.5-99.5 % range first.
    pub fn find(&self, image: &Gray8, board: &Board) -> Result<BoardCorners, NotFound> {
        let stretched = stretch(image.pixels().iter().map(|&v| v as u32), 256, image.size());
        let mut best: Option<NotFound> = None;
        for (setting, chosen) in self.settings.iter().enumerate() {
            let smoothed;
            let image = if chosen.smooth > 0.0 {
                smoothed = smooth(&stretched, chosen.smooth);
                &smoothed
            } else {
                &stretched
            };
            match self.find_with(image, board, &chosen.config) {
                Ok(mut found) => {
                    found.setting = setting;
                    return Ok(found);
                }
                Err(e) if more_corners_than_the_board(&e) => return Err(e),
                Err(e) => {
                    if rank(&e) > best.as_ref().map_or(-1, rank) {
                        best = Some(e);
                    }
                }
            }
        }
        Err(best.unwrap_or(NotFound::NoGrid))
    }

    fn find_with(&self, image: &Gray8, board: &Board, config: &DetectorConfig) -> Result<BoardCorners, NotFound> {
        let view =
            GrayImageView { width: image.width() as usize, height: image.height() as usize, data: image.pixels() };
        let corners = calib_targets_chessboard::detect_corners(&view, config);
        let Ok(detector) = ChessboardDetector::new(self.grid.clone()) else {
            return Err(NotFound::NoGrid);
        };
        let detection = detector.detect(&corners).ok_or(NotFound::NoGrid)?;
        let grid: Vec<(i32, i32, [f64; 2])> = detection
            .corners
            .iter()
            .map(|c| (c.grid.u, c.grid.v, [c.position.x as f64, c.position.y as f64]))
            .collect();
        let raw: Vec<[f64; 2]> = corners.iter().map(|c| [c.position.x as f64, c.position.y as f64]).collect();
        label(&complete_grid(grid, &raw, board, image), board, image)
    }
}

/// A complete grid with more corners than the board named: the board in the picture is another one,
/// and no other preprocessing will make it the one named (a wrong `--board` fails at once).
fn more_corners_than_the_board(e: &NotFound) -> bool {
    matches!(e, NotFound::WrongSize { seen_cols, seen_rows, cols, rows } if seen_cols * seen_rows > cols * rows)
}

/// Errors ranked by how close they came, to report the most telling one.
fn rank(e: &NotFound) -> i64 {
    match e {
        NotFound::NoGrid => 0,
        NotFound::Partial { found, .. } => 1 + *found as i64,
        NotFound::Oversized { found, .. } => 1 + *found as i64,
        NotFound::CutByEdge { seen_cols, seen_rows, .. } => 500_000 + (*seen_cols * *seen_rows) as i64,
        NotFound::NoContrast { .. } => 1_000_000,
        NotFound::WrongSize { .. } => 2_000_000,
    }
}

/// Finds `board` in an image with the settings for its size.
pub fn find_board(image: &Gray8, board: &Board) -> Result<BoardCorners, NotFound> {
    CornerFinder::for_size(image.size()).find(image, board)
}

/// Gaussian smoothing of an 8-bit image (rounded back to 8 bits).
fn smooth(image: &Gray8, sigma: f32) -> Gray8 {
    let (w, h) = image.size();
    let float = Plane::from_pixels(w, h, image.pixels().iter().map(|&v| v as f32).collect())
        .unwrap_or_else(|| Plane::filled(w, h, 0.0));
    let blurred = crate::base::filter::gaussian_blur(&float, sigma);
    let pixels = blurred.pixels().iter().map(|&v| v.round().clamp(0.0, 255.0) as u8).collect();
    Plane::from_pixels(w, h, pixels).unwrap_or_else(|| Plane::filled(w, h, 0))
}

/// Fills the gaps of a partial grid and grows it to the board's size: each missing corner is
/// predicted by a homography fitted to its labelled neighbours (within two squares) and taken
/// from the raw X-corners when one lies within 0.3 squares of the prediction; a row or column
/// beyond the grid's border is added while the grid is smaller than the board and at least 80 % of
/// the new line is found. The grid detector's labels are never changed.
fn complete_grid(
    grid: Vec<(i32, i32, [f64; 2])>,
    raw: &[[f64; 2]],
    board: &Board,
    image: &Gray8,
) -> Vec<(i32, i32, [f64; 2])> {
    use std::collections::HashMap;
    let mut at: HashMap<(i32, i32), [f64; 2]> = grid.iter().map(|&(u, v, p)| ((u, v), p)).collect();
    let (w0, h0) = grid.iter().fold((0, 0), |(w, h), &(u, v, _)| (w.max(u + 1), h.max(v + 1)));
    // Work is per cell of the grid's extent: one far larger than the board is no board of ours.
    if at.len() < 4 || (w0 as i64) * (h0 as i64) > 4 * board.corner_count() as i64 {
        return grid;
    }
    // Where a corner would be and its two grid steps, from its labelled neighbours.
    let predict = |at: &HashMap<(i32, i32), [f64; 2]>, u: i32, v: i32| -> Option<([f64; 2], [f64; 2], [f64; 2])> {
        let mut object = Vec::new();
        let mut image = Vec::new();
        for radius in [2, 3, 5] {
            object.clear();
            image.clear();
            for (&(a, b), &p) in at.iter() {
                if (a - u).abs() <= radius && (b - v).abs() <= radius {
                    object.push(nalgebra::Vector3::new(a as f64, b as f64, 0.0));
                    image.push(p);
                }
            }
            let distinct_u = object.iter().map(|o| o.x as i64).collect::<std::collections::BTreeSet<_>>().len();
            let distinct_v = object.iter().map(|o| o.y as i64).collect::<std::collections::BTreeSet<_>>().len();
            if object.len() >= 6 && distinct_u >= 2 && distinct_v >= 2 {
                break;
            }
        }
        if object.len() < 4 {
            return None;
        }
        let h = crate::align::calibrate::solve::homography(&object, &image)?;
        let map = |x: f64, y: f64| {
            let q = h * nalgebra::Vector3::new(x, y, 1.0);
            [q.x / q.z, q.y / q.z]
        };
        let p = map(u as f64, v as f64);
        let (px, py) = (map(u as f64 + 1.0, v as f64), map(u as f64, v as f64 + 1.0));
        let (eu, ev) = ([px[0] - p[0], px[1] - p[1]], [py[0] - p[0], py[1] - p[1]]);
        [p[0], p[1], eu[0], eu[1], ev[0], ev[1]].iter().all(|x| x.is_finite()).then_some((p, eu, ev))
    };
    // An X-corner has the same colour on both ends of each diagonal: its diagonal difference is
    // the whole range of the four squares around it (ratio 1), a board's outer edge (an L-junction
    // against the acrylic) reaches half. Returns (ratio, range).
    let xness = |p: [f64; 2], eu: [f64; 2], ev: [f64; 2]| -> (f64, f64) {
        let sample = |a: f64, b: f64| {
            let (x, y) = (p[0] + 0.5 * (a * eu[0] + b * ev[0]), p[1] + 0.5 * (a * eu[1] + b * ev[1]));
            let mut sum = 0.0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    sum += image.get(x.round() as i64 + dx, y.round() as i64 + dy).unwrap_or(0) as f64;
                }
            }
            sum / 9.0
        };
        let s = [sample(1.0, 1.0), sample(-1.0, -1.0), sample(-1.0, 1.0), sample(1.0, -1.0)];
        let range = s.iter().copied().fold(f64::MIN, f64::max) - s.iter().copied().fold(f64::MAX, f64::min);
        let diagonal = ((s[0] + s[1]) - (s[2] + s[3])).abs() / 2.0;
        (diagonal / range.max(1e-9), range)
    };
    // The range of the corners the grid detector labelled: a new corner needs a fair part of it
    // (vignetting and uneven warmth lower it towards the edges).
    let typical_range = {
        let mut ranges: Vec<f64> = grid
            .iter()
            .filter_map(|&(u, v, q)| {
                let (_, eu, ev) = predict(&at, u, v)?;
                Some(xness(q, eu, ev).1)
            })
            .collect();
        ranges.sort_by(f64::total_cmp);
        ranges.get(ranges.len() / 2).copied().unwrap_or(0.0)
    };
    let is_x = |q: [f64; 2], eu: [f64; 2], ev: [f64; 2]| {
        let (ratio, range) = xness(q, eu, ev);
        ratio >= 0.7 && range >= 0.25 * typical_range
    };
    let nearest = |prediction: ([f64; 2], [f64; 2], [f64; 2])| -> Option<[f64; 2]> {
        let (p, eu, ev) = prediction;
        let radius = 0.3 * eu[0].hypot(eu[1]).min(ev[0].hypot(ev[1]));
        raw.iter()
            .map(|&q| (q, (q[0] - p[0]).hypot(q[1] - p[1])))
            .filter(|&(q, d)| d < radius && is_x(q, eu, ev))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(q, _)| q)
    };
    // Inside the grid, a corner the X-corner detector missed (glare on foil, a finger's shadow)
    // is refined from the image itself where it is predicted, and kept when it is an X-corner.
    let refined = |prediction: ([f64; 2], [f64; 2], [f64; 2])| -> Option<[f64; 2]> {
        let (p, eu, ev) = prediction;
        let step = eu[0].hypot(eu[1]).min(ev[0].hypot(ev[1]));
        let q = refine_corner(image, p, (0.3 * step).clamp(2.0, 12.0))?;
        ((q[0] - p[0]).hypot(q[1] - p[1]) < 0.3 * step && is_x(q, eu, ev)).then_some(q)
    };
    let bounds = |at: &HashMap<(i32, i32), [f64; 2]>| {
        at.keys().fold((i32::MAX, i32::MAX, i32::MIN, i32::MIN), |(a, b, c, d), &(u, v)| {
            (a.min(u), b.min(v), c.max(u), d.max(v))
        })
    };
    let fill = |at: &mut HashMap<(i32, i32), [f64; 2]>| {
        loop {
            let (u0, v0, u1, v1) = bounds(at);
            let mut added = false;
            for v in v0..=v1 {
                for u in u0..=u1 {
                    if at.contains_key(&(u, v)) {
                        continue;
                    }
                    if let Some(q) = predict(at, u, v).and_then(|p| nearest(p).or_else(|| refined(p))) {
                        at.insert((u, v), q);
                        added = true;
                    }
                }
            }
            if !added {
                break;
            }
        }
    };
    fill(&mut at);
    let (long, short) = (board.cols.max(board.rows) as i32, board.cols.min(board.rows) as i32);
    for _ in 0..(long + short) {
        let (u0, v0, u1, v1) = bounds(&at);
        let (w, h) = (u1 - u0 + 1, v1 - v0 + 1);
        let grows_u = (w < long && h <= short) || (w < short && h <= long);
        let grows_v = (h < long && w <= short) || (h < short && w <= long);
        type Line = Vec<((i32, i32), [f64; 2])>;
        let mut best: Option<(usize, Line)> = None;
        let lines: Vec<Vec<(i32, i32)>> = [
            grows_u.then(|| (v0..=v1).map(|v| (u0 - 1, v)).collect()),
            grows_u.then(|| (v0..=v1).map(|v| (u1 + 1, v)).collect()),
            grows_v.then(|| (u0..=u1).map(|u| (u, v0 - 1)).collect()),
            grows_v.then(|| (u0..=u1).map(|u| (u, v1 + 1)).collect()),
        ]
        .into_iter()
        .flatten()
        .collect();
        for line in lines {
            let found: Vec<((i32, i32), [f64; 2])> =
                line.iter().filter_map(|&(u, v)| predict(&at, u, v).and_then(nearest).map(|q| ((u, v), q))).collect();
            if found.len() * 5 >= line.len() * 4 && best.as_ref().is_none_or(|b| found.len() > b.0) {
                best = Some((found.len(), found));
            }
        }
        let Some((_, found)) = best else { break };
        at.extend(found);
        fill(&mut at);
    }
    // A grid one line longer than the board took the board's outer edge for corners: drop the
    // border line that looks least like X-corners until it fits.
    for _ in 0..4 {
        let (u0, v0, u1, v1) = bounds(&at);
        let (w, h) = (u1 - u0 + 1, v1 - v0 + 1);
        let fits = |w: i32, h: i32| (w <= long && h <= short) || (w <= short && h <= long);
        if fits(w, h) {
            break;
        }
        let mut lines: Vec<Vec<(i32, i32)>> = Vec::new();
        if !fits(w - 1, h) || fits(w - 1, h) && !fits(w, h - 1) {
            lines.push((v0..=v1).map(|v| (u0, v)).collect());
            lines.push((v0..=v1).map(|v| (u1, v)).collect());
        }
        if !fits(w, h - 1) || fits(w, h - 1) && !fits(w - 1, h) {
            lines.push((u0..=u1).map(|u| (u, v0)).collect());
            lines.push((u0..=u1).map(|u| (u, v1)).collect());
        }
        let score = |line: &[(i32, i32)]| -> f64 {
            let scores: Vec<f64> = line
                .iter()
                .filter_map(|&(u, v)| {
                    let q = *at.get(&(u, v))?;
                    let (_, eu, ev) = predict(&at, u, v)?;
                    Some(xness(q, eu, ev).0)
                })
                .collect();
            scores.iter().sum::<f64>() / scores.len().max(1) as f64
        };
        let Some(weakest) = lines.into_iter().min_by(|a, b| score(a).total_cmp(&score(b))) else { break };
        if score(&weakest) >= 0.7 {
            // Real corners all round: the board is larger than the one given (reported as such).
            break;
        }
        for key in weakest {
            at.remove(&key);
        }
    }
    let (u0, v0, ..) = bounds(&at);
    at.into_iter().map(|((u, v), p)| (u - u0, v - v0, p)).collect()
}

/// Förstner's corner refinement (OpenCV's `cornerSubPix`): the point where the image gradients
/// in a window around `start` point to best, iterated. `None` where the window has no corner
/// structure.
fn refine_corner(image: &Gray8, start: [f64; 2], half: f64) -> Option<[f64; 2]> {
    let mut q = start;
    let r = half.ceil() as i64;
    for _ in 0..8 {
        let (cx, cy) = (q[0].round() as i64, q[1].round() as i64);
        let (mut a, mut b, mut c, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let at = |x: i64, y: i64| image.get(x, y).map(f64::from);
                let (Some(l), Some(rr), Some(u), Some(d)) = (at(x - 1, y), at(x + 1, y), at(x, y - 1), at(x, y + 1))
                else {
                    return None;
                };
                let (gx, gy) = ((rr - l) / 2.0, (d - u) / 2.0);
                // A Gaussian weight keeps the neighbouring corners out of the window's edge.
                let (dx, dy) = (x as f64 - q[0], y as f64 - q[1]);
                let w = (-(dx * dx + dy * dy) / (2.0 * half * half)).exp();
                let (gxx, gxy, gyy) = (w * gx * gx, w * gx * gy, w * gy * gy);
                a += gxx;
                b += gxy;
                c += gyy;
                bx += gxx * x as f64 + gxy * y as f64;
                by += gxy * x as f64 + gyy * y as f64;
            }
        }
        let det = a * c - b * b;
        if det.abs() < 1e-9 * (a + c).powi(2).max(1e-12) {
            return None;
        }
        let next = [(c * bx - b * by) / det, (a * by - b * bx) / det];
        let moved = (next[0] - q[0]).hypot(next[1] - q[1]);
        q = next;
        if moved < 0.01 {
            break;
        }
    }
    q.iter().all(|v| v.is_finite()).then_some(q)
}

/// A raw 16-bit thermal image as 8-bit for detection: its 0.5-99.5 % range stretched to 0-255.
pub fn thermal_to_gray8(image: &Gray16) -> Gray8 {
    stretch(image.pixels().iter().map(|&v| v as u32), 65536, image.size())
}

/// `values` stretched so that the `low` quantile maps to 0 and the `high` one to 255.
pub fn stretch_plane(values: &Plane<f32>, low: f64, high: f64) -> Gray8 {
    let (w, h) = values.size();
    let Some((lo, hi)) = quantile_range(values, low, high) else {
        return Plane::filled(w, h, 0);
    };
    let scale = 255.0 / (hi - lo).max(1e-6);
    let pixels = values.pixels().iter().map(|&v| ((v - lo) * scale).round().clamp(0.0, 255.0) as u8).collect();
    Plane::from_pixels(w, h, pixels).unwrap_or_else(|| Plane::filled(w, h, 0))
}

/// The `low` and `high` quantiles of the finite values, `None` where there are none.
fn quantile_range(values: &Plane<f32>, low: f64, high: f64) -> Option<(f32, f32)> {
    let mut finite: Vec<f32> = values.pixels().iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return None;
    }
    let mut at = |q: f64| {
        let k = ((q * (finite.len() - 1) as f64).round() as usize).min(finite.len() - 1);
        *finite.select_nth_unstable_by(k, f32::total_cmp).1
    };
    Some((at(low), at(high)))
}

/// Local contrast normalisation: the image minus its Gaussian blur of `sigma` pixels, divided by
/// the local standard deviation over the same window, stretched to 8 bits (1-99 %). A passively
/// warmed board under a central hot spot, or a board in uneven light, keeps its squares while the
/// slow background goes; it is what OpenCV needs CLAHE or background removal for.
pub fn local_contrast(values: &Plane<f32>, sigma: f32) -> Gray8 {
    use crate::base::filter::gaussian_blur;
    let (w, h) = values.size();
    let clean =
        Plane::from_pixels(w, h, values.pixels().iter().map(|v| if v.is_finite() { *v } else { 0.0 }).collect())
            .unwrap_or_else(|| Plane::filled(w, h, 0.0));
    let mean = gaussian_blur(&clean, sigma);
    let detail: Vec<f32> = clean.pixels().iter().zip(mean.pixels()).map(|(v, m)| v - m).collect();
    let power =
        Plane::from_pixels(w, h, detail.iter().map(|d| d * d).collect()).unwrap_or_else(|| Plane::filled(w, h, 0.0));
    let power = gaussian_blur(&power, sigma);
    let mut deviations: Vec<f32> = power.pixels().iter().map(|p| p.max(0.0).sqrt()).collect();
    let floor = {
        let k = deviations.len() / 2;
        let mut sorted = deviations.clone();
        (*sorted.select_nth_unstable_by(k, f32::total_cmp).1 * 0.2).max(1e-6)
    };
    for (d, &x) in deviations.iter_mut().zip(&detail) {
        *d = x / d.max(floor);
    }
    let normalised = Plane::from_pixels(w, h, deviations).unwrap_or_else(|| Plane::filled(w, h, 0.0));
    stretch_plane(&normalised, 0.01, 0.99)
}

/// Stretches values in `0..levels` so that the 0.5th percentile maps to 0 and the 99.5th to 255.
fn stretch(values: impl Iterator<Item = u32> + Clone, levels: usize, size: (u32, u32)) -> Gray8 {
    let mut histogram = vec![0u64; levels];
    let mut n = 0u64;
    for v in values.clone() {
        histogram[(v as usize).min(levels - 1)] += 1;
        n += 1;
    }
    let at = |fraction: f64| {
        let target = (fraction * n as f64) as u64;
        let mut seen = 0;
        for (level, &count) in histogram.iter().enumerate() {
            seen += count;
            if seen > target {
                return level as f64;
            }
        }
        (levels - 1) as f64
    };
    let (low, high) = (at(0.005), at(0.995));
    let scale = 255.0 / (high - low).max(1.0);
    let pixels = values.map(|v| ((v as f64 - low) * scale).round().clamp(0.0, 255.0) as u8).collect();
    Plane::from_pixels(size.0, size.1, pixels).unwrap_or_else(|| Plane::filled(size.0, size.1, 0))
}

/// Turns the detector's grid labels into board indices (see the module's notes) and checks that
/// the whole board is there.
fn label(grid: &[(i32, i32, [f64; 2])], board: &Board, image: &Gray8) -> Result<BoardCorners, NotFound> {
    let (max_u, max_v) = grid.iter().fold((0, 0), |(mu, mv), &(u, v, _)| (mu.max(u), mv.max(v)));
    let (seen_cols, seen_rows) = (max_u as u32 + 1, max_v as u32 + 1);
    let want = board.corner_count();
    let complete = grid.len() == (seen_cols * seen_rows) as usize;
    let fits = (seen_cols, seen_rows) == (board.cols, board.rows);
    let fits_turned = (seen_cols, seen_rows) == (board.rows, board.cols);
    if !(complete && (fits || fits_turned)) {
        let (long, short) = (board.cols.max(board.rows), board.cols.min(board.rows));
        let smaller = grid.len() < want && seen_cols.max(seen_rows) <= long && seen_cols.min(seen_rows) <= short;
        if smaller && reaches_edge(grid, image.size()) {
            return Err(NotFound::CutByEdge { found: grid.len(), want, seen_cols, seen_rows });
        }
        if complete && !(fits || fits_turned) {
            return Err(NotFound::WrongSize { seen_cols, seen_rows, cols: board.cols, rows: board.rows });
        }
        // A part of the board has at most its corners, in at most its extent (either way round).
        if grid.len() > want || seen_cols.max(seen_rows) > long || seen_cols.min(seen_rows) > short {
            return Err(NotFound::Oversized {
                found: grid.len(),
                seen_cols,
                seen_rows,
                cols: board.cols,
                rows: board.rows,
            });
        }
        return Err(NotFound::Partial { found: grid.len(), want, seen_cols, seen_rows });
    }
    let mut at = vec![[f64::NAN; 2]; want];
    let mut image_grid = vec![[f64::NAN; 2]; want];
    for &(u, v, p) in grid {
        image_grid[v as usize * seen_cols as usize + u as usize] = p;
    }
    let image_at = |u: i64, v: i64| image_grid[v as usize * seen_cols as usize + u as usize];
    // The labels may come mirrored (the detector permutes and flips axes independently): the board
    // is seen from the front, so (i, j) must turn the way the image's (x, y) does.
    let e_u = sub(image_at(1, 0), image_at(0, 0));
    let e_v = sub(image_at(0, 1), image_at(0, 0));
    let mirrored = e_u[0] * e_v[1] - e_u[1] * e_v[0] < 0.0;
    // Board index (i, j) -> grid label (u, v).
    let to_grid = |i: i64, j: i64| -> (i64, i64) {
        let (mu, mv) = (max_u as i64, max_v as i64);
        match (fits, mirrored) {
            (true, false) => (i, j),
            // Mirrored along v: flip v.
            (true, true) => (i, mv - j),
            // A quarter turn: the board's i runs along the grid's v, its j against the grid's u.
            (false, false) => (mu - j, i),
            (false, true) => (j, i),
        }
    };
    for j in 0..board.rows as i64 {
        for i in 0..board.cols as i64 {
            let (u, v) = to_grid(i, j);
            at[board.index(i as u32, j as u32)] = image_at(u, v);
        }
    }
    let contrast = square_contrast(&at, board, image);
    let (points, orientation, contrast) = if board.half_turn_is_visible() {
        if contrast.abs() < 3.0 {
            return Err(NotFound::NoContrast { contrast: contrast.abs() });
        }
        if contrast < 0.0 {
            (relabel(&at, board, 2), Orientation::Colour, -contrast)
        } else {
            (at, Orientation::Colour, contrast)
        }
    } else {
        (at, Orientation::Axes, contrast.abs())
    };
    Ok(BoardCorners { points, orientation, contrast, setting: 0 })
}

/// Whether a grid's outer corners come within a square of the image's border (the next line of
/// corners would lie outside it).
fn reaches_edge(grid: &[(i32, i32, [f64; 2])], size: (u32, u32)) -> bool {
    use std::collections::HashMap;
    let at: HashMap<(i32, i32), [f64; 2]> = grid.iter().map(|&(u, v, p)| ((u, v), p)).collect();
    let steps: Vec<f64> = grid
        .iter()
        .filter_map(|&(u, v, p)| {
            at.get(&(u + 1, v)).or_else(|| at.get(&(u, v + 1))).map(|q| (q[0] - p[0]).hypot(q[1] - p[1]))
        })
        .collect();
    if steps.is_empty() {
        return false;
    }
    let step = steps.iter().sum::<f64>() / steps.len() as f64;
    let (w, h) = (size.0 as f64, size.1 as f64);
    grid.iter().any(|&(_, _, p)| p[0] < step || p[1] < step || w - 1.0 - p[0] < step || h - 1.0 - p[1] < step)
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Mean level of the squares that should be bright minus those that should be dark, sampled at
/// each inner square's centre (3x3 pixels).
fn square_contrast(points: &[[f64; 2]], board: &Board, image: &Gray8) -> f64 {
    let (mut bright, mut dark, mut nb, mut nd) = (0.0, 0.0, 0usize, 0usize);
    for j in 0..board.rows - 1 {
        for i in 0..board.cols - 1 {
            let corners = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)].map(|(a, b)| points[board.index(a, b)]);
            let cx = corners.iter().map(|p| p[0]).sum::<f64>() / 4.0;
            let cy = corners.iter().map(|p| p[1]).sum::<f64>() / 4.0;
            let mut sum = 0.0;
            let mut n = 0;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(v) = image.get(cx.round() as i64 + dx, cy.round() as i64 + dy) {
                        sum += v as f64;
                        n += 1;
                    }
                }
            }
            if n == 0 {
                continue;
            }
            let mean = sum / n as f64;
            // Square (i, j) is bright when i + j is even (see the board's colours).
            if (i + j) % 2 == 0 {
                bright += mean;
                nb += 1;
            } else {
                dark += mean;
                nd += 1;
            }
        }
    }
    if nb == 0 || nd == 0 {
        return 0.0;
    }
    bright / nb as f64 - dark / nd as f64
}

#[cfg(test)]
mod tests;
