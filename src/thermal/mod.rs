//! Thermal cameras' own files: FLIR radiometric JPEGs (the FFF block in APP1 parts), FFF files,
//! SEQ files (FFF frames end to end) and 16-bit TIFFs; their raw counts, camera constants, the
//! visible image some cameras embed, and raw counts to °C ([`temperature`]).
//!
//! Every length and count is checked against the bytes that remain before it is used, the declared
//! pixel count against [`crate::base::raster::max_pixels`] before anything is allocated, and a SEQ
//! is read frame by frame, so a hostile file gives an error naming the file (and the frame and
//! record) in bounded memory. The container facts are in `../shared/reference/thermal-files.md`
//! and ExifTool's FLIR.pm.
//!
//! This layer uses only `base`.

pub mod dirp;
pub mod dji;
pub mod fff;
pub mod jpeg;
pub mod npy;
pub mod synth;
pub mod temperature;
pub mod tiff16;

use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::base::raster::{Gray16, Rgb8};
pub use temperature::{CelsiusTable, ModelError, ObjectOverrides, ObjectParams, TemperatureModel};

/// Largest FLIR JPEG or FFF file read whole.
pub const MAX_FILE_BYTES: u64 = 256 << 20;
/// Most frames indexed in a SEQ file.
pub const MAX_SEQ_FRAMES: usize = 1_000_000;

/// What a record is wrong with.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RecordProblem {
    /// It points outside the block.
    #[error("runs past the {block_len}-byte FFF block")]
    OutOfBounds {
        /// The block's length.
        block_len: u64,
    },
    /// It is shorter than a field it must hold.
    #[error("is {have} bytes, too short for {field} (needs {need})")]
    Truncated {
        /// The field.
        field: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes there.
        have: usize,
    },
    /// The pixel data's size disagrees with the declared size.
    #[error("holds {found} bytes of pixels where its size needs {expected}")]
    Size {
        /// Bytes the size needs.
        expected: u64,
        /// Bytes there.
        found: u64,
    },
    /// It declares more pixels than are decoded.
    #[error("declares {width}x{height} pixels, more than the {limit} rgbt-label decodes (RGBT_LABEL_MAX_PIXELS)")]
    TooLarge {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// The limit.
        limit: u64,
    },
    /// A field holds an impossible value.
    #[error("has {field} {value}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
    },
    /// Its image does not decode.
    #[error("does not decode: {0}")]
    Decode(String),
}

/// A thermal camera file that cannot be read. Each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ThermalError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Not a thermal file this reader knows.
    #[error("{path} is not a radiometric thermal file ({found})")]
    NotThermal {
        /// The file.
        path: PathBuf,
        /// What it is instead.
        found: String,
    },
    /// The JPEG's segment structure is broken.
    #[error("{path}: JPEG segment at byte {offset}: {problem}")]
    Jpeg {
        /// The file.
        path: PathBuf,
        /// Where.
        offset: usize,
        /// What.
        problem: String,
    },
    /// The FLIR APP1 parts do not make a whole block.
    #[error("{path}: FLIR APP1 parts: {problem}")]
    Parts {
        /// The file.
        path: PathBuf,
        /// What.
        problem: String,
    },
    /// A frame's FFF header or directory is broken.
    #[error("{path}: frame {frame}: FFF header: {problem}")]
    Header {
        /// The file.
        path: PathBuf,
        /// Frame index.
        frame: usize,
        /// What.
        problem: String,
    },
    /// A record is broken.
    #[error("{path}: frame {frame}: {record} (directory entry {entry}, {length} bytes at {offset}) {problem}")]
    Record {
        /// The file.
        path: PathBuf,
        /// Frame index.
        frame: usize,
        /// The record's name.
        record: &'static str,
        /// Its directory entry.
        entry: usize,
        /// Its offset in the block.
        offset: u32,
        /// Its length.
        length: u32,
        /// What.
        problem: RecordProblem,
    },
    /// A record the request needs is absent.
    #[error("{path}: frame {frame} has no {record} record")]
    Missing {
        /// The file.
        path: PathBuf,
        /// Frame index.
        frame: usize,
        /// The record.
        record: &'static str,
    },
    /// DJI's library could not be loaded, or refused a file.
    #[error("{path}: {problem}")]
    DjiSdk {
        /// The library (when loading) or the R-JPEG (when measuring).
        path: PathBuf,
        /// What went wrong.
        problem: String,
    },
    /// A camera file's parameters give no temperature model.
    #[error("{path}: no temperatures: {source}")]
    Temperature {
        /// The camera file.
        path: PathBuf,
        /// The parameter at fault.
        source: ModelError,
    },
    /// No such frame.
    #[error("{path} has {count} frame(s); there is no frame {frame}")]
    NoSuchFrame {
        /// The file.
        path: PathBuf,
        /// Asked for.
        frame: usize,
        /// Frames there.
        count: usize,
    },
    /// A legal variant this reader does not decode.
    #[error("{path}: {what} are not supported")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What.
        what: String,
    },
    /// A TIFF problem.
    #[error("{path}: TIFF: {message}")]
    Tiff {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        message: String,
    },
}

