//! Raster edits on label maps: brush, eraser, flood fill, polygon fill, with paint modes and
//! protected classes. Every operation runs inside a [`Gesture`] (see [`super::gesture`]), which
//! snapshots the tiles it is about to change, so that undo is exact whatever the operation was.

// Every paint operation reports the rectangle it changed, so the type is part of this API.
use super::gesture::{Gesture, TILE};
use crate::base::raster::Labels;
pub use crate::base::raster::PixelRect;

/// How painting treats pixels that already hold a class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum PaintMode {
    /// Paint over anything (except protected classes).
    #[default]
    Overwrite,
    /// Paint only over background (id 0); erasing still works.
    Preserve,
}

/// Which pixels a paint operation may change.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PaintRule {
    /// Overwrite or Preserve.
    pub mode: PaintMode,
    /// Classes that no operation changes, indexed by id.
    pub protected: [bool; 256],
    /// When set, only pixels whose entry is true may change (for example "thermal inside
    /// [lo, hi]", see [`crate::edit::assist::thermal_range_mask`]). Indexed like the label's pixels.
    pub mask: Option<std::sync::Arc<Vec<bool>>>,
}

impl Default for PaintRule {
    fn default() -> Self {
        Self { mode: PaintMode::Overwrite, protected: [false; 256], mask: None }
    }
}

impl PaintRule {
    /// Whether a pixel holding `old` may become `new`.
    #[inline]
    pub fn allows(&self, old: u8, new: u8) -> bool {
        if self.protected[old as usize] {
            return false;
        }
        // Erasing writes background, so Preserve (which protects non-background) must not block it.
        new == 0 || self.mode == PaintMode::Overwrite || old == 0
    }

    /// [`PaintRule::allows`] plus the pixel mask, for the pixel at row-major `index`.
    #[inline]
    pub fn allows_at(&self, index: usize, old: u8, new: u8) -> bool {
        self.mask.as_ref().is_none_or(|m| m.get(index).copied().unwrap_or(false)) && self.allows(old, new)
    }
}

/// Paints a round dab of `radius` pixels centred at `center` (image coordinates, pixel centres at
/// `i + 0.5`). Returns the area that may have changed.
///
/// A dab of radius 1.5 at the centre of a 5x5 frame paints every pixel whose centre lies within
/// 1.5 px: the 3x3 block around it (its corners are 1.41 px away, the next ring 2 px). Undo puts
/// back exactly what was there.
///
/// ```
/// use rgbt_label::base::raster::Plane;
/// use rgbt_label::edit::gesture::Gesture;
/// use rgbt_label::edit::paint::{PaintRule, brush_dab};
///
/// let mut labels = Plane::filled(5, 5, 0u8);
/// let mut gesture = Gesture::new(&labels);
/// brush_dab(&mut labels, &mut gesture, (2.5, 2.5), 1.5, 4, &PaintRule::default());
/// assert_eq!(labels.pixels(), &[
///     0, 0, 0, 0, 0,
///     0, 4, 4, 4, 0,
///     0, 4, 4, 4, 0,
///     0, 4, 4, 4, 0,
///     0, 0, 0, 0, 0,
/// ]);
/// let edit = gesture.finish(&labels).unwrap();
/// edit.undo(&mut labels);
/// assert!(labels.pixels().iter().all(|&v| v == 0));
/// ```
pub fn brush_dab(
    labels: &mut Labels,
    gesture: &mut Gesture,
    center: (f32, f32),
    radius: f32,
    class: u8,
    rule: &PaintRule,
) -> Option<PixelRect> {
    let (cx, cy) = center;
    let r = radius.max(0.5);
    let rect = PixelRect::clipped(cx - r, cy - r, cx + r, cy + r, labels.width(), labels.height())?;
    gesture.touch(labels, rect);
    let r2 = r * r;
    let stride = labels.width() as usize;
    let pixels = labels.pixels_mut();
    for y in rect.y0..rect.y1 {
        let dy = y as f32 + 0.5 - cy;
        let dy2 = dy * dy;
        if dy2 > r2 {
            continue;
        }
        // Solve the circle's chord for this row instead of testing every pixel.
        let half = (r2 - dy2).sqrt();
        let xa = ((cx - half - 0.5).ceil().max(rect.x0 as f32)) as u32;
        let xb = ((cx + half - 0.5).floor().min(rect.x1 as f32 - 1.0)) as i64;
        if xb < xa as i64 {
            continue;
        }
        let start = y as usize * stride;
        for (i, px) in pixels.iter_mut().enumerate().take(start + xb as usize + 1).skip(start + xa as usize) {
            if rule.allows_at(i, *px, class) {
                *px = class;
            }
        }
    }
    Some(rect)
}

