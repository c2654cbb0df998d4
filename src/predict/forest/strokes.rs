//! Annotator-like scribbles in several styles, for the scribble-style bench (docs/PERFORMANCE.md):
//! the benchmark protocol's short dabs deep inside objects, long strokes drawn across whole objects
//! and across the background, single clicks, strokes that run along the boundaries, and long strokes
//! with most of the budget on the background. Every stroke gets an id, so that validation can hold
//! out whole strokes (pixels of one stroke are near-duplicates). Deterministic per seed; each class
//! draws from its own random stream, so one class's strokes do not move another's.

use rand::rngs::SmallRng;
use rand::{Rng as _, SeedableRng};

use super::NOT_ANNOTATED;
use super::sources::{distance_inside, protocol_scribbles};
use crate::base::raster::{Labels, Plane};

/// How an annotator scribbles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StrokeStyle {
    /// The benchmark protocol: short strokes (radius 2) more than 4 px inside each class, half of
    /// the budget on background.
    Dabs,
    /// A 5 px pen in a few long strokes across each object and across the background.
    Long,
    /// Single clicks: disks of radius 3 well inside each object and the background.
    Clicks,
    /// Strokes that follow each class's boundary, their edge 1 px from it.
    Boundary,
    /// Long strokes with 85 % of the budget on the background.
    Unbalanced,
}

impl StrokeStyle {
    /// Every style, in bench order.
    pub const ALL: [StrokeStyle; 5] =
        [StrokeStyle::Dabs, StrokeStyle::Long, StrokeStyle::Clicks, StrokeStyle::Boundary, StrokeStyle::Unbalanced];

    /// The name used by the bench.
    pub fn name(self) -> &'static str {
        match self {
            StrokeStyle::Dabs => "dabs",
            StrokeStyle::Long => "long",
            StrokeStyle::Clicks => "clicks",
            StrokeStyle::Boundary => "boundary",
            StrokeStyle::Unbalanced => "unbalanced",
        }
    }

    fn background_share(self) -> f64 {
        if self == StrokeStyle::Unbalanced { 0.85 } else { 0.5 }
    }
}

impl std::str::FromStr for StrokeStyle {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|st| st.name() == s).ok_or_else(|| {
            format!("unknown scribble style {s:?} (one of {})", Self::ALL.map(StrokeStyle::name).join(", "))
        })
    }
}

/// Scribbles with the stroke each pixel belongs to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Strokes {
    /// Class per pixel, [`NOT_ANNOTATED`] where nothing was drawn.
    pub map: Labels,
    /// Stroke per pixel: 0 = none, `k` = the `k`-th stroke.
    pub ids: Plane<u16>,
    /// Number of strokes.
    pub count: u16,
}

fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct Pen<'a> {
    labels: &'a Labels,
    out: Strokes,
    painted: usize,
}

impl Pen<'_> {
    /// Paints a disk of `radius` at `(x, y)` on pixels of `class` (the pen lifts elsewhere), under
    /// the stroke id `id`. A stroke is drawn whole (a person does not stop mid-stroke); the budget
    /// decides whether another one starts. Returns the pixels painted.
    fn dab(&mut self, x: i64, y: i64, radius: i64, class: u8, id: u16) -> usize {
        let (w, h) = self.labels.size();
        let mut n = 0;
        for oy in -radius..=radius {
            for ox in -radius..=radius {
                let (px, py) = (x + ox, y + oy);
                if ox * ox + oy * oy > radius * radius || px < 0 || py < 0 || px >= w as i64 || py >= h as i64 {
                    continue;
                }
                let i = py as usize * w as usize + px as usize;
                if self.labels.pixels()[i] != class || self.out.map.pixels()[i] != NOT_ANNOTATED {
                    continue;
                }
                self.out.map.pixels_mut()[i] = class;
                self.out.ids.pixels_mut()[i] = id;
                self.painted += 1;
                n += 1;
            }
        }
        n
    }

    /// Paints along the straight line from `a` to `b`, one dab per pixel step.
    fn line(&mut self, a: (f32, f32), b: (f32, f32), radius: i64, class: u8, id: u16) -> usize {
        let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
        (0..=steps)
            .map(|s| {
                let t = s as f32 / steps as f32;
                let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
                self.dab(x.round() as i64, y.round() as i64, radius, class, id)
            })
            .sum()
    }

    fn next_id(&mut self) -> Option<u16> {
        let id = self.out.count.checked_add(1)?;
        self.out.count = id;
        Some(id)
    }
}