/// The container.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ThermalFormat {
    /// A FLIR radiometric JPEG.
    FlirJpeg,
    /// One FFF frame.
    Fff,
    /// FFF frames end to end.
    Seq,
    /// A 16-bit grey TIFF of raw counts (no camera constants).
    Tiff16,
    /// A DJI R-JPEG (raw counts; °C only through DJI's library).
    DjiRjpeg,
}

impl ThermalFormat {
    /// Its name in `thermal-info`.
    pub fn name(self) -> &'static str {
        match self {
            ThermalFormat::FlirJpeg => "flir_jpeg",
            ThermalFormat::Fff => "fff",
            ThermalFormat::Seq => "seq",
            ThermalFormat::Tiff16 => "tiff16",
            ThermalFormat::DjiRjpeg => "dji_rjpeg",
        }
    }
}

/// The camera's constants and the object parameters it recorded (CameraInfo).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CameraInfo {
    /// Camera model (as stored; FLIR truncates some).
    pub model: String,
    /// Lens.
    pub lens: String,
    /// Serial number.
    pub serial: String,
    /// Horizontal field of view, degrees.
    pub field_of_view_deg: Option<f64>,
    /// Emissivity.
    pub emissivity: f64,
    /// Object distance, metres.
    pub object_distance_m: f64,
    /// Reflected apparent temperature, °C.
    pub reflected_temperature_c: f64,
    /// Atmospheric temperature, °C.
    pub atmospheric_temperature_c: f64,
    /// IR window temperature, °C.
    pub ir_window_temperature_c: f64,
    /// IR window transmission.
    pub ir_window_transmission: f64,
    /// Relative humidity, 0-1.
    pub relative_humidity: f64,
    /// Planck R1.
    pub planck_r1: f64,
    /// Planck B.
    pub planck_b: f64,
    /// Planck F.
    pub planck_f: f64,
    /// Planck O (an integer in the file).
    pub planck_o: f64,
    /// Planck R2.
    pub planck_r2: f64,
    /// Atmospheric transmission constants.
    pub atmospheric_alpha1: f64,
    /// See `atmospheric_alpha1`.
    pub atmospheric_alpha2: f64,
    /// See `atmospheric_alpha1`.
    pub atmospheric_beta1: f64,
    /// See `atmospheric_alpha1`.
    pub atmospheric_beta2: f64,
    /// See `atmospheric_alpha1`.
    pub atmospheric_x: f64,
    /// The camera's own median raw value (a byte-order check).
    pub raw_value_median: Option<u16>,
}

impl CameraInfo {
    /// The object parameters the file recorded.
    pub fn object(&self) -> ObjectParams {
        ObjectParams {
            emissivity: self.emissivity,
            object_distance_m: self.object_distance_m,
            reflected_temperature_c: self.reflected_temperature_c,
            atmospheric_temperature_c: self.atmospheric_temperature_c,
            ir_window_temperature_c: self.ir_window_temperature_c,
            ir_window_transmission: self.ir_window_transmission,
            relative_humidity: self.relative_humidity,
        }
    }
}

