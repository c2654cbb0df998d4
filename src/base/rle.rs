//! COCO run-length encoding of binary masks, exactly as pycocotools' `maskApi.c` does it: runs over
//! the mask in column-major order starting with a background run, the compressed string form
//! (6-bit groups offset by 48, each count after the second stored as its difference to the count
//! two before), and `area` / `bbox` as `rleArea` / `rleToBbox` compute them. Decoding checks what
//! pycocotools does not: that the runs cover exactly `height x width` pixels.

/// Why an RLE cannot be decoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RleError {
    /// A character outside the encoding's range `'0'..='o'`.
    #[error("character {0:?} at {1} is not in the RLE alphabet ('0'..'o')")]
    BadChar(char, usize),
    /// The string ends inside a count.
    #[error("the RLE string ends inside a count")]
    Truncated,
    /// A count is negative or too large once the deltas are undone.
    #[error("count {0} is out of range")]
    BadCount(usize),
    /// The runs do not cover the mask.
    #[error("the runs cover {got} pixels, but the mask is {height}x{width} = {want}")]
    WrongTotal {
        /// Sum of the counts.
        got: u64,
        /// Height x width.
        want: u64,
        /// Mask height.
        height: u32,
        /// Mask width.
        width: u32,
    },
}

/// Run lengths of `mask` (row-major, `width x height`, true = set) in COCO's column-major order,
/// starting with the (possibly empty) background run.
pub fn encode(mask: &[bool], width: u32, height: u32) -> Vec<u32> {
    let (w, h) = (width as usize, height as usize);
    let mut counts = Vec::new();
    let (mut current, mut run) = (false, 0u32);
    for x in 0..w {
        for y in 0..h {
            let v = mask.get(y * w + x).copied().unwrap_or(false);
            if v != current {
                counts.push(run);
                current = v;
                run = 0;
            }
            run += 1;
        }
    }
    counts.push(run);
    counts
}

/// The row-major mask of `counts` (column-major runs starting with background).
pub fn decode(counts: &[u32], width: u32, height: u32) -> Result<Vec<bool>, RleError> {
    let want = width as u64 * height as u64;
    let got: u64 = counts.iter().map(|&c| c as u64).sum();
    if got != want {
        return Err(RleError::WrongTotal { got, want, height, width });
    }
    let (w, h) = (width as usize, height as usize);
    let mut mask = vec![false; w * h];
    let mut at = 0usize;
    for (i, &c) in counts.iter().enumerate() {
        if i % 2 == 1 {
            for k in at..at + c as usize {
                let (x, y) = (k / h.max(1), k % h.max(1));
                mask[y * w + x] = true;
            }
        }
        at += c as usize;
    }
    Ok(mask)
}

/// Run lengths of the pixels inside `bbox` (`[x0, y0, x1, y1]`, inclusive) for which `set(x, y)`
/// holds, for a `width x height` image: [`encode`] of a mask that is empty outside the box, touching
/// only the box (one object of a large frame costs its box, not the frame).
pub fn encode_box(width: u32, height: u32, bbox: [u32; 4], mut set: impl FnMut(u32, u32) -> bool) -> Vec<u32> {
    let h = height as u64;
    let mut counts: Vec<u32> = Vec::new();
    let (mut current, mut run) = (false, 0u64);
    let push = |value: bool, n: u64, counts: &mut Vec<u32>, current: &mut bool, run: &mut u64| {
        if n == 0 {
            return;
        }
        if value != *current {
            counts.push(*run as u32);
            *current = value;
            *run = 0;
        }
        *run += n;
    };
    let [x0, y0, x1, y1] = bbox;
    push(false, x0 as u64 * h + y0 as u64, &mut counts, &mut current, &mut run);
    for x in x0..=x1.min(width.saturating_sub(1)) {
        if x > x0 {
            push(false, y0 as u64 + (h - 1 - y1 as u64), &mut counts, &mut current, &mut run);
        }
        for y in y0..=y1.min(height.saturating_sub(1)) {
            push(set(x, y), 1, &mut counts, &mut current, &mut run);
        }
    }
    push(false, (h - 1 - y1 as u64) + (width as u64 - 1 - x1 as u64) * h, &mut counts, &mut current, &mut run);
    counts.push(run as u32);
    counts
}

/// `counts` with empty runs after the first merged away (two RLEs of one mask compare equal).
pub fn canonical(counts: &[u32]) -> Vec<u32> {
    let mut out: Vec<u32> = Vec::with_capacity(counts.len());
    let mut pending_merge = false;
    for (i, &c) in counts.iter().enumerate() {
        if i > 0 && c == 0 {
            pending_merge = !pending_merge;
            continue;
        }
        if pending_merge {
            if let Some(last) = out.last_mut() {
                *last += c;
            }
            pending_merge = false;
        } else {
            out.push(c);
        }
    }
    out
}

