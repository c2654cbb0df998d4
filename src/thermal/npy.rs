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

/// Reads a float32 2-D `.npy` file (format 1.x or 2.x, little-endian, C order) of at most
/// `max_values` values: `(height, width, values)`. Anything else is an error naming the file.
pub fn read_f32(path: &Path, max_values: usize) -> Result<(usize, usize, Vec<f32>), RasterError> {
    let fail = |message: String| RasterError::Decode { path: path.to_owned(), message };
    let limit = 128 + (max_values as u64) * 4 + 65_536;
    let bytes = crate::base::files::read_bounded(path, limit)
        .map_err(|source| RasterError::Io { path: path.to_owned(), source })?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(fail("not a NumPy .npy file".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(fail(format!("unsupported .npy version {v}"))),
    };
    let header = bytes.get(start..start + header_len).ok_or_else(|| fail("the header is truncated".into()))?;
    let header = String::from_utf8_lossy(header);
    if !header.contains("'descr': '<f4'") {
        return Err(fail(format!("expected little-endian float32 ('<f4'), the header says {}", header.trim())));
    }
    if header.contains("'fortran_order': True") {
        return Err(fail("Fortran-ordered arrays are not read; save with np.save of a C-ordered array".into()));
    }
    let shape = header
        .split("'shape': (")
        .nth(1)
        .and_then(|rest| rest.split(')').next())
        .ok_or_else(|| fail("the header has no shape".into()))?;
    let dims: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.parse().map_err(|_| d))
        .collect::<Result<_, _>>()
        .map_err(|d| fail(format!("bad dimension {d:?} in the shape")))?;
    let (h, w) = match dims.as_slice() {
        [h, w] => (*h, *w),
        [1, 1, h, w] | [1, h, w] => (*h, *w),
        _ => return Err(fail(format!("expected a 2-D array, the shape is ({shape})"))),
    };
    let count = h.checked_mul(w).filter(|&n| n <= max_values).ok_or_else(|| fail(format!("{h} x {w} is too large")))?;
    let data = &bytes[start + header_len..];
    if data.len() != count * 4 {
        return Err(fail(format!("{h} x {w} needs {} bytes of data, the file has {}", count * 4, data.len())));
    }
    Ok((h, w, data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_is_written_reads_back_and_bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let plane = Plane::from_pixels(3, 2, vec![0.0, 1.5, -2.0, 7.0, 4.0, 5.0]).unwrap();
        write_f32(&path, &plane).unwrap();
        assert_eq!(read_f32(&path, 100).unwrap(), (2, 3, plane.pixels().to_vec()));
        let e = read_f32(&path, 5).unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains("too large"), "{e}");
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.pop();
        std::fs::write(&path, &bytes).unwrap();
        assert!(read_f32(&path, 100).unwrap_err().to_string().contains("needs 24 bytes"));
        std::fs::write(&path, b"not numpy").unwrap();
        assert!(read_f32(&path, 100).unwrap_err().to_string().contains("not a NumPy"));
    }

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
