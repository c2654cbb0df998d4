//! `segment`: one prompt through a SAM-family encoder + decoder pair on an RGB image, a thermal
//! image, or both, written as a mask PNG (and optionally the logits as `.npy`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use super::learn::NetworkArgs;
use crate::base::raster::{self, Gray8, Plane};
use crate::predict::segment::source::{self, ThermalRendering};
use crate::predict::segment::{Prompt, SamModel, SegmentOn, load_pair};
use crate::render::thermal::{Palette, Window16};

/// `segment` arguments.
#[derive(Debug, clap::Args)]
pub struct SegmentArgs {
    /// Image encoder (.onnx): input 1x3xSxS (preprocessed) or HxWx3 (in-graph preprocessing).
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Prompt decoder (.onnx): Segment Anything's standard export.
    #[arg(long)]
    pub decoder: Option<PathBuf>,
    /// RGB image (8-bit PNG or JPEG).
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// Thermal image: 8-bit grey (AGC) or 16-bit grey (raw counts, stretched 1-99 % unless --window).
    #[arg(long)]
    pub thermal: Option<PathBuf>,
    /// Which image the model reads: rgb, thermal, or both (two embeddings, logits fused by predicted IoU).
    #[arg(long, value_enum, default_value_t = OnArg::Rgb)]
    pub on: OnArg,
    /// A click: X,Y (positive) or X,Y,+ / X,Y,- ; repeat for more.
    #[arg(long = "point", value_parser = parse_point)]
    pub points: Vec<(f32, f32, bool)>,
    /// A box: X0,Y0,X1,Y1 in frame pixels.
    #[arg(long = "box", value_parser = parse_box)]
    pub rect: Option<[f32; 4]>,
    /// The previous answer's low-resolution logits (a `--low-res` file) to refine.
    #[arg(long)]
    pub mask_input: Option<PathBuf>,
    /// Mask PNG to write: 255 inside (logits > 0), 0 outside, at the image's size.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the chosen mask's logits at frame resolution (float32 H x W `.npy`).
    #[arg(long)]
    pub logits: Option<PathBuf>,
    /// Also write the chosen mask's low-resolution logits (`.npy`, the next `--mask-input`).
    #[arg(long)]
    pub low_res: Option<PathBuf>,
    /// Thermal palette: white-hot, black-hot, ironbow or inferno.
    #[arg(long, default_value = "white-hot", value_parser = parse_palette)]
    pub palette: Palette,
    /// Window for raw 16-bit thermal: LO,HI counts (default: 1st to 99th percentile).
    #[arg(long, value_parser = parse_window)]
    pub window: Option<Window16>,
    /// Backend, ONNX Runtime library and threads.
    #[command(flatten)]
    pub network: NetworkArgs,
}

/// `--on` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnArg {
    /// The RGB image.
    Rgb,
    /// The thermal image.
    Thermal,
    /// Both, fused.
    Both,
}

fn parse_point(s: &str) -> Result<(f32, f32, bool), String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let num = |t: &str| t.parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{t:?} is not a number"));
    match parts.as_slice() {
        [x, y] => Ok((num(x)?, num(y)?, true)),
        [x, y, "+"] => Ok((num(x)?, num(y)?, true)),
        [x, y, "-"] => Ok((num(x)?, num(y)?, false)),
        _ => Err(format!("{s:?}: a point is X,Y or X,Y,+ or X,Y,-")),
    }
}

fn parse_box(s: &str) -> Result<[f32; 4], String> {
    let v: Vec<f32> =
        s.split(',').map(|t| t.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e}"))?;
    match v.as_slice() {
        [x0, y0, x1, y1] => Ok([*x0, *y0, *x1, *y1]),
        _ => Err(format!("{s:?}: a box is X0,Y0,X1,Y1")),
    }
}

fn parse_palette(s: &str) -> Result<Palette, String> {
    Palette::ALL
        .into_iter()
        .find(|p| p.label().to_lowercase().replace(' ', "-") == s.to_lowercase())
        .ok_or_else(|| format!("{s:?}: palettes are white-hot, black-hot, ironbow, inferno"))
}

fn parse_window(s: &str) -> Result<Window16, String> {
    let v: Vec<u16> =
        s.split(',').map(|t| t.trim().parse::<u16>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e}"))?;
    match v.as_slice() {
        [lo, hi] if lo < hi => Ok(Window16 { lo: *lo, hi: *hi }),
        _ => Err(format!("{s:?}: a window is LO,HI counts with LO < HI")),
    }
}

/// Reads the thermal file as the encoder's image: 8-bit as AGC, 16-bit as raw counts.
fn thermal_image(path: &std::path::Path, palette: Palette, window: Option<Window16>) -> Result<(raster::Rgb8, String)> {
    let (_, _, color) = raster::read_png_header(path).with_context(|| format!("cannot read {}", path.display()))?;
    let (image, rendering) = if color == image::ColorType::L16 {
        let raw = raster::read_gray16(path)?;
        let r = ThermalRendering::Raw16 { window, palette };
        (source::render_raw16(&raw, window, palette), r)
    } else {
        let t8: Gray8 = raster::read_gray8(path)?;
        let r = ThermalRendering::Agc8 { palette };
        (source::render_agc8(&t8, palette), r)
    };
    let image = image.with_context(|| format!("{}: cannot render the thermal image", path.display()))?;
    Ok((image, rendering.describe()))
}

