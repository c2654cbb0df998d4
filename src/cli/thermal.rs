//! `thermal-info` and `thermal-export`: a thermal camera's own file (FLIR JPEG, FFF, SEQ, 16-bit
//! TIFF) described, and its raw counts, temperatures and visible image written out.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use serde_json::json;

use crate::base::raster;
use crate::thermal::{CelsiusTable, ObjectOverrides, ThermalFile, npy};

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
    let model = frame.temperature_model(&args.overrides.overrides()).transpose()?;
    let range_c = model.as_ref().map(|m| (m.celsius(lo as f64), m.celsius(hi as f64)));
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
        "camera": camera,
        "embedded": frame.embedded.as_ref().map(|e| json!({"width": e.width, "height": e.height, "encoding": e.kind})),
        "pip": frame.pip,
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
        _ => println!("no camera constants: raw counts only (no °C)"),
    }
    if let Some(e) = &frame.embedded {
        println!("visible image {}x{} ({:?})", e.width, e.height, e.kind);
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
            let model = frame
                .temperature_model(&args.overrides.overrides())
                .with_context(|| format!("{} has no camera constants, so no temperatures", args.file.display()))??;
            Some(CelsiusTable::for_frame(&model, &frame.raw).celsius_plane(&frame.raw))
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