/// Calls `paint(x, y)` for every set pixel of `counts` (checked to cover `width x height`), column
/// by column: no full-size mask is built.
pub fn for_each_set(counts: &[u32], width: u32, height: u32, mut paint: impl FnMut(u32, u32)) -> Result<(), RleError> {
    let want = width as u64 * height as u64;
    let got: u64 = counts.iter().map(|&c| c as u64).sum();
    if got != want {
        return Err(RleError::WrongTotal { got, want, height, width });
    }
    let h = height.max(1) as u64;
    let mut at = 0u64;
    for (i, &c) in counts.iter().enumerate() {
        if i % 2 == 1 {
            // A run, split at column ends: one division per column, not per pixel.
            let (mut start, end) = (at, at + c as u64);
            while start < end {
                let x = start / h;
                let column_end = end.min((x + 1) * h);
                for y in (start - x * h)..(column_end - x * h) {
                    paint(x as u32, y as u32);
                }
                start = column_end;
            }
        }
        at += c as u64;
    }
    Ok(())
}

/// The compressed string of `counts` (`rleToString`).
pub fn to_string(counts: &[u32]) -> String {
    let mut out = String::new();
    for (i, &c) in counts.iter().enumerate() {
        let mut x = c as i64 - if i > 2 { counts[i - 2] as i64 } else { 0 };
        loop {
            let mut ch = (x & 0x1f) as u8;
            x >>= 5;
            let more = if ch & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                ch |= 0x20;
            }
            out.push((ch + 48) as char);
            if !more {
                break;
            }
        }
    }
    out
}

/// The counts of a compressed string (`rleFrString`), each checked to be a valid run length.
pub fn from_string(s: &str) -> Result<Vec<u32>, RleError> {
    let bytes = s.as_bytes();
    let mut counts: Vec<u32> = Vec::new();
    let mut p = 0;
    while p < bytes.len() {
        let (mut x, mut k) = (0i64, 0u32);
        loop {
            let b = *bytes.get(p).ok_or(RleError::Truncated)?;
            if !(48..=111).contains(&b) {
                return Err(RleError::BadChar(b as char, p));
            }
            let c = (b - 48) as i64;
            // 64-bit counts hold at most 13 groups; more is a hostile string.
            if k >= 13 {
                return Err(RleError::BadCount(counts.len()));
            }
            x |= (c & 0x1f) << (5 * k);
            p += 1;
            k += 1;
            if c & 0x20 == 0 {
                if c & 0x10 != 0 && k < 13 {
                    x |= -1i64 << (5 * k);
                }
                break;
            }
        }
        let m = counts.len();
        if m > 2 {
            x += counts[m - 2] as i64;
        }
        counts.push(u32::try_from(x).map_err(|_| RleError::BadCount(m))?);
    }
    Ok(counts)
}

/// Set pixels (`rleArea`: the sum of the odd runs).
pub fn area(counts: &[u32]) -> u64 {
    counts.iter().skip(1).step_by(2).map(|&c| c as u64).sum()
}