/// Paints dabs along the segment `from -> to`, spaced closely enough to leave no gaps.
/// `from` itself is not painted again (the previous call painted it).
pub fn brush_segment(
    labels: &mut Labels,
    gesture: &mut Gesture,
    from: (f32, f32),
    to: (f32, f32),
    radius: f32,
    class: u8,
    rule: &PaintRule,
) -> Option<PixelRect> {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let length = (dx * dx + dy * dy).sqrt();
    let spacing = (radius * 0.25).max(0.5);
    let steps = (length / spacing).ceil().max(1.0) as u32;
    let mut dirty = None;
    for i in 1..=steps {
        let t = i as f32 / steps as f32;
        let p = (from.0 + dx * t, from.1 + dy * t);
        dirty = PixelRect::union_opt(dirty, brush_dab(labels, gesture, p, radius, class, rule));
    }
    dirty
}

/// Writes `new_class(pixel_index)` wherever it returns a class and the rule allows it, inside
/// `bounds`. Only tiles with a changing pixel are snapshotted, so accepting a sparse prediction over
/// a whole frame stays a small undo step. Returns the area that changed.
pub fn paint_pixels(
    labels: &mut Labels,
    gesture: &mut Gesture,
    bounds: PixelRect,
    rule: &PaintRule,
    new_class: impl Fn(usize) -> Option<u8>,
) -> Option<PixelRect> {
    let (w, h) = labels.size();
    let bounds = PixelRect { x0: bounds.x0, y0: bounds.y0, x1: bounds.x1.min(w), y1: bounds.y1.min(h) };
    if bounds.is_empty() {
        return None;
    }
    let stride = w as usize;
    let mut dirty = None;
    for ty in bounds.y0 / TILE..=(bounds.y1 - 1) / TILE {
        for tx in bounds.x0 / TILE..=(bounds.x1 - 1) / TILE {
            let r = PixelRect {
                x0: (tx * TILE).max(bounds.x0),
                y0: (ty * TILE).max(bounds.y0),
                x1: ((tx + 1) * TILE).min(bounds.x1),
                y1: ((ty + 1) * TILE).min(bounds.y1),
            };
            let changes = |labels: &Labels, i: usize| {
                let old = labels.pixels()[i];
                new_class(i).filter(|&c| c != old && rule.allows_at(i, old, c))
            };
            let touched =
                (r.y0..r.y1).any(|y| (r.x0..r.x1).any(|x| changes(labels, y as usize * stride + x as usize).is_some()));
            if !touched {
                continue;
            }
            gesture.touch(labels, r);
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    let i = y as usize * stride + x as usize;
                    if let Some(c) = changes(labels, i) {
                        labels.pixels_mut()[i] = c;
                    }
                }
            }
            dirty = PixelRect::union_opt(dirty, Some(r));
        }
    }
    dirty
}

