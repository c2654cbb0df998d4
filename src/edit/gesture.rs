//! How edits are recorded: a [`Gesture`] snapshots each 64x64 tile of the label map before an
//! operation first changes it, and finishes into an [`Edit`] holding only the tiles whose bytes
//! changed, before and after. Undo writes the "before" tiles back: exact, and cheap in memory.

use crate::base::raster::{Labels, PixelRect};

/// Side of the square tiles that edits are recorded in.
pub const TILE: u32 = 64;

/// One tile's pixels before and after an edit.
#[derive(Clone, Debug)]
struct TileDiff {
    rect: PixelRect,
    before: Box<[u8]>,
    after: Box<[u8]>,
}

/// A finished, undoable change to a label map.
#[derive(Clone, Debug)]
pub struct Edit {
    tiles: Vec<TileDiff>,
    bounds: PixelRect,
}

impl Edit {
    /// Bytes of memory the edit holds.
    pub fn bytes(&self) -> usize {
        self.tiles.iter().map(|t| t.before.len() + t.after.len()).sum::<usize>() + std::mem::size_of::<Self>()
    }

    /// The rectangle holding every changed pixel.
    pub fn bounds(&self) -> PixelRect {
        self.bounds
    }

    /// Number of changed tiles.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }

    /// Restores the pixels as they were before the edit; returns the area to redraw.
    pub fn undo(&self, labels: &mut Labels) -> PixelRect {
        for t in &self.tiles {
            write_tile(labels, t.rect, &t.before);
        }
        self.bounds
    }

    /// Applies the edit again; returns the area to redraw.
    pub fn redo(&self, labels: &mut Labels) -> PixelRect {
        for t in &self.tiles {
            write_tile(labels, t.rect, &t.after);
        }
        self.bounds
    }
}

fn tile_rect(labels: &Labels, index: usize) -> PixelRect {
    let tiles_x = labels.width().div_ceil(TILE);
    let tx = index as u32 % tiles_x;
    let ty = index as u32 / tiles_x;
    PixelRect {
        x0: tx * TILE,
        y0: ty * TILE,
        x1: ((tx + 1) * TILE).min(labels.width()),
        y1: ((ty + 1) * TILE).min(labels.height()),
    }
}

fn read_tile(labels: &Labels, r: PixelRect) -> Box<[u8]> {
    let mut out = Vec::with_capacity((r.width() * r.height()) as usize);
    for y in r.y0..r.y1 {
        out.extend_from_slice(&labels.row(y)[r.x0 as usize..r.x1 as usize]);
    }
    out.into_boxed_slice()
}

fn write_tile(labels: &mut Labels, r: PixelRect, data: &[u8]) {
    let w = r.width() as usize;
    let stride = labels.width() as usize;
    let pixels = labels.pixels_mut();
    for (row, y) in (r.y0..r.y1).enumerate() {
        let start = y as usize * stride + r.x0 as usize;
        pixels[start..start + w].copy_from_slice(&data[row * w..(row + 1) * w]);
    }
}

/// An edit in progress, from pointer press to release (or one fill, one polygon).
#[derive(Debug)]
pub struct Gesture {
    before: Vec<Option<Box<[u8]>>>,
    tiles_x: u32,
    bounds: Option<PixelRect>,
}

impl Gesture {
    /// Starts a gesture on a label map of this size.
    pub fn new(labels: &Labels) -> Self {
        let tiles_x = labels.width().div_ceil(TILE);
        let tiles_y = labels.height().div_ceil(TILE);
        Self { before: vec![None; (tiles_x * tiles_y) as usize], tiles_x, bounds: None }
    }

    /// Snapshots every tile overlapping `r` that has not been snapshotted yet. Must run before any
    /// pixel in `r` changes.
    pub(super) fn touch(&mut self, labels: &Labels, r: PixelRect) {
        if r.is_empty() {
            return;
        }
        for ty in r.y0 / TILE..=(r.y1 - 1) / TILE {
            for tx in r.x0 / TILE..=(r.x1 - 1) / TILE {
                let index = (ty * self.tiles_x + tx) as usize;
                if self.before[index].is_none() {
                    self.before[index] = Some(read_tile(labels, tile_rect(labels, index)));
                }
            }
        }
        self.bounds = PixelRect::union_opt(self.bounds, Some(r));
    }

    /// True when no operation has touched any pixel yet.
    pub fn is_empty(&self) -> bool {
        self.bounds.is_none()
    }

    /// Ends the gesture. Returns `None` when no pixel actually changed.
    pub fn finish(self, labels: &Labels) -> Option<Edit> {
        let mut tiles = Vec::new();
        let mut bounds: Option<PixelRect> = None;
        for (index, before) in self.before.into_iter().enumerate() {
            let Some(before) = before else { continue };
            let rect = tile_rect(labels, index);
            let after = read_tile(labels, rect);
            if after != before {
                bounds = PixelRect::union_opt(bounds, Some(rect));
                tiles.push(TileDiff { rect, before, after });
            }
        }
        bounds.map(|bounds| Edit { tiles, bounds })
    }
}