/// `[x, y, width, height]` of the set pixels as `rleToBbox` computes it (`[0, 0, 0, 0]` when none).
pub fn bbox(counts: &[u32], height: u32) -> [f64; 4] {
    let h = height.max(1) as u64;
    let m = counts.len() / 2 * 2;
    if m == 0 {
        return [0.0; 4];
    }
    let (mut xs, mut ys, mut xe, mut ye) = (u64::MAX, u64::MAX, 0u64, 0u64);
    let (mut cc, mut any) = (0u64, false);
    for (j, &c) in counts.iter().take(m).enumerate() {
        let start = cc;
        cc += c as u64;
        if j % 2 == 0 || c == 0 {
            continue;
        }
        any = true;
        let (x_start, y_start) = (start / h, start % h);
        let (x_end, y_end) = ((cc - 1) / h, (cc - 1) % h);
        xs = xs.min(x_start);
        xe = xe.max(x_end);
        if x_start < x_end {
            ys = 0;
            ye = h - 1;
        } else {
            ys = ys.min(y_start);
            ye = ye.max(y_end);
        }
    }
    if !any {
        return [0.0; 4];
    }
    [xs as f64, ys as f64, (xe - xs + 1) as f64, (ye - ys + 1) as f64]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_encoding_equals_full_encoding_and_canonical_merges_empty_runs() {
        let (w, h) = (7u32, 5u32);
        let mask: Vec<bool> =
            (0..w * h).map(|i| (i % w) >= 2 && (i % w) <= 4 && (i / w) >= 1 && (i / w) <= 3 && i % 3 != 0).collect();
        let full = encode(&mask, w, h);
        let boxed = encode_box(w, h, [2, 1, 4, 3], |x, y| mask[(y * w + x) as usize]);
        assert_eq!(full, boxed);
        let corner = encode_box(3, 2, [0, 0, 2, 1], |_, _| true);
        assert_eq!(corner, [0, 6]);
        assert_eq!(canonical(&[3, 0, 2, 4]), [5, 4]);
        assert_eq!(canonical(&[0, 4, 2]), [0, 4, 2]);
        let mut seen = Vec::new();
        for_each_set(&full, w, h, |x, y| seen.push((x, y))).unwrap();
        assert_eq!(seen.len() as u64, area(&full));
        assert!(for_each_set(&[3], w, h, |_, _| {}).is_err());
    }
    use proptest::prelude::*;

    /// A 5-wide, 4-high mask with rows 1..=2 and columns 1..=3 set.
    fn block() -> Vec<bool> {
        (0..4).flat_map(|y| (0..5).map(move |x| (1..=2).contains(&y) && (1..=3).contains(&x))).collect()
    }

    #[test]
    fn pycocotools_examples_are_reproduced() {
        // Counts, string, area and bbox as pycocotools 2.0.11 gives them for the same masks.
        let counts = encode(&block(), 5, 4);
        assert_eq!(counts, [5, 2, 2, 2, 2, 2, 5]);
        assert_eq!(to_string(&counts), "5220003");
        assert_eq!(area(&counts), 6);
        assert_eq!(bbox(&counts, 4), [1.0, 1.0, 3.0, 2.0]);
        assert_eq!(to_string(&[1000, 1]), "Xo01");
        assert_eq!(to_string(&[1, 4, 1, 1, 5]), "141M4");
        assert_eq!(to_string(&encode(&[true; 9], 3, 3)), "09");
        assert_eq!(to_string(&encode(&[false; 9], 3, 3)), "9");
        assert_eq!(bbox(&[9], 3), [0.0; 4]);
        assert_eq!(from_string("141M4").unwrap(), [1, 4, 1, 1, 5]);
        assert_eq!(decode(&counts, 5, 4).unwrap(), block());
        // 7x5, pixel i set when 7i % 3 == 0: pycocotools gives this string, area 12, bbox [0,0,7,5].
        let mask: Vec<bool> = (0..35).map(|i: u32| (i * 7).is_multiple_of(3)).collect();
        let counts = encode(&mask, 7, 5);
        assert_eq!(to_string(&counts), "01201000O10O1000O10OO");
        assert_eq!((area(&counts), bbox(&counts, 5)), (12, [0.0, 0.0, 7.0, 5.0]));
        // 300x200: a 200x160 block and a full-width band; pycocotools' string is 610 characters,
        // 591 of them '0', starting "T3:n5" and ending "lL"; area 33000, bbox [0, 20, 300, 160].
        let mask: Vec<bool> = (0..200 * 300)
            .map(|i| {
                let (x, y) = (i % 300, i / 300);
                ((20..180).contains(&y) && (50..250).contains(&x)) || (100..110).contains(&y)
            })
            .collect();
        let counts = encode(&mask, 300, 200);
        let s = to_string(&counts);
        assert_eq!((s.len(), s.matches('0').count()), (610, 591));
        assert!(s.starts_with("T3:n5") && s.ends_with("lL") && s.contains("`Mf4jM") && s.contains("`2ZKV2"), "{s}");
        assert_eq!((area(&counts), bbox(&counts, 200)), (33000, [0.0, 20.0, 300.0, 160.0]));
        assert_eq!(from_string(&s).unwrap(), counts);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert_eq!(
            decode(&[5, 2], 5, 4).unwrap_err(),
            RleError::WrongTotal { got: 7, want: 20, height: 4, width: 5 },
            "pycocotools leaves such a tail uninitialised; here it is refused"
        );
        assert!(matches!(from_string("5~"), Err(RleError::BadChar('~', 1))));
        assert_eq!(from_string("X"), Err(RleError::Truncated));
        assert!(from_string("M").is_err(), "a negative first count");
        assert!(from_string("oooooooooooooooo0").is_err(), "more groups than a count can hold");
    }

    proptest! {
        #[test]
        fn masks_round_trip_and_area_and_bbox_agree_with_the_pixels(
            w in 1u32..12, h in 1u32..12, seed in any::<u64>()
        ) {
            let mask: Vec<bool> = (0..w * h).map(|i| (seed.rotate_left(i % 64) ^ (i as u64 * 0x9E37)).is_multiple_of(3)).collect();
            let counts = encode(&mask, w, h);
            prop_assert_eq!(counts.iter().map(|&c| c as u64).sum::<u64>(), (w * h) as u64);
            prop_assert_eq!(from_string(&to_string(&counts)).unwrap(), counts.clone());
            prop_assert_eq!(decode(&counts, w, h).unwrap(), mask.clone());
            prop_assert_eq!(area(&counts), mask.iter().filter(|&&m| m).count() as u64);
            let set: Vec<(u32, u32)> = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).filter(|&(x, y)| mask[(y * w + x) as usize]).collect();
            let b = bbox(&counts, h);
            if set.is_empty() {
                prop_assert_eq!(b, [0.0; 4]);
            } else {
                let (x0, x1) = (set.iter().map(|p| p.0).min().unwrap(), set.iter().map(|p| p.0).max().unwrap());
                prop_assert_eq!((b[0], b[2]), (x0 as f64, (x1 - x0 + 1) as f64));
                // pycocotools widens the rows to the whole height when a run crosses a column.
                let (y0, y1) = (set.iter().map(|p| p.1).min().unwrap(), set.iter().map(|p| p.1).max().unwrap());
                prop_assert!(b[1] <= y0 as f64 && b[1] + b[3] >= (y1 + 1) as f64);
            }
        }
    }
}