/// The pixels of `class`'s 8-connected pieces with at least `min_area` pixels, largest first.
fn pieces(labels: &Labels, class: u8, min_area: usize) -> Vec<Vec<u32>> {
    let (w, h) = (labels.width() as i64, labels.height() as i64);
    let px = labels.pixels();
    let mut seen = vec![false; px.len()];
    let mut out = Vec::new();
    for start in 0..px.len() {
        if seen[start] || px[start] != class {
            continue;
        }
        let mut piece = vec![start as u32];
        seen[start] = true;
        let mut k = 0;
        while k < piece.len() {
            let i = piece[k] as i64;
            k += 1;
            let (x, y) = (i % w, i / w);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                if !seen[j] && px[j] == class {
                    seen[j] = true;
                    piece.push(j as u32);
                }
            }
        }
        if piece.len() >= min_area {
            out.push(piece);
        }
    }
    out.sort_by_key(|p| std::cmp::Reverse(p.len()));
    out
}

/// Scribbles on `labels` (ids below `classes`) in `style`, about `fraction` of the pixels in all
/// (strokes are drawn whole, and every piece of at least 20 px gets one, so a small budget is
/// exceeded by the last stroke of each class), deterministic per `seed`.
pub fn draw(labels: &Labels, classes: usize, style: StrokeStyle, fraction: f64, seed: u64) -> Strokes {
    let (w, h) = labels.size();
    if style == StrokeStyle::Dabs {
        return with_ids(protocol_scribbles(labels, classes, fraction, seed));
    }
    let n = w as usize * h as usize;
    let budget = (n as f64 * fraction) as usize;
    let present: Vec<u8> = (0..classes.min(256) as u8).filter(|&c| labels.pixels().contains(&c)).collect();
    let objects = present.iter().filter(|&&c| c != 0).count().max(1);
    let inside = distance_inside(labels);
    let mut pen = Pen {
        labels,
        out: Strokes { map: Plane::filled(w, h, NOT_ANNOTATED), ids: Plane::filled(w, h, 0), count: 0 },
        painted: 0,
    };
    let bg = style.background_share();
    for &class in &present {
        let mut rng = SmallRng::seed_from_u64(mix(seed ^ mix(style as u64 + 1) ^ ((class as u64) << 32)));
        let share =
            if class == 0 { (budget as f64 * bg) as usize } else { (budget as f64 * (1.0 - bg)) as usize / objects };
        pen.painted = 0;
        // Where each piece can be started from: 3 px inside (long strokes), 4 px (clicks), exactly
        // 3 px (the boundary's iso-line); found once, not per stroke.
        let parts: Vec<[Vec<u32>; 3]> = pieces(labels, class, 20)
            .into_iter()
            .map(|p| {
                let by = |keep: fn(u16) -> bool| {
                    p.iter().copied().filter(|&i| keep(inside[i as usize])).collect::<Vec<u32>>()
                };
                [by(|d| d >= 3), by(|d| d >= 4), by(|d| d == 3)]
            })
            .collect();
        if parts.is_empty() {
            continue;
        }
        let at = |i: u32| ((i % w) as f32, (i / w) as f32);
        let mut attempts = 0;
        // Every piece gets a stroke before any gets a second one (an annotator marks each object).
        let mut round = 0usize;
        while pen.painted < share && attempts < 4_000 {
            attempts += 1;
            let piece = &parts[round % parts.len()];
            round += 1;
            let Some(id) = pen.next_id() else { break };
            match style {
                StrokeStyle::Long | StrokeStyle::Unbalanced => {
                    let deep = &piece[0];
                    let Some(&start) = deep.get(rng.random_range(0..deep.len().max(1))) else { continue };
                    let (sx, sy) = at(start);
                    if class == 0 {
                        // Across the background: a polyline of 2-4 legs over 30-90 % of the width.
                        let length = w as f32 * rng.random_range(0.3..0.9);
                        let legs = rng.random_range(2..=4);
                        let mut p = (sx, sy);
                        let mut angle = rng.random_range(0.0..std::f32::consts::TAU);
                        for _ in 0..legs {
                            let leg = length / legs as f32;
                            let q = (
                                (p.0 + angle.cos() * leg).clamp(0.0, w as f32 - 1.0),
                                (p.1 + angle.sin() * leg).clamp(0.0, h as f32 - 1.0),
                            );
                            pen.line(p, q, 2, class, id);
                            p = q;
                            angle += rng.random_range(-1.2..1.2);
                        }
                    } else {
                        // Across the object: from edge to edge through a point inside it.
                        let angle = rng.random_range(0.0..std::f32::consts::PI);
                        let (dx, dy) = (angle.cos(), angle.sin());
                        let reach = |sign: f32| {
                            let mut t = 0.0;
                            loop {
                                let (x, y) =
                                    ((sx + sign * dx * (t + 1.0)).round(), (sy + sign * dy * (t + 1.0)).round());
                                if x < 0.0 || y < 0.0 || x >= w as f32 || y >= h as f32 {
                                    break;
                                }
                                let i = y as usize * w as usize + x as usize;
                                if labels.pixels()[i] != class || inside[i] < 1 {
                                    break;
                                }
                                t += 1.0;
                            }
                            (sx + sign * dx * t, sy + sign * dy * t)
                        };
                        pen.line(reach(-1.0), reach(1.0), 2, class, id);
                    }
                }
                StrokeStyle::Clicks => {
                    let deep = &piece[1];
                    let Some(&c) = deep.get(rng.random_range(0..deep.len().max(1))) else { continue };
                    let (x, y) = at(c);
                    pen.dab(x as i64, y as i64, 3, class, id);
                }
                StrokeStyle::Boundary => {
                    // Walk the iso-line 3 px inside, 30-150 px, the pen's edge 1 px from the boundary.
                    let line = &piece[2];
                    let Some(&start) = line.get(rng.random_range(0..line.len().max(1))) else { continue };
                    let (mut x, mut y) = ((start % w) as i64, (start / w) as i64);
                    let mut visited = std::collections::HashSet::new();
                    for _ in 0..rng.random_range(30..150) {
                        pen.dab(x, y, 2, class, id);
                        visited.insert((x, y));
                        let next = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
                            .into_iter()
                            .map(|(dx, dy)| (x + dx, y + dy))
                            .find(|&(nx, ny)| {
                                nx >= 0
                                    && ny >= 0
                                    && nx < w as i64
                                    && ny < h as i64
                                    && !visited.contains(&(nx, ny))
                                    && labels.pixels()[(ny * w as i64 + nx) as usize] == class
                                    && inside[(ny * w as i64 + nx) as usize] == 3
                            });
                        match next {
                            Some((nx, ny)) => (x, y) = (nx, ny),
                            None => break,
                        }
                    }
                }
                StrokeStyle::Dabs => {}
            }
        }
    }
    renumber(pen.out)
}

