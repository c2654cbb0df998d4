//! NumPy `.npy` (format 1.0) for float32 planes: what `np.load` reads, written atomically.

use std::path::Path;

use crate::base::raster::{self, Plane, RasterError};

/// The `.npy` bytes of `plane` (float32, little-endian, C order, shape (height, width)).
pub fn f32_bytes(plane: &Plane<f32>) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}", plane.height(), plane.width());
    // Magic (6) + version (2) + header length (2) + header, padded with spaces to a multiple of
    // 64 and ended by a newline.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + plane.pixels().len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in plane.pixels() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes `plane` as a float32 `.npy` file, atomically.
pub fn write_f32(path: &Path, plane: &Plane<f32>) -> Result<(), RasterError> {
    raster::write_file_atomic(path, &f32_bytes(plane))
        .map_err(|source| RasterError::Write { path: path.to_owned(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_is_numpys_and_aligned() {
        let plane = Plane::from_pixels(3, 2, vec![0.0, 1.5, -2.0, f32::NAN, 4.0, 5.0]).unwrap();
        let bytes = f32_bytes(&plane);
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(
            header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }") && header.ends_with('\n')
        );
        assert_eq!(bytes.len(), 10 + len + 6 * 4);
        assert_eq!(f32::from_le_bytes(bytes[10 + len + 4..10 + len + 8].try_into().unwrap()), 1.5);
    }
}
