//! Decoding one frame: every modality's PNG in parallel, with the size checks that tie them together.

use std::path::{Path, PathBuf};

use super::camera::CameraSettings;
use super::layout::{DatasetError, Format, FrameEntry, Modality};
use crate::base::classes::ClassSet;
use crate::base::raster::{self, Gray8, Gray16, Labels, Plane, RasterError, Rgb8};

/// A frame's decoded images. Planes that are absent on disk are `None`; labels always exist (an
/// unlabelled frame starts as all background).
#[derive(Clone, Debug)]
pub struct FrameData {
    /// Colour.
    pub rgb: Option<Rgb8>,
    /// 8-bit thermal.
    pub thermal: Option<Gray8>,
    /// Raw 16-bit thermal.
    pub thermal_raw: Option<Gray16>,
    /// Depth (value / 2560 = metres).
    pub depth: Option<Gray16>,
    /// Labels as on disk (or all background).
    pub labels: Labels,
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// °C of each raw count, for frames from a radiometric camera file.
    pub celsius: Option<std::sync::Arc<crate::thermal::CelsiusTable>>,
}

impl FrameData {
    /// A frame of RGB, 8-bit thermal and labels only (benches, tests, images handed over in memory);
    /// the size is the labels'.
    pub fn from_rgbt(rgb: Rgb8, thermal: Gray8, labels: Labels) -> Self {
        let (width, height) = labels.size();
        Self {
            rgb: Some(rgb),
            thermal: Some(thermal),
            thermal_raw: None,
            depth: None,
            labels,
            width,
            height,
            celsius: None,
        }
    }
}

/// Decodes the files of one frame entry and checks that their sizes agree.
pub fn load_entry(
    entry: &FrameEntry,
    format: Format,
    classes: &ClassSet,
    camera: &CameraSettings,
) -> Result<FrameData, DatasetError> {
    if let Some(source) = &entry.camera {
        return super::camera::load_camera_frame(entry, source, classes, camera).map(|(data, _)| data);
    }
    fn opt<T: Send>(
        path: Option<&PathBuf>,
        read: fn(&Path) -> Result<T, RasterError>,
    ) -> Result<Option<T>, RasterError> {
        path.map(|p| read(p)).transpose()
    }
    let max_id = classes.max_id();
    let paths = Modality::ALL.map(|m| entry.file(m));
    let [rgb_path, thermal_file, raw_path, depth_path, label_file] = &paths;
    let label_path = label_file.as_ref();
    // Decode the modalities in parallel: PNG inflate dominates and the files are independent.
    let ((rgbt, thermal), (raw, (depth, labels))) = rayon::join(
        || {
            rayon::join(
                || match format {
                    Format::Mfnet => {
                        opt(rgb_path.as_ref(), raster::read_rgbt).map(|o| o.map(|(rgb, t)| (rgb, Some(t))))
                    }
                    Format::Pst900 | Format::Camera => {
                        opt(rgb_path.as_ref(), raster::read_rgb8).map(|o| o.map(|rgb| (rgb, None)))
                    }
                },
                || opt(thermal_file.as_ref(), raster::read_gray8),
            )
        },
        || {
            rayon::join(
                || opt(raw_path.as_ref(), raster::read_gray16),
                || {
                    rayon::join(
                        || opt(depth_path.as_ref(), raster::read_gray16),
                        || label_path.map(|p| raster::read_labels(p, max_id)).transpose(),
                    )
                },
            )
        },
    );
    let (rgb, alpha_thermal) = match rgbt? {
        Some((rgb, t)) => (Some(rgb), t),
        None => (None, None),
    };
    let thermal = thermal?.or(alpha_thermal);
    let (raw, depth, labels) = (raw?, depth?, labels?);
    let thermal_path = thermal_file.as_ref().or(rgb_path.as_ref());
    type Sized<'a> = (Option<&'a PathBuf>, Option<(u32, u32)>);
    let sized: [Sized; 5] = [
        (rgb_path.as_ref(), rgb.as_ref().map(Plane::size)),
        (thermal_path, thermal.as_ref().map(Plane::size)),
        (raw_path.as_ref(), raw.as_ref().map(Plane::size)),
        (depth_path.as_ref(), depth.as_ref().map(Plane::size)),
        (label_path, labels.as_ref().map(Plane::size)),
    ];
    let mut reference: Option<(&PathBuf, (u32, u32))> = None;
    for (path, size) in sized {
        let (Some(path), Some(size)) = (path, size) else { continue };
        match reference {
            None => reference = Some((path, size)),
            Some((rp, rs)) if rs != size => {
                return Err(DatasetError::SizeMismatch {
                    a: rp.clone(),
                    aw: rs.0,
                    ah: rs.1,
                    b: path.clone(),
                    bw: size.0,
                    bh: size.1,
                });
            }
            _ => {}
        }
    }
    let Some((_, (width, height))) = reference else {
        return Err(DatasetError::NoImage { name: entry.name.clone() });
    };
    if rgb.is_none() && thermal.is_none() && raw.is_none() {
        return Err(DatasetError::NoImage { name: entry.name.clone() });
    }
    let labels = labels.unwrap_or_else(|| Plane::filled(width, height, 0));
    Ok(FrameData { rgb, thermal, thermal_raw: raw, depth, labels, width, height, celsius: None })
}