/// Where the thermal field of view sits in the visible image (the PiP record).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PipInfo {
    /// Visible-to-IR scale: the IR field of view is the visible image's size divided by this.
    pub real2ir: f64,
    /// Offset of the IR field of view's centre from the visible image's centre, visible pixels.
    pub offset_x: i16,
    /// See `offset_x`.
    pub offset_y: i16,
    /// Crop of the radiometric image shown in picture-in-picture.
    pub pip_x1: i16,
    /// See `pip_x1`.
    pub pip_x2: i16,
    /// See `pip_x1`.
    pub pip_y1: i16,
    /// See `pip_x1`.
    pub pip_y2: i16,
}

/// How the visible image is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageKind {
    /// JPEG.
    Jpeg,
    /// PNG whose three channels are Y, Cb, Cr.
    PngYCbCr,
}

/// The visible camera's image, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct EmbeddedImage {
    /// Declared width.
    pub width: u32,
    /// Declared height.
    pub height: u32,
    /// Its encoding.
    pub kind: ImageKind,
    /// The encoded bytes.
    pub bytes: Vec<u8>,
}

impl EmbeddedImage {
    /// Decodes it to RGB (`path` names the file in errors).
    pub fn decode(&self, path: &Path) -> Result<Rgb8, ThermalError> {
        let decode = |message: String| ThermalError::Record {
            path: path.to_owned(),
            frame: 0,
            record: "EmbeddedImage",
            entry: 0,
            offset: 0,
            length: self.bytes.len() as u32,
            problem: RecordProblem::Decode(message),
        };
        if self.width as u64 * self.height as u64 > crate::base::raster::max_pixels() {
            return Err(decode(format!("{}x{} is more pixels than are decoded", self.width, self.height)));
        }
        match self.kind {
            ImageKind::PngYCbCr => {
                let image = image::load_from_memory_with_format(&self.bytes, image::ImageFormat::Png)
                    .map_err(|e| decode(e.to_string()))?
                    .into_rgb8();
                let (w, h) = image.dimensions();
                // JFIF's YCbCr -> RGB.
                let pixels = image
                    .pixels()
                    .map(|p| {
                        let (y, cb, cr) = (p[0] as f32, p[1] as f32 - 128.0, p[2] as f32 - 128.0);
                        let c = |v: f32| v.round().clamp(0.0, 255.0) as u8;
                        [c(y + 1.402 * cr), c(y - 0.344_136 * cb - 0.714_136 * cr), c(y + 1.772 * cb)]
                    })
                    .collect();
                crate::base::raster::Plane::from_pixels(w, h, pixels).ok_or_else(|| decode("pixel count".into()))
            }
            ImageKind::Jpeg => {
                let image = image::load_from_memory_with_format(&self.bytes, image::ImageFormat::Jpeg)
                    .map_err(|e| decode(e.to_string()))?
                    .into_rgb8();
                let (w, h) = image.dimensions();
                let pixels = image.pixels().map(|p| [p[0], p[1], p[2]]).collect();
                crate::base::raster::Plane::from_pixels(w, h, pixels).ok_or_else(|| decode("pixel count".into()))
            }
        }
    }
}

/// One frame of a thermal file.
#[derive(Clone, Debug)]
pub struct ThermalFrame {
    /// Raw counts at the thermal camera's resolution.
    pub raw: Gray16,
    /// Camera constants and object parameters, where the file has them.
    pub camera: Option<CameraInfo>,
    /// The visible image, where the file has one (not decoded).
    pub embedded: Option<EmbeddedImage>,
    /// Where the thermal sits in the visible image, where the file says.
    pub pip: Option<PipInfo>,
    /// The palette the camera showed the frame with, where the file says.
    pub palette: Option<PaletteInfo>,
    /// Why there are no temperatures, where the file holds counts without camera constants that
    /// rgbt-label can use (a DJI R-JPEG without DJI's library, a bare TIFF).
    pub no_celsius: Option<String>,
    /// The camera model where the file names it outside [`CameraInfo`] (DJI's EXIF `Model`).
    pub model: Option<String>,
    /// A DJI R-JPEG's bytes with DJI's library loaded to measure them (see [`dirp`]).
    pub dji: Option<(std::sync::Arc<Vec<u8>>, std::sync::Arc<dirp::DjiSdk>)>,
}