/// Fills the 4-connected region of equal class around `seed` with `class`, honouring the rule.
/// Returns the area that changed, or `None` when the seed is outside or not allowed to change.
///
/// Diagonal neighbours are not connected, so the fill stops at a diagonal wall; a protected class
/// is never changed.
///
/// ```
/// use rgbt_label::base::raster::Plane;
/// use rgbt_label::edit::gesture::Gesture;
/// use rgbt_label::edit::paint::{PaintRule, flood_fill};
///
/// let mut labels = Plane::from_pixels(4, 3, vec![
///     0, 0, 1, 0,
///     0, 1, 0, 0,
///     1, 0, 0, 2,
/// ]).unwrap();
/// let mut gesture = Gesture::new(&labels);
/// flood_fill(&mut labels, &mut gesture, (0, 0), 3, &PaintRule::default());
/// assert_eq!(labels.pixels(), &[
///     3, 3, 1, 0,
///     3, 1, 0, 0,
///     1, 0, 0, 2,
/// ]);
/// let mut protect = PaintRule::default();
/// protect.protected[2] = true;
/// assert!(flood_fill(&mut labels, &mut gesture, (3, 2), 3, &protect).is_none());
/// ```
pub fn flood_fill(
    labels: &mut Labels,
    gesture: &mut Gesture,
    seed: (u32, u32),
    class: u8,
    rule: &PaintRule,
) -> Option<PixelRect> {
    let (w, h) = labels.size();
    let (sx, sy) = seed;
    if sx >= w || sy >= h {
        return None;
    }
    let target = labels.pixels()[labels.index(sx, sy)];
    if target == class || !rule.allows(target, class) {
        return None;
    }
    // Collect spans first so that only the tiles actually reached are snapshotted.
    let stride = w as usize;
    let mut spans: Vec<(u32, u32, u32)> = Vec::new();
    let mut stack = vec![(sx, sy)];
    let mut bounds: Option<PixelRect> = None;
    {
        let pixels = labels.pixels_mut();
        // Mark visited pixels by temporarily writing `class` (it differs from `target`).
        while let Some((x, y)) = stack.pop() {
            let row = y as usize * stride;
            if pixels[row + x as usize] != target {
                continue;
            }
            let mut x0 = x;
            while x0 > 0 && pixels[row + x0 as usize - 1] == target {
                x0 -= 1;
            }
            let mut x1 = x + 1;
            while x1 < w && pixels[row + x1 as usize] == target {
                x1 += 1;
            }
            pixels[row + x0 as usize..row + x1 as usize].fill(class);
            spans.push((y, x0, x1));
            bounds = PixelRect::union_opt(bounds, Some(PixelRect { x0, y0: y, x1, y1: y + 1 }));
            for ny in [y.wrapping_sub(1), y + 1] {
                if ny >= h {
                    continue;
                }
                let nrow = ny as usize * stride;
                let mut nx = x0;
                while nx < x1 {
                    if pixels[nrow + nx as usize] == target {
                        stack.push((nx, ny));
                        while nx < x1 && pixels[nrow + nx as usize] == target {
                            nx += 1;
                        }
                    } else {
                        nx += 1;
                    }
                }
            }
        }
        // Undo the marking so the gesture snapshots the true "before" pixels.
        for &(y, x0, x1) in &spans {
            let row = y as usize * stride;
            pixels[row + x0 as usize..row + x1 as usize].fill(target);
        }
    }
    let bounds = bounds?;
    for &(y, x0, x1) in &spans {
        gesture.touch(labels, PixelRect { x0, y0: y, x1, y1: y + 1 });
    }
    let pixels = labels.pixels_mut();
    for &(y, x0, x1) in &spans {
        let row = y as usize * stride;
        if rule.mask.is_some() {
            let span = row + x0 as usize..row + x1 as usize;
            for (i, px) in pixels[span.clone()].iter_mut().enumerate() {
                if rule.allows_at(span.start + i, *px, class) {
                    *px = class;
                }
            }
        } else {
            pixels[row + x0 as usize..row + x1 as usize].fill(class);
        }
    }
    Some(bounds)
}