/// Stroke ids for scribbles drawn without them: each 8-connected piece of one class is a stroke.
/// One pass over the frame plus a flood fill over the annotated pixels only (it runs before every
/// live retrain).
pub fn with_ids(map: Labels) -> Strokes {
    let (w, h) = map.size();
    let (wi, hi) = (w as i64, h as i64);
    let mut ids = Plane::filled(w, h, 0u16);
    let mut count = 0u16;
    let mut queue: Vec<u32> = Vec::new();
    let px = map.pixels();
    for start in 0..px.len() {
        let class = px[start];
        if class == NOT_ANNOTATED || ids.pixels()[start] != 0 {
            continue;
        }
        // Past 65,535 pieces the last id is shared (validation then sees fewer strokes).
        count = count.saturating_add(1).max(1);
        ids.pixels_mut()[start] = count;
        queue.clear();
        queue.push(start as u32);
        while let Some(i) = queue.pop() {
            let (x, y) = (i as i64 % wi, i as i64 / wi);
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= wi || ny >= hi {
                    continue;
                }
                let j = (ny * wi + nx) as usize;
                if px[j] == class && ids.pixels()[j] == 0 {
                    ids.pixels_mut()[j] = count;
                    queue.push(j as u32);
                }
            }
        }
    }
    Strokes { map, ids, count }
}