/// Why a 16-bit TIFF of raw counts gives no °C.
pub const TIFF_NO_CELSIUS: &str = "a 16-bit TIFF of raw counts holds no camera constants";

/// The camera's display palette (FFF record PaletteInfo).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PaletteInfo {
    /// Its name ("Iron", "Rainbow HC").
    pub name: String,
    /// The palette file the camera loaded it from.
    pub file_name: String,
    /// FLIR's palette method byte.
    pub method: u8,
    /// The colours, coldest first, converted from the stored Y Cr Cb (BT.601, studio range) to RGB.
    pub colors: Vec<[u8; 3]>,
}

impl ThermalFrame {
    /// The temperature model with the file's object parameters, `overrides` applied.
    pub fn temperature_model(&self, overrides: &ObjectOverrides) -> Option<Result<TemperatureModel, ModelError>> {
        let camera = self.camera.as_ref()?;
        Some(TemperatureModel::new(camera, &overrides.apply(camera.object())))
    }

    /// °C per count of this frame with the file's object parameters, `overrides` applied: FLIR's
    /// model, or DJI's library where it measures the frame. `Ok(None)` where the file gives no
    /// temperatures ([`Self::no_celsius`] says why); `path` is the file, for errors.
    pub fn celsius_table(
        &self,
        path: &Path,
        overrides: &ObjectOverrides,
    ) -> Result<Option<CelsiusTable>, ThermalError> {
        if let Some((bytes, sdk)) = &self.dji {
            return sdk.celsius_table(bytes, &self.raw, path, overrides).map(|(table, _)| Some(table));
        }
        match self.temperature_model(overrides) {
            None => Ok(None),
            Some(Ok(model)) => Ok(Some(CelsiusTable::for_frame(&model, &self.raw))),
            Some(Err(source)) => Err(ThermalError::Temperature { path: path.to_owned(), source }),
        }
    }

    /// The file's own object parameters where DJI's library measures it (emissivity, distance,
    /// reflected temperature, humidity; DJI takes no air temperature).
    pub fn dji_params(&self, path: &Path) -> Option<Result<dirp::DjiParams, ThermalError>> {
        self.dji.as_ref().map(|(bytes, sdk)| sdk.file_params(bytes, path))
    }
}

/// An opened thermal file: its format and where its frames are.
#[derive(Clone, Debug)]
pub struct ThermalFile {
    /// The file.
    pub path: PathBuf,
    /// The container.
    pub format: ThermalFormat,
    /// For SEQ: each frame's byte range.
    frames: Vec<(u64, u64)>,
    /// Problems that did not stop the reading (trailing bytes of a SEQ).
    pub warnings: Vec<String>,
    /// The (first) frame's directory has an embedded visible image record.
    has_visible: bool,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ThermalError + '_ {
    move |source| ThermalError::Io { path: path.to_owned(), source }
}

