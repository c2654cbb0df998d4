//! Typed pixel buffers, PNG decoding with format checks, and atomic PNG saving.
//!
//! Every decoder names the file in its error and says what it found versus what it expected, so a
//! 16-bit image where an 8-bit one belongs, or a truncated PNG, is reported instead of guessed at.
//! Every decoder checks the size a PNG header declares against [`max_pixels`] before allocating
//! anything for it: 68 bytes can declare 100000x100000.

use std::fs::{self, File};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use image::{ColorType, DynamicImage, ImageDecoder, ImageEncoder};

use super::files;

/// Default of [`max_pixels`]: 100 million pixels (a 10000x10000 frame; PST900's are 0.9 million).
pub const DEFAULT_MAX_PIXELS: u64 = 100_000_000;

/// The largest image, in pixels, that any decoder here will decode: `RGBT_LABEL_MAX_PIXELS` when
/// set to a number, else [`DEFAULT_MAX_PIXELS`]. Read once per process.
pub fn max_pixels() -> u64 {
    static LIMIT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *LIMIT.get_or_init(|| {
        std::env::var("RGBT_LABEL_MAX_PIXELS").ok().and_then(|v| v.trim().parse().ok()).unwrap_or(DEFAULT_MAX_PIXELS)
    })
}

/// Bytes a decoder may allocate: the largest image at 8 bytes a pixel (16-bit RGBA), plus slack
/// for its working buffers.
fn max_decode_bytes() -> u64 {
    max_pixels().saturating_mul(8).saturating_add(64 << 20)
}

/// Refuses a declared size above [`max_pixels`], naming the file.
fn check_size(path: &Path, width: u32, height: u32) -> Result<(), RasterError> {
    let limit = max_pixels();
    if u64::from(width) * u64::from(height) > limit {
        return Err(RasterError::TooLarge { path: path.to_owned(), width, height, limit });
    }
    Ok(())
}

/// A pixel rectangle, `x0..x1` by `y0..y1` (exclusive ends).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// One past the right column.
    pub x1: u32,
    /// One past the bottom row.
    pub y1: u32,
}

impl PixelRect {
    /// The whole of a `width x height` image.
    pub fn full(width: u32, height: u32) -> Self {
        Self { x0: 0, y0: 0, x1: width, y1: height }
    }