/// Runs `segment`.
pub fn run_segment(args: &SegmentArgs) -> Result<()> {
    let on = match args.on {
        OnArg::Rgb => SegmentOn::Rgb,
        OnArg::Thermal => SegmentOn::Thermal,
        OnArg::Both => SegmentOn::Both,
    };
    let needs_rgb = on != SegmentOn::Thermal;
    let needs_thermal = on != SegmentOn::Rgb;
    if needs_rgb && args.rgb.is_none() {
        bail!("--on {} needs --rgb", on.label());
    }
    if needs_thermal && args.thermal.is_none() {
        bail!("--on {} needs --thermal", on.label());
    }
    let started = Instant::now();
    let model: SamModel = load_pair(args.encoder.as_deref(), args.decoder.as_deref(), &args.network.options())?;
    eprintln!("model: {} (loaded in {:.2} s)", model.describe(), started.elapsed().as_secs_f32());
    let mut images = Vec::new();
    if needs_rgb && let Some(path) = &args.rgb {
        images.push((raster::read_rgb8(path)?, "RGB".to_string(), path.clone()));
    }
    if needs_thermal && let Some(path) = &args.thermal {
        let (image, what) = thermal_image(path, args.palette, args.window)?;
        images.push((image, what, path.clone()));
    }
    if let [(a, _, pa), (b, _, pb)] = images.as_slice()
        && a.size() != b.size()
    {
        bail!(
            "{} is {}x{} but {} is {}x{}: both images of a frame must be the same size",
            pa.display(),
            a.size().0,
            a.size().1,
            pb.display(),
            b.size().0,
            b.size().1
        );
    }
    let mut embeddings = Vec::new();
    for (image, what, path) in &images {
        let t = Instant::now();
        let e = model.embed(image).with_context(|| format!("cannot embed {}", path.display()))?;
        eprintln!("embedded {what} ({}) in {:.2} s", path.display(), t.elapsed().as_secs_f32());
        embeddings.push(e);
    }
    let (mh, mw) = model.decoder_flavour.mask_input;
    let previous = match &args.mask_input {
        Some(path) => {
            let (h, w, values) = crate::thermal::npy::read_f32(path, mh * mw)?;
            if (h, w) != (mh, mw) {
                bail!("{}: {h} x {w} logits, the decoder's mask_input is {mh} x {mw}", path.display());
            }
            Some(values)
        }
        None => None,
    };
    let prompt = Prompt { points: args.points.clone(), rect: args.rect, previous };
    let refs: Vec<&_> = embeddings.iter().collect();
    let t = Instant::now();
    let answer = model.segment(&refs, &prompt)?;
    let decode_ms = t.elapsed().as_secs_f64() * 1e3;
    let (h, w) = answer.frame;
    let mask: Vec<u8> = answer.logits.iter().map(|&v| if v > 0.0 { 255 } else { 0 }).collect();
    let plane = Plane::from_pixels(w as u32, h as u32, mask).context("mask size")?;
    raster::save_gray8(&args.out, &plane).with_context(|| format!("cannot write {}", args.out.display()))?;
    if let Some(path) = &args.logits {
        let plane = Plane::from_pixels(w as u32, h as u32, answer.logits.clone()).context("logits size")?;
        crate::thermal::npy::write_f32(path, &plane).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.low_res {
        let plane = Plane::from_pixels(mw as u32, mh as u32, answer.low_res.clone()).context("low-res size")?;
        crate::thermal::npy::write_f32(path, &plane).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "{} px of {w}x{h} ({:.1} %), predicted IoU {:.3}, output {:?}, on {}; decoder {decode_ms:.1} ms; wrote {}",
        answer.area(),
        100.0 * answer.area() as f64 / (w * h).max(1) as f64,
        answer.score,
        answer.chosen,
        on.label(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_boxes_and_windows_parse() {
        assert_eq!(parse_point("10,20").unwrap(), (10.0, 20.0, true));
        assert_eq!(parse_point("10.5, 20,-").unwrap(), (10.5, 20.0, false));
        assert!(parse_point("10").is_err() && parse_point("1,2,x").is_err() && parse_point("nan,1").is_err());
        assert_eq!(parse_box("1,2,3,4").unwrap(), [1.0, 2.0, 3.0, 4.0]);
        assert!(parse_box("1,2,3").is_err());
        assert_eq!(parse_window("100,200").unwrap(), Window16 { lo: 100, hi: 200 });
        assert!(parse_window("200,100").is_err());
        assert_eq!(parse_palette("ironbow").unwrap(), Palette::Ironbow);
        assert_eq!(parse_palette("white-hot").unwrap(), Palette::WhiteHot);
    }
}