/// Fills the polygon with `vertices` (image coordinates) by the even-odd rule at pixel centres.
pub fn polygon_fill(
    labels: &mut Labels,
    gesture: &mut Gesture,
    vertices: &[(f32, f32)],
    class: u8,
    rule: &PaintRule,
) -> Option<PixelRect> {
    if vertices.len() < 3 {
        return None;
    }
    let (w, h) = labels.size();
    let (mut minx, mut miny, mut maxx, mut maxy) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for &(x, y) in vertices {
        minx = minx.min(x);
        miny = miny.min(y);
        maxx = maxx.max(x);
        maxy = maxy.max(y);
    }
    let rect = PixelRect::clipped(minx, miny, maxx, maxy, w, h)?;
    gesture.touch(labels, rect);
    let stride = w as usize;
    let pixels = labels.pixels_mut();
    let mut crossings: Vec<f32> = Vec::with_capacity(vertices.len());
    for y in rect.y0..rect.y1 {
        let yc = y as f32 + 0.5;
        crossings.clear();
        for i in 0..vertices.len() {
            let (ax, ay) = vertices[i];
            let (bx, by) = vertices[(i + 1) % vertices.len()];
            // Half-open rule so a vertex exactly on a scanline is counted once.
            if (ay <= yc) != (by <= yc) {
                crossings.push(ax + (yc - ay) / (by - ay) * (bx - ax));
            }
        }
        crossings.sort_by(f32::total_cmp);
        for pair in crossings.chunks_exact(2) {
            let xa = (pair[0] - 0.5).ceil().max(rect.x0 as f32) as i64;
            // A centre exactly on the right edge is outside, so that adjacent polygons never overlap.
            let xb = ((pair[1] - 0.5).ceil() - 1.0).min(rect.x1 as f32 - 1.0) as i64;
            for x in xa..=xb {
                let i = y as usize * stride + x as usize;
                if rule.allows_at(i, pixels[i], class) {
                    pixels[i] = class;
                }
            }
        }
    }
    Some(rect)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::raster::Plane;
    use crate::edit::gesture::Edit;
    use proptest::prelude::*;

    fn labels(rows: &[&str]) -> Labels {
        let h = rows.len() as u32;
        let w = rows[0].len() as u32;
        let px = rows.iter().flat_map(|r| r.bytes().map(|b| b - b'0')).collect();
        Plane::from_pixels(w, h, px).unwrap()
    }

    fn render(l: &Labels) -> Vec<String> {
        (0..l.height()).map(|y| l.row(y).iter().map(|v| (b'0' + v) as char).collect()).collect()
    }

    #[test]
    fn dab_paints_a_disc_and_respects_preserve() {
        let mut l = labels(&["00000", "00000", "00200", "00000", "00000"]);
        let before = l.clone();
        let mut g = Gesture::new(&l);
        let rule = PaintRule { mode: PaintMode::Preserve, ..Default::default() };
        brush_dab(&mut l, &mut g, (2.5, 2.5), 1.5, 1, &rule);
        assert_eq!(render(&l), ["00000", "01110", "01210", "01110", "00000"]);
        let edit = g.finish(&l).unwrap();
        edit.undo(&mut l);
        assert_eq!(l, before);
    }

    #[test]
    fn eraser_ignores_preserve_but_not_protection() {
        let mut l = labels(&["1122"]);
        let mut rule = PaintRule { mode: PaintMode::Preserve, ..Default::default() };
        rule.protected[2] = true;
        let mut g = Gesture::new(&l);
        brush_segment(&mut l, &mut g, (0.5, 0.5), (3.5, 0.5), 0.5, 0, &rule);
        assert_eq!(render(&l), ["0022"]);
    }

    #[test]
    fn fill_is_four_connected() {
        let mut l = labels(&["0010", "0101", "1000", "0010"]);
        let mut g = Gesture::new(&l);
        let rect = flood_fill(&mut l, &mut g, (0, 0), 3, &PaintRule::default()).unwrap();
        assert_eq!(render(&l), ["3310", "3101", "1000", "0010"]);
        assert_eq!(rect, PixelRect { x0: 0, y0: 0, x1: 2, y1: 2 });
        let mut g = Gesture::new(&l);
        flood_fill(&mut l, &mut g, (2, 2), 2, &PaintRule::default()).unwrap();
        assert_eq!(render(&l), ["3310", "3121", "1222", "2212"]);
    }

    #[test]
    fn fill_of_protected_seed_does_nothing() {
        let mut l = labels(&["000", "000"]);
        let mut rule = PaintRule::default();
        rule.protected[0] = true;
        let mut g = Gesture::new(&l);
        assert!(flood_fill(&mut l, &mut g, (1, 1), 2, &rule).is_none());
        assert!(g.finish(&l).is_none());
    }

    #[test]
    fn polygon_fills_pixel_centres_inside() {
        let mut l = labels(&["00000", "00000", "00000", "00000"]);
        let mut g = Gesture::new(&l);
        polygon_fill(&mut l, &mut g, &[(1.0, 1.0), (4.0, 1.0), (4.0, 3.0), (1.0, 3.0)], 4, &PaintRule::default());
        assert_eq!(render(&l), ["00000", "04440", "04440", "00000"]);
        let mut l2 = labels(&["00000", "00000", "00000", "00000", "00000"]);
        let mut g = Gesture::new(&l2);
        polygon_fill(&mut l2, &mut g, &[(0.0, 0.0), (5.0, 0.0), (0.0, 5.0)], 1, &PaintRule::default());
        assert_eq!(render(&l2), ["11110", "11100", "11000", "10000", "00000"]);
    }

    #[test]
    fn edit_keeps_only_changed_tiles() {
        let mut l = Plane::filled(300, 200, 0u8);
        let mut g = Gesture::new(&l);
        brush_dab(&mut l, &mut g, (10.0, 10.0), 3.0, 1, &PaintRule::default());
        // A dab in a region already of that class changes nothing.
        brush_dab(&mut l, &mut g, (10.0, 10.0), 3.0, 1, &PaintRule::default());
        let edit = g.finish(&l).unwrap();
        assert_eq!(edit.tile_count(), 1);
        assert_eq!(edit.bounds(), PixelRect { x0: 0, y0: 0, x1: 64, y1: 64 });
    }

    #[derive(Debug, Clone)]
    enum Op {
        Stroke(Vec<(f32, f32)>, f32, u8),
        Fill(u32, u32, u8),
        Polygon(Vec<(f32, f32)>, u8),
    }

    fn op() -> impl Strategy<Value = Op> {
        let pt = (-10.0f32..150.0, -10.0f32..110.0);
        prop_oneof![
            (prop::collection::vec(pt.clone(), 1..6), 0.5f32..20.0, 0u8..5).prop_map(|(p, r, c)| Op::Stroke(p, r, c)),
            (0u32..140, 0u32..100, 0u8..5).prop_map(|(x, y, c)| Op::Fill(x, y, c)),
            (prop::collection::vec(pt, 3..7), 0u8..5).prop_map(|(p, c)| Op::Polygon(p, c)),
        ]
    }

    fn apply(l: &mut Labels, op: &Op, rule: &PaintRule) -> Option<Edit> {
        let mut g = Gesture::new(l);
        match op {
            Op::Stroke(pts, r, c) => {
                brush_dab(l, &mut g, pts[0], *r, *c, rule);
                for w in pts.windows(2) {
                    brush_segment(l, &mut g, w[0], w[1], *r, *c, rule);
                }
            }
            Op::Fill(x, y, c) => {
                flood_fill(l, &mut g, (*x, *y), *c, rule);
            }
            Op::Polygon(p, c) => {
                polygon_fill(l, &mut g, p, *c, rule);
            }
        }
        g.finish(l)
    }

    proptest! {
        #[test]
        fn undo_of_apply_restores_exactly(ops in prop::collection::vec(op(), 1..12), preserve: bool, protect in 0u8..6) {
            let mut rule = PaintRule { mode: if preserve { PaintMode::Preserve } else { PaintMode::Overwrite }, ..Default::default() };
            if protect < 5 { rule.protected[protect as usize] = true; }
            let mut l = Plane::filled(140, 100, 0u8);
            let mut snapshots = vec![l.clone()];
            let mut edits = Vec::new();
            for op in &ops {
                let before = l.clone();
                if let Some(e) = apply(&mut l, op, &rule) {
                    // Protected pixels never change.
                    for (a, b) in before.pixels().iter().zip(l.pixels()) {
                        if rule.protected[*a as usize] { prop_assert_eq!(a, b); }
                    }
                    let after = l.clone();
                    e.undo(&mut l);
                    prop_assert_eq!(&l, &before);
                    e.redo(&mut l);
                    prop_assert_eq!(&l, &after);
                    edits.push(e);
                    snapshots.push(l.clone());
                } else {
                    prop_assert_eq!(&l, &before);
                }
            }
            for e in edits.iter().rev() {
                snapshots.pop();
                e.undo(&mut l);
                prop_assert_eq!(&l, snapshots.last().unwrap());
            }
            prop_assert!(l.pixels().iter().all(|&v| v == 0));
        }
    }
}
