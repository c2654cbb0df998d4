//! `thermal-info` and `thermal-export`: a thermal camera's own file (FLIR JPEG, FFF, SEQ, 16-bit
//! TIFF) described, and its raw counts, temperatures and visible image written out.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use serde_json::json;

use crate::base::raster;
use crate::dataset::camera;
use crate::thermal::{ObjectOverrides, ThermalFile, npy};

/// Object parameters overriding the file's.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct OverrideArgs {
    /// Emissivity (0-1) instead of the file's.
    #[arg(long)]
    pub emissivity: Option<f64>,
    /// Object distance in metres instead of the file's.
    #[arg(long)]
    pub distance: Option<f64>,
    /// Reflected apparent temperature in °C instead of the file's.
    #[arg(long, allow_negative_numbers = true)]
    pub reflected: Option<f64>,
    /// Atmospheric temperature in °C instead of the file's.
    #[arg(long, allow_negative_numbers = true)]
    pub atmospheric: Option<f64>,
    /// Relative humidity (0-1) instead of the file's.
    #[arg(long)]
    pub humidity: Option<f64>,
}

impl OverrideArgs {
    fn overrides(&self) -> ObjectOverrides {
        ObjectOverrides {
            emissivity: self.emissivity,
            object_distance_m: self.distance,
            reflected_temperature_c: self.reflected,
            atmospheric_temperature_c: self.atmospheric,
            relative_humidity: self.humidity,
        }
    }
}

/// `thermal-info` arguments.
#[derive(Debug, clap::Args)]
pub struct ThermalInfoArgs {
    /// The file.
    pub file: PathBuf,
    /// Frame (SEQ files have several).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Object parameters for the temperature range shown.
    #[command(flatten)]
    pub overrides: OverrideArgs,
}

/// `thermal-export` arguments.
#[derive(Debug, clap::Args)]
pub struct ThermalExportArgs {
    /// The file.
    pub file: PathBuf,
    /// Frame (SEQ files have several).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Raw counts as a 16-bit grey PNG.
    #[arg(long)]
    pub raw: Option<PathBuf>,
    /// Temperatures in °C as float32 H x W NumPy `.npy` (NaN where a count is below the camera's range).
    #[arg(long)]
    pub celsius: Option<PathBuf>,
    /// The embedded visible image as RGB PNG.
    #[arg(long)]
    pub visible: Option<PathBuf>,
    /// Object parameters for the temperatures.
    #[command(flatten)]
    pub overrides: OverrideArgs,
}