/// Drops ids of strokes that painted nothing and numbers the rest 1..=count.
fn renumber(mut s: Strokes) -> Strokes {
    let mut new = vec![0u16; s.count as usize + 1];
    let mut next = 0u16;
    for v in s.ids.pixels_mut() {
        if *v == 0 {
            continue;
        }
        if new[*v as usize] == 0 {
            next += 1;
            new[*v as usize] = next;
        }
        *v = new[*v as usize];
    }
    s.count = next;
    s
}

/// Adds one stroke as an annotator answers a "scribble here" suggestion: a 5 px pen along a 20 px
/// line through `at` in a direction drawn from `seed`, painting only pixels of the class under
/// `at` in `labels` (the annotator draws the true class, and does not paint across its edge).
/// Returns the pixels painted (0 when `at` lies outside the frame or is already scribbled).
pub fn add_stroke(strokes: &mut Strokes, labels: &Labels, at: (u32, u32), seed: u64) -> usize {
    let (w, h) = labels.size();
    if at.0 >= w || at.1 >= h || strokes.map.size() != (w, h) {
        return 0;
    }
    let class = labels.pixels()[(at.1 * w + at.0) as usize];
    let placeholder = Strokes { map: Plane::filled(1, 1, NOT_ANNOTATED), ids: Plane::filled(1, 1, 0), count: 0 };
    let mut pen = Pen { labels, out: std::mem::replace(strokes, placeholder), painted: 0 };
    let mut rng = SmallRng::seed_from_u64(mix(seed));
    let angle = rng.random_range(0.0..std::f32::consts::PI);
    let (dx, dy) = (angle.cos() * 10.0, angle.sin() * 10.0);
    let (x, y) = (at.0 as f32, at.1 as f32);
    let painted = match pen.next_id() {
        Some(id) => pen.line((x - dx, y - dy), (x + dx, y + dy), 2, class, id),
        None => 0,
    };
    if painted == 0 {
        pen.out.count = pen.out.count.saturating_sub(1);
    }
    *strokes = pen.out;
    painted
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Background with a large block, a disk and a thin bar.
    fn scene() -> Labels {
        let (w, h) = (320u32, 200u32);
        let px = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                if (40..140).contains(&x) && (30..120).contains(&y) {
                    1
                } else if (x - 230).pow(2) + (y - 90).pow(2) < 45 * 45 {
                    2
                } else if (20..300).contains(&x) && (160..172).contains(&y) {
                    3
                } else {
                    0
                }
            })
            .collect();
        Plane::from_pixels(w, h, px).unwrap()
    }

    #[test]
    fn every_style_is_deterministic_within_budget_and_inside_its_class() {
        let labels = scene();
        let n = (labels.width() * labels.height()) as f64;
        for style in StrokeStyle::ALL {
            let a = draw(&labels, 5, style, 0.02, 7);
            assert_eq!(a, draw(&labels, 5, style, 0.02, 7), "{style:?} is deterministic");
            assert_ne!(a.map, draw(&labels, 5, style, 0.02, 8).map, "{style:?} depends on the seed");
            let painted = a.map.pixels().iter().filter(|&&v| v != NOT_ANNOTATED).count();
            assert!(painted as f64 <= n * 0.02 * 2.0 && painted as f64 >= n * 0.02 * 0.5, "{style:?}: {painted} px");
            for (i, &v) in a.map.pixels().iter().enumerate() {
                if v != NOT_ANNOTATED {
                    assert_eq!(v, labels.pixels()[i], "{style:?}: pixel {i} painted outside its class");
                    assert!(a.ids.pixels()[i] >= 1 && a.ids.pixels()[i] <= a.count);
                } else {
                    assert_eq!(a.ids.pixels()[i], 0);
                }
            }
            let classes: std::collections::BTreeSet<u8> =
                a.map.pixels().iter().copied().filter(|&v| v != NOT_ANNOTATED).collect();
            assert_eq!(classes.len(), 4, "{style:?} marks every class: {classes:?}");
        }
    }

    #[test]
    fn styles_have_their_shape() {
        let labels = scene();
        let inside = distance_inside(&labels);
        let extent = |s: &Strokes, class: u8| {
            let w = labels.width();
            let xs: Vec<u32> =
                (0..s.map.pixels().len()).filter(|&i| s.map.pixels()[i] == class).map(|i| i as u32 % w).collect();
            xs.iter().max().unwrap() - xs.iter().min().unwrap()
        };
        // Long strokes cross the block (100 px wide) at least half-way; dabs are short.
        let long = draw(&labels, 5, StrokeStyle::Long, 0.014, 1);
        assert!(extent(&long, 1) >= 50, "{}", extent(&long, 1));
        // Clicks are disks of radius 3 (29 px) at most.
        let clicks = draw(&labels, 5, StrokeStyle::Clicks, 0.01, 1);
        for k in 1..=clicks.count {
            assert!(clicks.ids.pixels().iter().filter(|&&v| v == k).count() <= 29);
        }
        // Boundary strokes stay near the boundary.
        let boundary = draw(&labels, 5, StrokeStyle::Boundary, 0.01, 1);
        for (i, &v) in boundary.map.pixels().iter().enumerate() {
            if v != NOT_ANNOTATED {
                assert!(inside[i] <= 5, "{i}: {}", inside[i]);
            }
        }
        // Unbalanced puts most of the budget on background (objects still get a whole stroke each).
        let background = |s: &Strokes| {
            let bg = s.map.pixels().iter().filter(|&&v| v == 0).count() as f64;
            bg / s.map.pixels().iter().filter(|&&v| v != NOT_ANNOTATED).count() as f64
        };
        let un = draw(&labels, 5, StrokeStyle::Unbalanced, 0.02, 1);
        let even = draw(&labels, 5, StrokeStyle::Long, 0.02, 1);
        assert!(
            background(&un) > 0.6 && background(&un) > background(&even) + 0.1,
            "{} vs {}",
            background(&un),
            background(&even)
        );
        // Dabs are exactly the benchmark protocol, with ids added.
        let dabs = draw(&labels, 5, StrokeStyle::Dabs, 0.02, 3);
        assert_eq!(dabs.map, protocol_scribbles(&labels, 5, 0.02, 3));
        assert!(dabs.count > 4);
    }

    #[test]
    fn a_full_size_generated_frame_gets_strokes_on_every_class_in_every_style() {
        let frame = crate::dataset::synth::synth_frame(1280, 720, 7, 0);
        let present: std::collections::BTreeSet<u8> = frame.labels.pixels().iter().copied().collect();
        let n = frame.labels.pixels().len() as f64;
        for style in StrokeStyle::ALL {
            let s = draw(&frame.labels, 5, style, 0.014, 2);
            let marked: std::collections::BTreeSet<u8> =
                s.map.pixels().iter().copied().filter(|&v| v != NOT_ANNOTATED).collect();
            let painted = s.map.pixels().iter().filter(|&&v| v != NOT_ANNOTATED).count() as f64;
            assert!(painted / n > 0.007 && painted / n < 0.03, "{style:?}: {}", painted / n);
            let small_ok = present
                .iter()
                .all(|c| marked.contains(c) || frame.labels.pixels().iter().filter(|&&v| v == *c).count() < 200);
            assert!(small_ok, "{style:?}: classes {present:?}, marked {marked:?}");
            assert!(s.count as usize >= marked.len());
        }
    }
}
