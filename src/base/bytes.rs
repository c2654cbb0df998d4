//! A bounds-checked little-endian reader over a byte slice, for the binary formats read here
//! (`.rgbtrf` model files, PyTorch pickles): every read checks what remains first, so damaged or
//! hostile input is an error, never a panic or an allocation the input cannot back.

/// Reads little-endian values from a byte slice, front to back.
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> ByteReader<'a> {
    /// A reader at `start` (clamped to the end).
    pub fn new(bytes: &'a [u8], start: usize) -> Self {
        Self { bytes, at: start.min(bytes.len()) }
    }

    /// The offset of the next byte.
    pub fn position(&self) -> usize {
        self.at
    }

    /// How many bytes are left.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }

    /// The bytes not read yet.
    pub fn rest(&self) -> &'a [u8] {
        &self.bytes[self.at..]
    }

    /// Succeeds when at least `n` bytes are left: check this before allocating for `n` bytes.
    pub fn need(&self, n: usize) -> Result<(), String> {
        if self.remaining() < n {
            Err(format!("truncated: needs {n} more bytes at offset {}, {} left", self.at, self.remaining()))
        } else {
            Ok(())
        }
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        self.need(n)?;
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    /// The next `N` bytes as an array.
    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    /// One byte.
    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    /// A little-endian u16.
    pub fn u16(&mut self) -> Result<u16, String> {
        self.array().map(u16::from_le_bytes)
    }

    /// A little-endian u32.
    pub fn u32(&mut self) -> Result<u32, String> {
        self.array().map(u32::from_le_bytes)
    }

    /// A little-endian f32.
    pub fn f32(&mut self) -> Result<f32, String> {
        self.array().map(f32::from_le_bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_little_endian_values_and_refuses_to_run_past_the_end() {
        let data = [1u8, 0x34, 0x12, 0x78, 0x56, 0x34, 0x12, 0, 0, 0x80, 0x3f, 9];
        let mut r = ByteReader::new(&data, 0);
        assert_eq!(r.u8(), Ok(1));
        assert_eq!(r.u16(), Ok(0x1234));
        assert_eq!(r.u32(), Ok(0x1234_5678));
        assert_eq!(r.f32(), Ok(1.0));
        assert_eq!((r.position(), r.remaining(), r.rest()), (11, 1, &[9u8][..]));
        let e = r.u32().unwrap_err();
        assert!(e.contains("truncated") && e.contains("offset 11"), "{e}");
        // A failed read consumes nothing.
        assert_eq!(r.u8(), Ok(9));
        assert!(r.need(usize::MAX).is_err());
        assert_eq!(ByteReader::new(&data, 99).remaining(), 0);
    }
}