/// What a file that is not a thermal file this reader knows looks like, from its first bytes (at
/// least 64 where the file has them), in words a user can act on.
pub fn describe_content(start: &[u8]) -> String {
    let has = |magic: &[u8]| start.starts_with(magic);
    if start.is_empty() {
        return "the file is empty".into();
    }
    if has(b"\x89PNG\r\n\x1a\n") {
        // IHDR: width, height, bit depth, colour type at bytes 16..26.
        let kind = match (start.get(24), start.get(25)) {
            (Some(&bits), Some(&colour)) => {
                let colour = match colour {
                    0 => "grey",
                    2 => "RGB",
                    3 => "palette",
                    4 => "grey with alpha",
                    6 => "RGBA",
                    _ => "unknown colour",
                };
                format!("{bits}-bit {colour} ")
            }
            _ => String::new(),
        };
        return format!("a {kind}PNG image, not a camera file (a 16-bit grey PNG is read as a dataset's thermal_raw)");
    }
    if has(b"FPF Public Image Format") {
        return "a FLIR Public Format (FPF) file, which rgbt-label does not read: export radiometric JPEGs or \
                16-bit TIFFs from FLIR Tools instead"
            .into();
    }
    if has(b"GIF8") {
        return "a GIF image".into();
    }
    if has(b"BM") {
        return "a BMP image".into();
    }
    if has(b"PK\x03\x04") {
        return "a ZIP archive".into();
    }
    if has(b"%PDF") {
        return "a PDF document".into();
    }
    if has(b"RIFF") {
        return "a RIFF file (AVI/WAV video or sound)".into();
    }
    if start.get(4..8) == Some(b"ftyp") {
        return "an MP4/MOV video (not radiometric: record SEQ or CSQ files on the camera)".into();
    }
    let text = start.iter().take(64).all(|&b| b == b'\t' || b == b'\n' || b == b'\r' || (0x20..0x7f).contains(&b));
    if text {
        return "a text file".into();
    }
    format!(
        "unknown content, first bytes {}",
        start.iter().take(8).map(|b| format!("{b:02X}")).collect::<Vec<_>>().join(" ")
    )
}

/// Reads the first bytes of a file.
fn head(path: &Path, n: usize) -> Result<Vec<u8>, ThermalError> {
    let mut file = crate::base::files::open_regular(path).map_err(io(path))?;
    let mut buf = vec![0u8; n];
    let mut got = 0;
    while got < n {
        let k = file.read(&mut buf[got..]).map_err(io(path))?;
        if k == 0 {
            break;
        }
        got += k;
    }
    buf.truncate(got);
    Ok(buf)
}

impl ThermalFile {
    /// Opens a thermal file, recognised by its content (not its name), and indexes its frames.
    pub fn open(path: &Path) -> Result<Self, ThermalError> {
        let start = head(path, 64)?;
        let name = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let format = if jpeg::is_jpeg(&start) {
            ThermalFormat::FlirJpeg
        } else if start.starts_with(b"II*\0") || start.starts_with(b"MM\0*") {
            ThermalFormat::Tiff16
        } else if fff::is_fff(&start) {
            if name == "seq" { ThermalFormat::Seq } else { ThermalFormat::Fff }
        } else if start.starts_with(b"AFF\0") {
            return Err(ThermalError::Unsupported { path: path.to_owned(), what: "AFF files".into() });
        } else {
            return Err(ThermalError::NotThermal { path: path.to_owned(), found: describe_content(&start) });
        };
        let mut file =
            Self { path: path.to_owned(), format, frames: Vec::new(), warnings: Vec::new(), has_visible: false };
        match format {
            ThermalFormat::Seq | ThermalFormat::Fff => file.index_frames()?,
            ThermalFormat::FlirJpeg => {
                let bytes = file.read_whole()?;
                let Some(block) = jpeg::flir_block(&bytes, path)? else {
                    if dji::read(&bytes, path)?.is_some() {
                        file.format = ThermalFormat::DjiRjpeg;
                        file.has_visible = true;
                        file.frames.push((0, 0));
                        return Ok(file);
                    }
                    // A JPEG without FLIR or DJI parts: a plain photograph, or another maker's.
                    return Err(ThermalError::NotThermal { path: path.to_owned(), found: jpeg::describe(&bytes) });
                };
                file.has_visible = fff::parse(&block, path, 0)?.entry(fff::kind::EMBEDDED_IMAGE).is_some();
                file.frames.push((0, 0));
            }
            ThermalFormat::Tiff16 | ThermalFormat::DjiRjpeg => file.frames.push((0, 0)),
        }
        Ok(file)
    }

    fn read_whole(&self) -> Result<Vec<u8>, ThermalError> {
        crate::base::files::read_bounded(&self.path, MAX_FILE_BYTES).map_err(io(&self.path))
    }