pub(super) fn run_thermal_info(args: &ThermalInfoArgs) -> Result<()> {
    let file = ThermalFile::open(&args.file)?;
    let frame = file.read_frame(args.frame)?;
    let (lo, hi) = frame.raw.pixels().iter().fold((u16::MAX, 0u16), |(a, b), &v| (a.min(v), b.max(v)));
    let table = frame.celsius_table(&args.file, &args.overrides.overrides())?;
    let range_c = table.as_ref().map(|t| (t.get(lo), t.get(hi)));
    let dji = frame.dji_params(&args.file).transpose()?;
    let camera = frame.camera.as_ref().map(|c| {
        json!({
            "model": c.model, "lens": c.lens, "serial": c.serial, "field_of_view_deg": c.field_of_view_deg,
            "emissivity": c.emissivity, "object_distance_m": c.object_distance_m,
            "reflected_temperature_c": c.reflected_temperature_c, "atmospheric_temperature_c": c.atmospheric_temperature_c,
            "ir_window_temperature_c": c.ir_window_temperature_c, "ir_window_transmission": c.ir_window_transmission,
            "relative_humidity": c.relative_humidity,
            "planck_r1": c.planck_r1, "planck_r2": c.planck_r2, "planck_b": c.planck_b, "planck_f": c.planck_f, "planck_o": c.planck_o,
            "atmospheric_alpha1": c.atmospheric_alpha1, "atmospheric_alpha2": c.atmospheric_alpha2,
            "atmospheric_beta1": c.atmospheric_beta1, "atmospheric_beta2": c.atmospheric_beta2, "atmospheric_x": c.atmospheric_x,
        })
    });
    let value = json!({
        "file": args.file.display().to_string(),
        "format": file.format.name(),
        "frames": file.frame_count(),
        "frame": args.frame,
        "raw": {"width": frame.raw.width(), "height": frame.raw.height(), "min": lo, "max": hi},
        "celsius": range_c.map(|(a, b)| json!({"min": a, "max": b})),
        "no_celsius": frame.no_celsius,
        "model": frame.model,
        "camera": camera,
        "dji_sdk": frame.dji.as_ref().map(|(_, sdk)| json!({"library": sdk.path.display().to_string(), "file_params": dji})),
        "embedded": frame.embedded.as_ref().map(|e| json!({"width": e.width, "height": e.height, "encoding": e.kind})),
        "pip": frame.pip,
        "palette": frame.palette.as_ref().map(|p| json!({"name": p.name, "file_name": p.file_name, "colors": p.colors.len()})),
        "warnings": file.warnings,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("{}: {} ({} frame(s)), frame {}", args.file.display(), file.format.name(), file.frame_count(), args.frame);
    println!("raw {}x{}, counts {lo}..{hi}", frame.raw.width(), frame.raw.height());
    match (&frame.camera, range_c) {
        (Some(c), Some((a, b))) => {
            println!("camera {:?} lens {:?}; {a:.2} .. {b:.2} °C", c.model, c.lens);
            println!(
                "emissivity {:.3}, distance {:.2} m, reflected {:.2} °C, air {:.2} °C, humidity {:.0} %, window {:.2} °C x {:.3}",
                c.emissivity,
                c.object_distance_m,
                c.reflected_temperature_c,
                c.atmospheric_temperature_c,
                c.relative_humidity * 100.0,
                c.ir_window_temperature_c,
                c.ir_window_transmission
            );
            println!("Planck R1 {} B {} F {} O {} R2 {}", c.planck_r1, c.planck_b, c.planck_f, c.planck_o, c.planck_r2);
        }
        (None, Some((a, b))) => {
            let sdk = frame.dji.as_ref().map(|(_, sdk)| sdk.path.display().to_string()).unwrap_or_default();
            println!("camera {:?}; {a:.2} .. {b:.2} °C by DJI's library {sdk}", frame.model.as_deref().unwrap_or(""));
            if let Some(p) = &dji {
                println!(
                    "file's parameters: emissivity {:.3}, distance {:.2} m, reflected {:.2} °C, humidity {:.0} %",
                    p.emissivity, p.distance_m, p.reflected_c, p.humidity_percent
                );
            }
        }
        _ => println!(
            "raw counts only, no °C: {}",
            frame.no_celsius.as_deref().unwrap_or("the file has no camera constants")
        ),
    }
    if let Some(e) = &frame.embedded {
        println!("visible image {}x{} ({:?})", e.width, e.height, e.kind);
    }
    if let Some(p) = &frame.palette {
        println!("camera palette {:?} ({} colours, {:?})", p.name, p.colors.len(), p.file_name);
    }
    if let Some(p) = &frame.pip {
        println!("thermal in the visible image: Real2IR {:.5}, offset ({}, {})", p.real2ir, p.offset_x, p.offset_y);
    }
    for w in &file.warnings {
        println!("warning: {w}");
    }
    Ok(())
}

pub(super) fn run_thermal_export(args: &ThermalExportArgs) -> Result<()> {
    if args.raw.is_none() && args.celsius.is_none() && args.visible.is_none() {
        bail!("nothing to write: give --raw, --celsius and/or --visible");
    }
    let file = ThermalFile::open(&args.file)?;
    let frame = file.read_frame(args.frame)?;
    // Everything is computed before anything is written.
    let celsius = match &args.celsius {
        None => None,
        Some(_) => {
            let table = frame.celsius_table(&args.file, &args.overrides.overrides())?.with_context(|| {
                let why = frame.no_celsius.as_deref().unwrap_or("it has no camera constants");
                format!("{}: no temperatures: {why}", args.file.display())
            })?;
            Some(table.celsius_plane(&frame.raw))
        }
    };
    let visible = match &args.visible {
        None => None,
        Some(_) => {
            let e =
                frame.embedded.as_ref().with_context(|| format!("{} holds no visible image", args.file.display()))?;
            Some(e.decode(&args.file)?)
        }
    };
    if let Some(path) = &args.raw {
        raster::save_gray16(path, &frame.raw)?;
    }
    if let (Some(path), Some(plane)) = (&args.celsius, &celsius) {
        npy::write_f32(path, plane)?;
    }
    if let (Some(path), Some(rgb)) = (&args.visible, &visible) {
        raster::save_rgb8(path, rgb)?;
    }
    Ok(())
}

/// `import-thermal` arguments.
#[derive(Debug, clap::Args)]
pub struct ImportThermalArgs {
    /// A folder of thermal camera files (FLIR .jpg, .fff, .seq, 16-bit .tif).
    pub dir: PathBuf,
    /// Where the PST900-layout dataset is written.
    pub out: PathBuf,
    /// Split folder under OUT.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Convert frames again even when their files exist (otherwise an interrupted import resumes).
    #[arg(long)]
    pub overwrite: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn run_import_thermal(args: &ImportThermalArgs) -> Result<()> {
    let dataset = super::open(&args.dir)?;
    if dataset.format() != crate::dataset::Format::Camera {
        bail!("{} is a {} dataset, not a folder of thermal camera files", args.dir.display(), dataset.format().name());
    }
    for w in dataset.warnings() {
        eprintln!("warning: {w}");
    }
    let options = camera::ImportOptions { split: args.split.clone(), overwrite: args.overwrite };
    let cancel = super::learn::cancel_on_ctrl_c();
    let progress = crate::base::jobs::Progress::default();
    let started = std::time::Instant::now();
    let report = super::learn::with_progress_bar_of(&progress, "import", "frames", || {
        camera::import_camera_folder(&dataset, &args.out, &options, &cancel, &progress)
    })??;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprintln!(
            "{} frames written, {} already done, {} failed, in {:.1} s; manifest {}",
            report.written,
            report.skipped,
            report.failed.len(),
            started.elapsed().as_secs_f64(),
            report.manifest.display()
        );
        for f in report.failed.iter().take(20) {
            eprintln!("  {f}");
        }
    }
    if cancel.is_cancelled() {
        bail!("cancelled; run again to resume");
    }
    if !report.failed.is_empty() {
        bail!("{} frames could not be converted", report.failed.len());
    }
    Ok(())
}

/// `camera-settings` arguments.
#[derive(Debug, clap::Args)]
pub struct CameraSettingsArgs {
    /// A folder of thermal camera files opened as a dataset.
    pub dir: PathBuf,
    /// The camera model whose mapping changes (default: the only model in the folder).
    #[arg(long)]
    pub model: Option<String>,
    /// Move the thermal image over the visible one by DX,DY visible pixels.
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub shift: Option<(f64, f64)>,
    /// Grow (> 1) or shrink the thermal image about the visible centre.
    #[arg(long)]
    pub scale: Option<f64>,
    /// Make the mapping from a rig calibration file (the plane at --plane-distance metres).
    #[arg(long, requires = "plane_distance")]
    pub from_calibration: Option<PathBuf>,
    /// Distance of the plane for --from-calibration, metres.
    #[arg(long)]
    pub plane_distance: Option<f64>,
    /// Forget the saved mapping of the model (back to the camera's own tags).
    #[arg(long)]
    pub reset: bool,
    /// Forget every object parameter override.
    #[arg(long)]
    pub clear_overrides: bool,
    /// Object parameters for the whole dataset, replacing the files' own.
    #[command(flatten)]
    pub overrides: OverrideArgs,
    /// Print the settings as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_pair(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| format!("expected DX,DY, got {s:?}"))?;
    let parse = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("{v:?} in {s:?}: {e}"));
    Ok((parse(a)?, parse(b)?))
}

pub(super) fn run_camera_settings(args: &CameraSettingsArgs) -> Result<()> {
    let mut dataset = super::open(&args.dir)?;
    if dataset.format() != crate::dataset::Format::Camera {
        bail!("{} is a {} dataset, not a folder of thermal camera files", args.dir.display(), dataset.format().name());
    }
    let mut settings = dataset.config().thermal_camera.clone();
    let changes_mapping = args.shift.is_some() || args.scale.is_some() || args.from_calibration.is_some() || args.reset;
    if changes_mapping {
        // Each file's first frame tells its model (no visible image is decoded); the first frame of
        // the model is its sample.
        let infos: Vec<(usize, camera::CameraFrameInfo)> = dataset
            .frames()
            .iter()
            .enumerate()
            .filter_map(|(i, e)| {
                let source = e.camera.as_ref().filter(|c| c.has_visible && c.frame == 0)?;
                camera::camera_frame_info(source, &settings).ok().map(|info| (i, info))
            })
            .collect();
        let models: std::collections::BTreeSet<&str> = infos.iter().map(|(_, i)| i.model.as_str()).collect();
        let model = match &args.model {
            Some(m) => m.clone(),
            None if models.len() == 1 => models.iter().next().map(|m| m.to_string()).unwrap_or_default(),
            None if models.is_empty() => bail!("no file in {} holds a visible image to map onto", args.dir.display()),
            None => bail!("the folder has several camera models ({}): choose one with --model", {
                models.iter().map(|m| format!("{m:?}")).collect::<Vec<_>>().join(", ")
            }),
        };
        let Some(&(index, _)) = infos.iter().find(|(_, i)| i.model == model) else {
            bail!("no file of camera model {model:?} with a visible image in {}", args.dir.display());
        };
        if args.reset {
            settings.mappings.remove(&model);
        }
        // The model's current mapping (saved, or from the camera's tags) and the frame's sizes.
        let entry = &dataset.frames()[index];
        let source = entry.camera.as_ref().context("camera frame")?;
        let info = camera::camera_frame_info(source, &settings)?;
        let visible = info.visible_size.context("the frame has no visible image")?;
        let mut mapping = info.mapping.clone().context("the frame has no visible image")?;
        if let Some(path) = &args.from_calibration {
            let calib = crate::align::Calibration::read(path)?;
            let distance = args.plane_distance.context("--from-calibration needs --plane-distance")?;
            let fitted =
                crate::align::plane_mapping::mapping_from_calibration(&calib, visible, info.thermal_size, distance)
                    .with_context(|| format!("{} does not fit these files", path.display()))?;
            eprintln!(
                "mapping of the plane at {distance} m: a homography is off the calibration by {:.3} px rms, {:.3} px at most",
                fitted.rms_px, fitted.max_px
            );
            mapping = fitted.mapping;
            mapping.source = format!("calibration {} at {distance} m", path.display());
        }
        if let Some((dx, dy)) = args.shift {
            let most = 10.0 * visible.0.max(visible.1) as f64;
            if !(dx.abs() <= most && dy.abs() <= most) {
                bail!("--shift {dx},{dy} moves the thermal image past ten visible images ({most} px); not saved");
            }
            mapping = mapping.shifted(dx, dy);
        }
        if let Some(f) = args.scale {
            if !(0.01..=100.0).contains(&f) {
                bail!("--scale must be 0.01 to 100 (a factor on the thermal image's size), got {f}; not saved");
            }
            mapping = mapping.scaled(f, visible.0 as f64 / 2.0, visible.1 as f64 / 2.0);
        }
        if args.from_calibration.is_some() || args.shift.is_some() || args.scale.is_some() {
            mapping.check().map_err(|e| anyhow::anyhow!("camera {model:?}: {e}; not saved"))?;
            settings.mappings.insert(model, mapping);
        }
    }
    if args.clear_overrides {
        settings.object = ObjectOverrides::default();
    }
    let o = args.overrides.overrides();
    let object = &mut settings.object;
    object.emissivity = o.emissivity.or(object.emissivity);
    object.object_distance_m = o.object_distance_m.or(object.object_distance_m);
    object.reflected_temperature_c = o.reflected_temperature_c.or(object.reflected_temperature_c);
    object.atmospheric_temperature_c = o.atmospheric_temperature_c.or(object.atmospheric_temperature_c);
    object.relative_humidity = o.relative_humidity.or(object.relative_humidity);
    if settings != dataset.config().thermal_camera {
        // A parameter the model refuses (emissivity 0, say) is caught before it is saved.
        if let Some(e) = dataset.frames().first() {
            let source = e.camera.as_ref().context("camera frame")?;
            camera::load_camera_frame(e, source, dataset.classes(), &settings)
                .with_context(|| format!("not saved: these settings do not work on {}", source.path.display()))?;
        }
        let path = dataset.set_camera_settings(settings.clone())?;
        eprintln!("saved in {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&settings)?);
    } else {
        for (model, m) in &settings.mappings {
            let h = &m.visible_to_thermal;
            println!(
                "{model:?}: {} [{:.5} {:.5} {:.3}; {:.5} {:.5} {:.3}; {:.3e} {:.3e} 1]",
                m.source, h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7]
            );
        }
        if settings.mappings.is_empty() {
            println!("mappings: the cameras' own tags");
        }
        println!("object overrides: {}", serde_json::to_string(&settings.object)?);
    }
    Ok(())
}
