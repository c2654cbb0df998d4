//! Separable Gaussian smoothing on float planes (mirrored borders, as SciPy's `mirror` mode),
//! shared by the pixel classifier's features and the calibration's synthetic captures.

use rayon::prelude::*;

use crate::base::raster::Plane;

/// Normalised Gaussian weights for `sigma`, radius `ceil(3 sigma)` (at least 1).
pub fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil().max(1.0) as i32;
    let mut k: Vec<f32> = (-radius..=radius).map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// Mirror index into `0..n` (reflect without repeating the edge pixel, as SciPy's `mirror`).
#[inline]
pub fn mirror(i: isize, n: isize) -> usize {
    if n == 1 {
        return 0;
    }
    let period = 2 * (n - 1);
    let mut m = i.rem_euclid(period);
    if m >= n {
        m = period - m;
    }
    m as usize
}

/// Separable Gaussian blur with mirrored borders.
pub fn gaussian_blur(src: &Plane<f32>, sigma: f32) -> Plane<f32> {
    let (w, h) = (src.width() as usize, src.height() as usize);
    let k = gaussian_kernel(sigma);
    let r = k.len() / 2;
    let mut tmp = vec![0f32; w * h];
    // Horizontal pass: pad each row, then accumulate one tap at a time (vectorises as an axpy).
    tmp.par_chunks_mut(w).zip(src.pixels().par_chunks(w)).for_each(|(out, row)| {
        let padded: Vec<f32> = (0..w + 2 * r).map(|i| row[mirror(i as isize - r as isize, w as isize)]).collect();
        for (j, &kj) in k.iter().enumerate() {
            for (o, &p) in out.iter_mut().zip(&padded[j..j + w]) {
                *o += kj * p;
            }
        }
    });
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (j, &kj) in k.iter().enumerate() {
            let sy = mirror(y as isize + j as isize - r as isize, h as isize);
            for (o, &p) in row.iter_mut().zip(&tmp[sy * w..(sy + 1) * w]) {
                *o += kj * p;
            }
        }
    });
    Plane::from_pixels(w as u32, h as u32, out).unwrap_or_else(|| Plane::filled(w as u32, h as u32, 0.0))
}