    /// Chains FFF frames by their headers and record lengths (the magic also occurs in pixel data,
    /// so it is never searched for).
    fn index_frames(&mut self) -> Result<(), ThermalError> {
        let path = self.path.clone();
        let mut file = crate::base::files::open_regular(&path).map_err(io(&path))?;
        let size = file.metadata().map_err(io(&path))?.len();
        let mut start = 0u64;
        while start < size && self.frames.len() < MAX_SEQ_FRAMES {
            let frame = self.frames.len();
            if size - start < fff::HEADER_LEN as u64 {
                self.warnings.push(format!(
                    "{} trailing bytes after frame {} ignored",
                    size - start,
                    frame.saturating_sub(1)
                ));
                break;
            }
            file.seek(SeekFrom::Start(start)).map_err(io(&path))?;
            let mut header = vec![0u8; fff::HEADER_LEN];
            file.read_exact(&mut header).map_err(io(&path))?;
            if !fff::is_fff(&header) {
                if frame == 0 {
                    return Err(ThermalError::Header { path, frame, problem: "no FFF magic at the start".into() });
                }
                self.warnings.push(format!(
                    "{} bytes after frame {} are not an FFF frame; ignored",
                    size - start,
                    frame - 1
                ));
                break;
            }
            // The directory: header + entries, bounded by the file.
            let little = {
                let be = u32::from_be_bytes([header[0x14], header[0x15], header[0x16], header[0x17]]);
                !(100..200).contains(&be)
            };
            let f = fff::Fields::new(&header, little);
            let directory = f.u32(0x18).unwrap_or(0) as u64;
            let count = f.u32(0x1C).unwrap_or(0);
            if count > fff::MAX_ENTRIES {
                return Err(ThermalError::Header {
                    path,
                    frame,
                    problem: format!("{count} directory entries (at most {} are read)", fff::MAX_ENTRIES),
                });
            }
            let count = count as u64;
            let directory_end = directory + count * fff::ENTRY_LEN as u64;
            if directory_end > size - start {
                return Err(ThermalError::Header {
                    path,
                    frame,
                    problem: format!("the directory ({count} entries at {directory}) lies past the end of the file"),
                });
            }
            file.seek(SeekFrom::Start(start)).map_err(io(&path))?;
            let mut head = vec![0u8; directory_end as usize];
            file.read_exact(&mut head).map_err(io(&path))?;
            let f = fff::Fields::new(&head, little);
            let mut end = directory_end.max(fff::HEADER_LEN as u64);
            for k in 0..count {
                let at = (directory + k * fff::ENTRY_LEN as u64) as usize;
                if f.u16(at).unwrap_or(0) == 0 {
                    continue;
                }
                if frame == 0 && f.u16(at).unwrap_or(0) == fff::kind::EMBEDDED_IMAGE {
                    self.has_visible = true;
                }
                let record_end = f.u32(at + 0x0C).unwrap_or(0) as u64 + f.u32(at + 0x10).unwrap_or(0) as u64;
                end = end.max(record_end);
            }
            if end > size - start {
                return Err(ThermalError::Header {
                    path,
                    frame,
                    problem: format!(
                        "its records end at byte {}, past the end of the file ({size} bytes)",
                        start + end
                    ),
                });
            }
            if end > MAX_FILE_BYTES {
                return Err(ThermalError::Header {
                    path,
                    frame,
                    problem: format!("a frame of {end} bytes is too large"),
                });
            }
            self.frames.push((start, end));
            if self.format == ThermalFormat::Fff {
                break;
            }
            start += end;
        }
        if self.frames.is_empty() {
            return Err(ThermalError::Header { path, frame: 0, problem: "no frame".into() });
        }
        Ok(())
    }

