//! Instances from a semantic label map: the 8-connected components of each class, in the order of
//! their first pixel (rows top to bottom, left to right), as CVAT's `SegmentationObject`, COCO and
//! labelme want one object per connected piece.

use crate::base::raster::{Labels, Plane};

/// One connected piece of one class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Instance {
    /// Its class id.
    pub class: u8,
    /// Inclusive pixel box `[x0, y0, x1, y1]`.
    pub bbox: [u32; 4],
    /// Pixel count.
    pub area: u64,
}

/// The components of a label map: `ids` holds `k` for pixels of `list[k - 1]`, 0 elsewhere.
#[derive(Clone, Debug)]
pub struct Instances {
    /// Instance number per pixel (0 = none).
    pub ids: Plane<u32>,
    /// The instances, numbered from 1.
    pub list: Vec<Instance>,
}

/// Labels the 8-connected components of every class except `skip` (the background id).
pub fn components(labels: &Labels, skip: Option<u8>) -> Instances {
    let (w, h) = labels.size();
    let px = labels.pixels();
    let mut ids = vec![0u32; px.len()];
    let mut list = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    for start in 0..px.len() {
        let class = px[start];
        if ids[start] != 0 || Some(class) == skip {
            continue;
        }
        let number = list.len() as u32 + 1;
        let (sx, sy) = ((start % w as usize) as u32, (start / w as usize) as u32);
        let mut inst = Instance { class, bbox: [sx, sy, sx, sy], area: 0 };
        ids[start] = number;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let (x, y) = ((i % w as usize) as i64, (i / w as usize) as i64);
            inst.area += 1;
            let b = &mut inst.bbox;
            b[0] = b[0].min(x as u32);
            b[1] = b[1].min(y as u32);
            b[2] = b[2].max(x as u32);
            b[3] = b[3].max(y as u32);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w as usize + nx as usize;
                    if ids[j] == 0 && px[j] == class {
                        ids[j] = number;
                        stack.push(j);
                    }
                }
            }
        }
        list.push(inst);
    }
    Instances { ids: Plane::from_pixels(w, h, ids).unwrap_or_else(|| Plane::filled(w, h, 0)), list }
}

/// CVAT's / Pascal VOC's colour for instance (or class) index `i`: bits 0, 1, 2 of `i` go to the top
/// bit of R, G, B, bits 3, 4, 5 to the next bit, and so on.
pub fn voc_color(mut i: u32) -> [u8; 3] {
    let mut c = [0u8; 3];
    for shift in (0..8).rev() {
        c[0] |= ((i & 1) << shift) as u8;
        c[1] |= (((i >> 1) & 1) << shift) as u8;
        c[2] |= (((i >> 2) & 1) << shift) as u8;
        i >>= 3;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_pixels_are_one_instance_and_classes_split() {
        let px = vec![
            1, 0, 0, 2, //
            0, 1, 0, 2, //
            0, 0, 0, 0, //
            1, 1, 0, 1, //
        ];
        let labels = Plane::from_pixels(4, 4, px).unwrap();
        let inst = components(&labels, Some(0));
        let summary: Vec<(u8, [u32; 4], u64)> = inst.list.iter().map(|i| (i.class, i.bbox, i.area)).collect();
        assert_eq!(summary, [(1, [0, 0, 1, 1], 2), (2, [3, 0, 3, 1], 2), (1, [0, 3, 1, 3], 2), (1, [3, 3, 3, 3], 1)]);
        assert_eq!(inst.ids.pixels()[5], 1);
        assert_eq!(inst.ids.pixels()[15], 4);
    }

    #[test]
    fn voc_palette_matches_the_reference_values() {
        let want = [
            [0, 0, 0],
            [128, 0, 0],
            [0, 128, 0],
            [128, 128, 0],
            [0, 0, 128],
            [128, 0, 128],
            [0, 128, 128],
            [128, 128, 128],
            [64, 0, 0],
            [192, 0, 0],
        ];
        for (i, c) in want.iter().enumerate() {
            assert_eq!(voc_color(i as u32), *c, "{i}");
        }
    }
}