    /// Smallest rectangle holding both.
    pub fn union(self, other: Self) -> Self {
        Self {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }

    /// Union with an optional rectangle.
    pub fn union_opt(a: Option<Self>, b: Option<Self>) -> Option<Self> {
        match (a, b) {
            (Some(a), Some(b)) => Some(a.union(b)),
            (a, None) => a,
            (None, b) => b,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    /// True when it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }

    /// The float rectangle `[x0, x1) x [y0, y1)` clipped to a `width x height` image.
    pub(crate) fn clipped(x0: f32, y0: f32, x1: f32, y1: f32, width: u32, height: u32) -> Option<Self> {
        let cx0 = x0.floor().max(0.0) as u32;
        let cy0 = y0.floor().max(0.0) as u32;
        let cx1 = (x1.ceil().max(0.0) as u32).min(width);
        let cy1 = (y1.ceil().max(0.0) as u32).min(height);
        let r = Self { x0: cx0, y0: cy0, x1: cx1, y1: cy1 };
        (!r.is_empty()).then_some(r)
    }
}

/// A rectangular buffer of pixels stored row by row, top row first.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plane<T> {
    width: u32,
    height: u32,
    pixels: Vec<T>,
}

/// 8-bit RGB colour image.
pub type Rgb8 = Plane<[u8; 3]>;
/// 8-bit single-channel image (thermal AGC).
pub type Gray8 = Plane<u8>;
/// 16-bit single-channel image (raw thermal counts, depth).
pub type Gray16 = Plane<u16>;
/// Per-pixel class ids.
pub type Labels = Plane<u8>;

impl<T: Copy> Plane<T> {
    /// A plane of `width x height` pixels, all set to `value`.
    pub fn filled(width: u32, height: u32, value: T) -> Self {
        Self { width, height, pixels: vec![value; width as usize * height as usize] }
    }

    /// Wraps existing pixels; `None` when the length does not match the size.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<T>) -> Option<Self> {
        (pixels.len() == width as usize * height as usize).then_some(Self { width, height, pixels })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// All pixels, row by row.
    pub fn pixels(&self) -> &[T] {
        &self.pixels
    }

    /// All pixels, mutable.
    pub fn pixels_mut(&mut self) -> &mut [T] {
        &mut self.pixels
    }

    /// Consumes the plane and returns its pixels.
    pub fn into_pixels(self) -> Vec<T> {
        self.pixels
    }

    /// The pixel at `(x, y)`, or `None` outside the plane.
    pub fn get(&self, x: i64, y: i64) -> Option<T> {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return None;
        }
        Some(self.pixels[y as usize * self.width as usize + x as usize])
    }

    /// Index of `(x, y)` in [`Plane::pixels`]; the caller guarantees it is inside.
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// One row of pixels.
    pub fn row(&self, y: u32) -> &[T] {
        let start = y as usize * self.width as usize;
        &self.pixels[start..start + self.width as usize]
    }
}

/// Errors from reading and writing image files. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a decodable image (corrupt, truncated, not a PNG).
    #[error("cannot decode image {path}: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        message: String,
    },
    /// The image decoded but has the wrong pixel format for its role.
    #[error("{path} is {found}, expected {expected}")]
    Format {
        /// The file.
        path: PathBuf,
        /// The pixel format found, e.g. "16-bit grey".
        found: String,
        /// What the role needs.
        expected: &'static str,
    },
    /// A label map holds class ids outside the class set.
    #[error("{path} holds class id {id} at pixel ({x}, {y}), but the class set only has ids 0..={max}")]
    UnknownClass {
        /// The file.
        path: PathBuf,
        /// The offending id.
        id: u8,
        /// Column of the first offending pixel.
        x: u32,
        /// Row of the first offending pixel.
        y: u32,
        /// Largest id the class set defines.
        max: u8,
    },
    /// The image declares more pixels than rgbt-label decodes (see [`max_pixels`]).
    #[error(
        "{path} declares {width}x{height} pixels, more than the {limit} rgbt-label decodes (set RGBT_LABEL_MAX_PIXELS to raise the limit)"
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// The limit in pixels.
        limit: u64,
    },
    /// Writing failed; nothing already on disk was replaced.
    #[error("cannot save {path}: {source}")]
    Write {
        /// The destination file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

fn describe(color: ColorType) -> String {
    match color {
        ColorType::L8 => "8-bit grey".into(),
        ColorType::La8 => "8-bit grey with alpha".into(),
        ColorType::Rgb8 => "8-bit RGB".into(),
        ColorType::Rgba8 => "8-bit RGBA".into(),
        ColorType::L16 => "16-bit grey".into(),
        ColorType::La16 => "16-bit grey with alpha".into(),
        ColorType::Rgb16 => "16-bit RGB".into(),
        ColorType::Rgba16 => "16-bit RGBA".into(),
        other => format!("{other:?}"),
    }
}

fn decode(path: &Path) -> Result<DynamicImage, RasterError> {
    let file = files::open_regular(path).map_err(|source| RasterError::Io { path: path.to_owned(), source })?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(max_decode_bytes());
    let decode_err = |e: image::ImageError| RasterError::Decode { path: path.to_owned(), message: e.to_string() };
    let decoder = image::codecs::png::PngDecoder::with_limits(BufReader::with_capacity(1 << 16, file), limits)
        .map_err(decode_err)?;
    let (w, h) = decoder.dimensions();
    check_size(path, w, h)?;
    DynamicImage::from_decoder(decoder).map_err(decode_err)
}

fn plane<T: Copy>(path: &Path, w: u32, h: u32, pixels: Vec<T>) -> Result<Plane<T>, RasterError> {
    Plane::from_pixels(w, h, pixels).ok_or_else(|| RasterError::Decode {
        path: path.to_owned(),
        message: "pixel count does not match the header".into(),
    })
}

fn read_gray8_direct(path: &Path) -> Result<Option<Gray8>, RasterError> {
    read_gray8_direct_into(path, &mut Vec::new(), Vec::new())
}

/// Reads an 8-bit grey PNG reusing `file_buffer` for the file's bytes and `pixels` for the decoded
/// image, so a batch job (evaluation) does not allocate and page-fault two buffers per file. Falls
/// back to [`read_gray8`] for anything that is not plain 8-bit grey.
pub fn read_gray8_reusing(path: &Path, file_buffer: &mut Vec<u8>, pixels: Vec<u8>) -> Result<Gray8, RasterError> {
    match read_gray8_direct_into(path, file_buffer, pixels)? {
        Some(plane) => Ok(plane),
        None => read_gray8(path),
    }
}

fn read_gray8_direct_into(path: &Path, bytes: &mut Vec<u8>, mut buf: Vec<u8>) -> Result<Option<Gray8>, RasterError> {
    // A compressed file is never larger than its pixels plus a little, so the pixel limit bounds
    // the file too.
    files::read_bounded_into(path, max_decode_bytes(), bytes)
        .map_err(|source| RasterError::Io { path: path.to_owned(), source })?;
    let decode_err = |e: png::DecodingError| RasterError::Decode { path: path.to_owned(), message: e.to_string() };
    let limits = png::Limits { bytes: usize::try_from(max_decode_bytes()).unwrap_or(usize::MAX) };
    let mut decoder = png::Decoder::new_with_limits(std::io::Cursor::new(&bytes[..]), limits);
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info().map_err(decode_err)?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Eight {
        return Ok(None);
    }
    let (w, h) = (info.width, info.height);
    check_size(path, w, h)?;
    buf.resize(w as usize * h as usize, 0);
    let frame = reader.next_frame(&mut buf).map_err(decode_err)?;
    if frame.line_size != w as usize {
        return Ok(None);
    }
    plane(path, w, h, buf).map(Some)
}

/// Reads only the PNG header: `(width, height, colour type)`.
pub fn read_png_header(path: &Path) -> Result<(u32, u32, ColorType), RasterError> {
    read_png_header_with_metadata(path).map(|(header, _)| header)
}

/// [`read_png_header`] and the metadata of the file it read (from the open file).
pub fn read_png_header_with_metadata(path: &Path) -> Result<((u32, u32, ColorType), fs::Metadata), RasterError> {
    let file = files::open_regular(path).map_err(|source| RasterError::Io { path: path.to_owned(), source })?;
    let meta = file.metadata().map_err(|source| RasterError::Io { path: path.to_owned(), source })?;
    let decoder = image::codecs::png::PngDecoder::new(BufReader::new(file))
        .map_err(|e| RasterError::Decode { path: path.to_owned(), message: e.to_string() })?;
    let (w, h) = decoder.dimensions();
    Ok(((w, h, decoder.color_type()), meta))
}

/// Describes a colour type the way error messages do ("16-bit grey").
pub fn describe_color(color: ColorType) -> String {
    describe(color)
}

/// Reads an 8-bit RGB image. RGBA drops alpha; anything else is an error.
pub fn read_rgb8(path: &Path) -> Result<Rgb8, RasterError> {
    let img = decode(path)?;
    let (w, h) = (img.width(), img.height());
    let bytes = match img {
        DynamicImage::ImageRgb8(buf) => buf.into_raw(),
        DynamicImage::ImageRgba8(buf) => buf.into_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        other => {
            return Err(RasterError::Format {
                path: path.to_owned(),
                found: describe(other.color()),
                expected: "8-bit RGB",
            });
        }
    };
    plane(path, w, h, bytes.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
}

/// Reads an 8-bit grey image (thermal AGC or labels). Label maps are the most-read files (review,
/// evaluation), so grey 8-bit PNGs are decoded straight into their buffer with the `png` crate;
/// anything else goes through `image` for a precise error.
pub fn read_gray8(path: &Path) -> Result<Gray8, RasterError> {
    if let Some(plane) = read_gray8_direct(path)? {
        return Ok(plane);
    }
    match decode(path)? {
        DynamicImage::ImageLuma8(buf) => {
            let (w, h) = buf.dimensions();
            plane(path, w, h, buf.into_raw())
        }
        other => {
            Err(RasterError::Format { path: path.to_owned(), found: describe(other.color()), expected: "8-bit grey" })
        }
    }
}

/// Reads a 16-bit grey image unchanged (no scaling). 8-bit grey is refused: a raw thermal or depth
/// file must keep its counts.
pub fn read_gray16(path: &Path) -> Result<Gray16, RasterError> {
    match decode(path)? {
        DynamicImage::ImageLuma16(buf) => {
            let (w, h) = buf.dimensions();
            plane(path, w, h, buf.into_raw())
        }
        other => {
            Err(RasterError::Format { path: path.to_owned(), found: describe(other.color()), expected: "16-bit grey" })
        }
    }
}

/// Reads an MFNet RGBA image: colour in RGB, thermal in the alpha channel.
pub fn read_rgbt(path: &Path) -> Result<(Rgb8, Gray8), RasterError> {
    match decode(path)? {
        DynamicImage::ImageRgba8(buf) => {
            let (w, h) = buf.dimensions();
            let raw = buf.into_raw();
            let rgb = raw.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
            let thermal = raw.chunks_exact(4).map(|p| p[3]).collect();
            Ok((plane(path, w, h, rgb)?, plane(path, w, h, thermal)?))
        }
        other => Err(RasterError::Format {
            path: path.to_owned(),
            found: describe(other.color()),
            expected: "8-bit RGBA (RGB + thermal in alpha)",
        }),
    }
}

/// An 8-bit mask as another tool wrote it: one channel (ids, 0/1) or colour (palette PNGs come
/// out as colour; alpha is dropped).
#[derive(Clone, Debug)]
pub enum Mask8 {
    /// One channel.
    Gray(Gray8),
    /// Three channels.
    Rgb(Rgb8),
}

impl Mask8 {
    /// `(width, height)`.
    pub fn size(&self) -> (u32, u32) {
        match self {
            Mask8::Gray(p) => p.size(),
            Mask8::Rgb(p) => p.size(),
        }
    }
}

fn mask8_of(img: DynamicImage, path: &Path) -> Result<Mask8, RasterError> {
    let (w, h) = (img.width(), img.height());
    match img {
        DynamicImage::ImageLuma8(buf) => plane(path, w, h, buf.into_raw()).map(Mask8::Gray),
        DynamicImage::ImageLumaA8(buf) => {
            plane(path, w, h, buf.into_raw().chunks_exact(2).map(|p| p[0]).collect()).map(Mask8::Gray)
        }
        DynamicImage::ImageRgb8(buf) => {
            plane(path, w, h, buf.into_raw().chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect()).map(Mask8::Rgb)
        }
        DynamicImage::ImageRgba8(buf) => {
            plane(path, w, h, buf.into_raw().chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect()).map(Mask8::Rgb)
        }
        other => Err(RasterError::Format {
            path: path.to_owned(),
            found: describe(other.color()),
            expected: "an 8-bit mask (grey, RGB or palette)",
        }),
    }
}

/// Reads an 8-bit PNG mask, grey or colour.
pub fn read_mask8(path: &Path) -> Result<Mask8, RasterError> {
    mask8_of(decode(path)?, path)
}

/// Decodes an 8-bit PNG mask held in memory (labelme's base64 masks); `what` names it in errors.
pub fn decode_mask8_png(bytes: &[u8], what: &Path) -> Result<Mask8, RasterError> {
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(max_decode_bytes());
    let decode_err = |e: image::ImageError| RasterError::Decode { path: what.to_owned(), message: e.to_string() };
    let decoder =
        image::codecs::png::PngDecoder::with_limits(std::io::Cursor::new(bytes), limits).map_err(decode_err)?;
    let (w, h) = decoder.dimensions();
    check_size(what, w, h)?;
    mask8_of(DynamicImage::from_decoder(decoder).map_err(decode_err)?, what)
}

/// An 8-bit grey PNG in memory.
pub fn encode_gray8_png(img: &Gray8) -> Vec<u8> {
    let mut out = Vec::new();
    // Writing into a Vec cannot fail for a well-formed plane.
    let _ = encode_png(&mut out, img.width, img.height, &img.pixels, image::ExtendedColorType::L8);
    out
}

/// Reads a label map and checks every id is at most `max_class_id`.
pub fn read_labels(path: &Path, max_class_id: u8) -> Result<Labels, RasterError> {
    let labels = read_gray8(path)?;
    if max_class_id == u8::MAX {
        return Ok(labels);
    }
    if let Some(i) = labels.pixels().iter().position(|&id| id > max_class_id) {
        let w = labels.width() as usize;
        return Err(RasterError::UnknownClass {
            path: path.to_owned(),
            id: labels.pixels()[i],
            x: (i % w) as u32,
            y: (i / w) as u32,
            max: max_class_id,
        });
    }
    Ok(labels)
}

/// Creates the temporary file of an atomic write in `dir`: `.<name>.<pid>-<nonce>.tmp`, created
/// exclusively (`create_new`: an existing file or a planted symlink of that name is never opened,
/// let alone followed), with a fresh nonce on a clash.
fn create_temp_file(dir: &Path, name: &str) -> std::io::Result<(PathBuf, File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    for _ in 0..64 {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let nonce = (nanos as u64 ^ COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9E37_79B9_7F4A_7C15)) as u32;
        let tmp = dir.join(format!(".{name}.{}-{nonce:08x}.tmp", std::process::id()));
        match fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(file) => return Ok((tmp, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    Err(std::io::Error::new(std::io::ErrorKind::AlreadyExists, "no free temporary file name"))
}

/// The process id in the name of an atomic write's temporary file (`.<name>.<pid>[-<nonce>].tmp`),
/// or `None` for any other name.
fn temp_file_pid(file_name: &str) -> Option<u32> {
    let inner = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (_, last) = inner.rsplit_once('.')?;
    last.split('-').next()?.parse().ok()
}

/// Whether `file_name` is one of [`write_file_atomic_with`]'s temporary files.
pub fn is_temp_file_name(file_name: &str) -> bool {
    temp_file_pid(file_name).is_some()
}

/// Removes the temporary files that atomic writes of processes no longer running left in `dir` (a
/// write killed between create and rename). Returns how many it removed.
pub fn sweep_stale_temp_files(dir: &Path) -> usize {
    let Ok(entries) = fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = temp_file_pid(&name.to_string_lossy()) else { continue };
        if !files::process_alive(pid) && e.file_type().is_ok_and(|t| t.is_file()) && fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Writes what `write` produces to `path` atomically: a temporary file in the same folder is
/// written, flushed to disk and renamed over the destination, so a crash leaves either the old or
/// the new file, never a partial one. Every file the project writes goes through here.
pub fn write_file_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let file_name = path.file_name().ok_or_else(|| std::io::Error::other("no file name"))?;
    let (tmp, file) = create_temp_file(dir, &file_name.to_string_lossy())?;
    let result = (|| {
        {
            let mut out = BufWriter::with_capacity(1 << 16, &file);
            write(&mut out)?;
            out.flush()?;
        }
        file.sync_all()?;
        fs::rename(&tmp, path)?;
        // The rename is durable only once the directory entry is on disk.
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically (see [`write_file_atomic_with`]), creating its folder.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(dir)?;
    }
    write_file_atomic_with(path, |out| out.write_all(bytes))
}

/// [`write_file_atomic_with`] with the error naming the file as a [`RasterError`].
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&File>) -> std::io::Result<()>,
) -> Result<(), RasterError> {
    write_file_atomic_with(path, write).map_err(|source| RasterError::Write { path: path.to_owned(), source })
}

fn encode_png(
    out: &mut impl Write,
    width: u32,
    height: u32,
    bytes: &[u8],
    color: image::ExtendedColorType,
) -> std::io::Result<()> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(bytes, width, height, color)
        .map_err(std::io::Error::other)
}

/// Saves a label map as a single-channel 8-bit PNG of class ids, atomically.
pub fn save_labels(path: &Path, labels: &Labels) -> Result<(), RasterError> {
    save_gray8(path, labels)
}

/// Saves an 8-bit grey PNG atomically.
pub fn save_gray8(path: &Path, img: &Gray8) -> Result<(), RasterError> {
    write_atomic(path, |out| encode_png(out, img.width, img.height, &img.pixels, image::ExtendedColorType::L8))
}

/// Saves a 16-bit grey PNG atomically.
pub fn save_gray16(path: &Path, img: &Gray16) -> Result<(), RasterError> {
    // The encoder takes native-endian samples and writes PNG's big-endian itself.
    let native: Vec<u8> = img.pixels.iter().flat_map(|v| v.to_ne_bytes()).collect();
    write_atomic(path, |out| encode_png(out, img.width, img.height, &native, image::ExtendedColorType::L16))
}

/// Saves an 8-bit RGB PNG atomically.
pub fn save_rgb8(path: &Path, img: &Rgb8) -> Result<(), RasterError> {
    let bytes: Vec<u8> = img.pixels.iter().flatten().copied().collect();
    write_atomic(path, |out| encode_png(out, img.width, img.height, &bytes, image::ExtendedColorType::Rgb8))
}

/// Saves an 8-bit RGBA PNG atomically (used for screenshots and MFNet-style test data).
pub fn save_rgba8(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), RasterError> {
    write_atomic(path, |out| encode_png(out, width, height, rgba, image::ExtendedColorType::Rgba8))
}

/// A tiny PNG whose header declares `width x height` with `color_type` (0 grey, 2 RGB, 6 RGBA) at
/// `bit_depth`, with one empty IDAT: a decompression bomb's header, for robustness tests and fuzz
/// seeds (made here rather than committed as a blob). CRCs are valid, so only the size is hostile.
pub fn declared_size_png(width: u32, height: u32, color_type: u8, bit_depth: u8) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut crc = !0u32;
        for &b in bytes {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
            }
        }
        !crc
    }
    let chunk = |out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]| {
        out.extend((data.len() as u32).to_be_bytes());
        let body: Vec<u8> = kind.iter().chain(data).copied().collect();
        out.extend(&body);
        out.extend(crc32(&body).to_be_bytes());
    };
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend(width.to_be_bytes());
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([bit_depth, color_type, 0, 0, 0]);
    chunk(&mut png, b"IHDR", &ihdr);
    // An empty zlib stream (stored, final): no pixel data at all.
    chunk(&mut png, b"IDAT", &[0x78, 0x01, 0x01, 0x00, 0x00, 0xff, 0xff, 0x00, 0x00, 0x00, 0x01]);
    chunk(&mut png, b"IEND", &[]);
    png
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_declaring_ten_billion_pixels_is_refused_before_any_allocation() {
        let dir = tempfile::tempdir().unwrap();
        let cases: [(&str, u8, u8); 4] =
            [("grey.png", 0, 8), ("rgb.png", 2, 8), ("raw.png", 0, 16), ("rgba.png", 6, 8)];
        for (name, color, depth) in cases {
            let path = dir.path().join(name);
            std::fs::write(&path, declared_size_png(100_000, 100_000, color, depth)).unwrap();
            let errors = [
                read_gray8(&path).err(),
                read_rgb8(&path).err(),
                read_gray16(&path).err(),
                read_rgbt(&path).err(),
                read_labels(&path, 4).err(),
            ];
            for e in errors {
                let e = e.expect("a bomb never decodes");
                assert!(matches!(e, RasterError::TooLarge { width: 100_000, height: 100_000, .. }), "{name}: {e}");
                assert!(e.to_string().contains(name) && e.to_string().contains("RGBT_LABEL_MAX_PIXELS"), "{e}");
            }
            // The header alone is fine to read: it is how `info` reports the size.
            assert_eq!(read_png_header(&path).unwrap().0, 100_000);
        }
        // A 2^31 x 2^31 header (the product overflows 32 and 64-bit pixel counts as usize math).
        let path = dir.path().join("huge.png");
        std::fs::write(&path, declared_size_png(1 << 31, 1 << 31, 0, 8)).unwrap();
        assert!(read_gray8(&path).is_err());
    }

    #[test]
    fn temp_files_are_never_written_through_a_planted_symlink_and_dead_ones_are_swept() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        fs::write(&victim, b"precious").unwrap();
        // Plant symlinks at the names an old scheme would use, for this pid and nearby.
        let pid = std::process::id();
        for name in [format!(".f.json.{pid}.tmp"), format!(".f.json.{pid}-00000000.tmp")] {
            std::os::unix::fs::symlink(&victim, dir.path().join(name)).unwrap();
        }
        write_file_atomic(&dir.path().join("f.json"), b"new").unwrap();
        assert_eq!(fs::read(&victim).unwrap(), b"precious", "the symlink's target is untouched");
        assert_eq!(fs::read(dir.path().join("f.json")).unwrap(), b"new");
        // Leftovers of a dead process go; ours, foreign names and symlinks stay.
        let dead = dir.path().join(".label.png.4294967290-1234abcd.tmp");
        fs::write(&dead, b"x").unwrap();
        let old_style = dir.path().join(".label.png.4294967291.tmp");
        fs::write(&old_style, b"x").unwrap();
        let mine = dir.path().join(format!(".label.png.{pid}-00000001.tmp"));
        fs::write(&mine, b"x").unwrap();
        assert_eq!(sweep_stale_temp_files(dir.path()), 2);
        assert!(!dead.exists() && !old_style.exists() && mine.exists() && victim.exists());
        assert_eq!(temp_file_pid(".a.b.c.77-ff.tmp"), Some(77));
        assert_eq!(temp_file_pid("a.77.tmp"), None);
    }

    #[test]
    fn special_files_are_refused_not_read() {
        let dir = tempfile::tempdir().unwrap();
        let zero = dir.path().join("zero.png");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        for e in [read_gray8(&zero).unwrap_err(), read_rgb8(&zero).unwrap_err()] {
            assert!(e.to_string().contains("zero.png") && e.to_string().contains("device"), "{e}");
        }
    }

    #[test]
    fn labels_round_trip_and_unknown_ids_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("l.png");
        let labels = Plane::from_pixels(3, 2, vec![0, 1, 2, 3, 4, 0]).unwrap();
        save_labels(&path, &labels).unwrap();
        assert_eq!(read_labels(&path, 4).unwrap(), labels);
        let err = read_labels(&path, 3).unwrap_err().to_string();
        assert!(err.contains("class id 4") && err.contains("(1, 1)") && err.contains("l.png"), "{err}");
    }

    #[test]
    fn sixteen_bit_round_trips_and_is_refused_as_eight_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("raw.png");
        let raw = Plane::from_pixels(2, 2, vec![0u16, 300, 65535, 22000]).unwrap();
        save_gray16(&path, &raw).unwrap();
        assert_eq!(read_gray16(&path).unwrap(), raw);
        let err = read_gray8(&path).unwrap_err().to_string();
        assert!(err.contains("16-bit grey") && err.contains("expected 8-bit grey"), "{err}");
    }

    #[test]
    fn truncated_png_is_a_decode_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgb.png");
        save_rgb8(&path, &Plane::filled(64, 64, [10, 20, 30])).unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_rgb8(&path).unwrap_err();
        assert!(matches!(err, RasterError::Decode { .. }), "{err}");
        assert!(err.to_string().contains("rgb.png"));
    }

    #[test]
    fn failed_atomic_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("l.png");
        fs::write(&path, b"old").unwrap();
        let result = write_atomic(&path, |_| Err(std::io::Error::other("disk full")));
        assert!(result.is_err());
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "temp file left behind");
    }
}