    /// Whether the file's (first) frame holds the visible camera's image, known without decoding it.
    pub fn has_visible(&self) -> bool {
        self.has_visible
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Reads frame `k`: raw counts, camera info, the visible image and PiP where present.
    pub fn read_frame(&self, k: usize) -> Result<ThermalFrame, ThermalError> {
        let path = &self.path;
        if k >= self.frames.len() {
            return Err(ThermalError::NoSuchFrame { path: path.clone(), frame: k, count: self.frames.len() });
        }
        let block: Vec<u8> = match self.format {
            ThermalFormat::Tiff16 => {
                let raw = tiff16::read(path)?;
                return Ok(ThermalFrame {
                    raw,
                    camera: None,
                    embedded: None,
                    pip: None,
                    palette: None,
                    no_celsius: Some(TIFF_NO_CELSIUS.into()),
                    model: None,
                    dji: None,
                });
            }
            ThermalFormat::DjiRjpeg => {
                let bytes = self.read_whole()?;
                let image = dji::read(&bytes, path)?.ok_or_else(|| ThermalError::NotThermal {
                    path: path.clone(),
                    found: "a JPEG without DJI or FLIR radiometric data".into(),
                })?;
                let (width, height) = image.raw.size();
                // DJI's library, where the user pointed at it, measures °C; else why there is none.
                let (dji, no_celsius) = match dirp::active() {
                    Ok(Some(sdk)) => (Some((std::sync::Arc::new(bytes.clone()), sdk)), None),
                    Ok(None) => (None, Some(dji::NO_CELSIUS.to_owned())),
                    Err(e) => (None, Some(format!("DJI's library was chosen but does not load: {e}"))),
                };
                // The picture is the camera's palette rendering, pixel for pixel over the counts.
                let embedded = Some(EmbeddedImage { width, height, kind: ImageKind::Jpeg, bytes });
                return Ok(ThermalFrame {
                    raw: image.raw,
                    camera: None,
                    embedded,
                    pip: None,
                    palette: None,
                    no_celsius,
                    model: Some(image.model),
                    dji,
                });
            }
            ThermalFormat::FlirJpeg => {
                let bytes = self.read_whole()?;
                jpeg::flir_block(&bytes, path)?.ok_or_else(|| ThermalError::NotThermal {
                    path: path.clone(),
                    found: "a JPEG without FLIR radiometric data".into(),
                })?
            }
            ThermalFormat::Fff | ThermalFormat::Seq => {
                let (start, len) = self.frames[k];
                let mut file = crate::base::files::open_regular(path).map_err(io(path))?;
                file.seek(SeekFrom::Start(start)).map_err(io(path))?;
                let mut buf = vec![0u8; len as usize];
                file.read_exact(&mut buf).map_err(io(path))?;
                buf
            }
        };
        frame_from_block(&block, path, k)
    }
}

/// Decodes one FFF block.
pub fn frame_from_block(block: &[u8], path: &Path, frame: usize) -> Result<ThermalFrame, ThermalError> {
    let parsed = fff::parse(block, path, frame)?;
    let entry = parsed.entry(fff::kind::RAW_DATA).ok_or_else(|| ThermalError::Missing {
        path: path.to_owned(),
        frame,
        record: "RawData",
    })?;
    let raw =
        fff::raw_data(parsed.record(&entry, path, frame)?, &entry, path, frame, crate::base::raster::max_pixels())?;
    let camera = match parsed.entry(fff::kind::CAMERA_INFO) {
        Some(e) => Some(fff::camera_info(parsed.record(&e, path, frame)?, &e, path, frame)?),
        None => None,
    };
    let embedded = match parsed.entry(fff::kind::EMBEDDED_IMAGE) {
        Some(e) => Some(fff::embedded_image(parsed.record(&e, path, frame)?, &e, path, frame)?),
        None => None,
    };
    let pip = match parsed.entry(fff::kind::PIP) {
        Some(e) => fff::pip_info(parsed.record(&e, path, frame)?),
        None => None,
    };
    let palette = match parsed.entry(fff::kind::PALETTE) {
        Some(e) => fff::palette_info(parsed.record(&e, path, frame)?),
        None => None,
    };
    let no_celsius = camera.is_none().then(|| "the file has no CameraInfo record (no Planck constants)".to_owned());
    Ok(ThermalFrame { raw, camera, embedded, pip, palette, no_celsius, model: None, dji: None })
}
