//! DJI's Thermal SDK (`libdirp.so` / `libdirp.dll`), loaded at run time where the user points at
//! it (`--dji-sdk PATH`, the app's setting, or `RGBT_LABEL_DJI_SDK`), as ONNX Runtime is. DJI does
//! not publish how an R-JPEG's counts become °C; its library does the conversion from a curve
//! stored in the file. rgbt-label asks it for every pixel's °C (`dirp_measure_ex`) with the object
//! parameters the dataset chose, and keeps the answer as a per-count table, so that registered
//! and resampled counts convert as FLIR's do. Nothing of DJI's is shipped or needed to build.
//!
//! The functions used, as `dirp_api.h` (SDK 1.x, MIT) declares them: `dirp_create_from_rjpeg`,
//! `dirp_destroy`, `dirp_get_rjpeg_resolution`, `dirp_get_measurement_params`,
//! `dirp_set_measurement_params`, `dirp_measure_ex`.

use std::collections::HashMap;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use super::ThermalError;
use super::temperature::{CelsiusTable, ObjectOverrides, ObjectParams};
use crate::base::raster::Gray16;

/// The environment variable naming DJI's library (or the SDK folder) when no option does.
pub const ENV_VAR: &str = "RGBT_LABEL_DJI_SDK";

/// How far apart two pixels of one count may be in DJI's answer for it to be kept as a per-count
/// table, °C (`dirp_measure` itself rounds to 0.1 °C).
pub const MAX_SPREAD_C: f32 = 0.05;

type Handle = *mut c_void;
type CreateFn = unsafe extern "C" fn(*const u8, i32, *mut Handle) -> i32;
type DestroyFn = unsafe extern "C" fn(Handle) -> i32;
type ResolutionFn = unsafe extern "C" fn(Handle, *mut Resolution) -> i32;
type ParamsFn = unsafe extern "C" fn(Handle, *mut MeasurementParams) -> i32;
type SetParamsFn = unsafe extern "C" fn(Handle, *const MeasurementParams) -> i32;
type MeasureFn = unsafe extern "C" fn(Handle, *mut f32, i32) -> i32;

/// `dirp_resolotion_t` (packed, as the header declares it).
#[repr(C, packed)]
#[derive(Clone, Copy, Default)]
struct Resolution {
    width: i32,
    height: i32,
}

/// `dirp_measurement_params_t` (packed).
#[repr(C, packed)]
#[derive(Clone, Copy, Default)]
struct MeasurementParams {
    distance: f32,
    humidity: f32,
    emissivity: f32,
    reflection: f32,
}

/// The object parameters DJI's library takes, with the ranges `dirp_api.h` gives.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DjiParams {
    /// Distance to the target, metres (1-25).
    pub distance_m: f32,
    /// Relative humidity, percent (20-100).
    pub humidity_percent: f32,
    /// Emissivity (0.10-1.00).
    pub emissivity: f32,
    /// Reflected temperature, °C (-40-500).
    pub reflected_c: f32,
}

impl DjiParams {
    /// As rgbt-label's object parameters (DJI takes no air or window temperature: NaN).
    pub fn object(&self) -> ObjectParams {
        ObjectParams {
            emissivity: self.emissivity as f64,
            object_distance_m: self.distance_m as f64,
            reflected_temperature_c: self.reflected_c as f64,
            atmospheric_temperature_c: f64::NAN,
            ir_window_temperature_c: f64::NAN,
            ir_window_transmission: 1.0,
            relative_humidity: self.humidity_percent as f64 / 100.0,
        }
    }

    /// These parameters with a dataset's overrides, refused where DJI's library would refuse
    /// them (outside its ranges, or an air temperature, which it does not take).
    pub fn with(self, overrides: &ObjectOverrides) -> Result<Self, String> {
        if let Some(air) = overrides.atmospheric_temperature_c {
            return Err(format!(
                "the air temperature override ({air} °C) cannot be used: DJI's library takes no air temperature"
            ));
        }
        let check = |name: &str, value: f64, lo: f64, hi: f64, unit: &str| -> Result<f32, String> {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(value as f32)
            } else {
                Err(format!("{name} {value}{unit} is outside the {lo}-{hi}{unit} DJI's library takes"))
            }
        };
        let mut out = self;
        if let Some(v) = overrides.object_distance_m {
            out.distance_m = check("the distance", v, 1.0, 25.0, " m")?;
        }
        if let Some(v) = overrides.relative_humidity {
            out.humidity_percent = check("the humidity", v * 100.0, 20.0, 100.0, " %")?;
        }
        if let Some(v) = overrides.emissivity {
            out.emissivity = check("the emissivity", v, 0.1, 1.0, "")?;
        }
        if let Some(v) = overrides.reflected_temperature_c {
            out.reflected_c = check("the reflected temperature", v, -40.0, 500.0, " °C")?;
        }
        Ok(out)
    }
}

/// DJI's library, loaded.
pub struct DjiSdk {
    /// The library file.
    pub path: PathBuf,
    create: CreateFn,
    destroy: DestroyFn,
    resolution: ResolutionFn,
    get_params: ParamsFn,
    set_params: SetParamsFn,
    measure: MeasureFn,
    /// DJI does not say its library is thread-safe: one call at a time.
    lock: Mutex<()>,
    // Kept for the function pointers above; never unloaded (a library's threads or atexit
    // handlers may outlive an unload).
    _library: libloading::Library,
    _dependencies: Vec<libloading::Library>,
}

impl std::fmt::Debug for DjiSdk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DjiSdk").field("path", &self.path).finish_non_exhaustive()
    }
}

/// What DJI's error codes mean (`dirp_ret_code_e`).
fn code_meaning(code: i32) -> &'static str {
    match code {
        -1 => "out of memory",
        -2 => "a NULL pointer",
        -3 => "invalid parameters",
        -4 => "invalid RAW in the R-JPEG",
        -5 => "invalid header in the R-JPEG",
        -6 => "invalid curve LUT in the R-JPEG",
        -7 => "the R-JPEG cannot be parsed",
        -8 => "wrong size",
        -9 => "invalid handle",
        -10 => "wrong input image format",
        -11 => "wrong output image format",
        -12 => "a function this camera does not support",
        -13 => "preliminary conditions not met",
        -14 => "the SDK's activation failed",
        _ => "an error DJI's header does not name",
    }
}

/// The library file inside what the user named: the file itself, or in an SDK folder its
/// `libdirp` (also in the SDK's `utility/bin/<os>/release_x64/`).
fn library_file(named: &Path) -> Option<PathBuf> {
    if named.is_file() {
        return Some(named.to_owned());
    }
    let file = format!("{}dirp{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
    let os = if cfg!(windows) { "windows" } else { "linux" };
    [named.to_owned(), named.join("utility").join("bin").join(os).join("release_x64")]
        .into_iter()
        .map(|dir| dir.join(&file))
        .find(|p| p.is_file())
}

impl DjiSdk {
    /// Loads DJI's library from `named` (the library file, or the SDK folder).
    pub fn load(named: &Path) -> Result<Self, ThermalError> {
        let failed = |problem: String| ThermalError::DjiSdk { path: named.to_owned(), problem };
        let path = library_file(named).ok_or_else(|| {
            failed(if named.exists() {
                format!(
                    "no {}dirp{} in this folder (nor in its utility/bin/…/release_x64)",
                    std::env::consts::DLL_PREFIX,
                    std::env::consts::DLL_SUFFIX
                )
            } else {
                "no such file or folder".into()
            })
        })?;
        // SAFETY: loading runs the library's initialisers; the user named this file as DJI's
        // library, as they name ONNX Runtime's.
        let (library, dependencies) = match unsafe { libloading::Library::new(&path) } {
            Ok(library) => (library, Vec::new()),
            Err(first) => {
                // DJI's libdirp needs its sibling libraries (libv_*.so) and has no RPATH to them:
                // loaded first, the dynamic linker finds them by name.
                let dependencies = load_siblings(&path);
                match unsafe { libloading::Library::new(&path) } {
                    Ok(library) => (library, dependencies),
                    Err(_) => return Err(failed(format!("cannot load {}: {first}", path.display()))),
                }
            }
        };
        macro_rules! symbol {
            ($name:literal, $ty:ty) => {{
                // SAFETY: the type is the function's as dirp_api.h declares it.
                let symbol = unsafe { library.get::<$ty>($name.as_bytes()) }.map_err(|_| {
                    failed(format!("{} has no function {} (is it DJI's libdirp?)", path.display(), $name))
                })?;
                *symbol
            }};
        }
        let create = symbol!("dirp_create_from_rjpeg", CreateFn);
        let destroy = symbol!("dirp_destroy", DestroyFn);
        let resolution = symbol!("dirp_get_rjpeg_resolution", ResolutionFn);
        let get_params = symbol!("dirp_get_measurement_params", ParamsFn);
        let set_params = symbol!("dirp_set_measurement_params", SetParamsFn);
        let measure = symbol!("dirp_measure_ex", MeasureFn);
        Ok(Self {
            path,
            create,
            destroy,
            resolution,
            get_params,
            set_params,
            measure,
            lock: Mutex::new(()),
            _library: library,
            _dependencies: dependencies,
        })
    }

    /// The file's own object parameters, as DJI's library reads them from `rjpeg` (the whole
    /// R-JPEG file at `file`).
    pub fn file_params(&self, rjpeg: &[u8], file: &Path) -> Result<DjiParams, ThermalError> {
        self.with_handle(rjpeg, file, |h, call| {
            let mut p = MeasurementParams::default();
            // SAFETY: `h` is live; `p` is a writable dirp_measurement_params_t.
            call("dirp_get_measurement_params", unsafe { (self.get_params)(h, &mut p) })?;
            Ok(params_of(p))
        })
    }

    /// Every pixel of `raw` (the file's counts, read by [`super::dji`]) in °C as DJI's library
    /// measures them with the file's parameters and `overrides`, kept as a per-count table, and
    /// the parameters used.
    pub fn celsius_table(
        &self,
        rjpeg: &[u8],
        raw: &Gray16,
        file: &Path,
        overrides: &ObjectOverrides,
    ) -> Result<(CelsiusTable, DjiParams), ThermalError> {
        let failed = |problem: String| ThermalError::DjiSdk { path: file.to_owned(), problem };
        let (celsius, params) = self.with_handle(rjpeg, file, |h, call| {
            let mut size = Resolution::default();
            // SAFETY: `h` is live; `size` is a writable dirp_resolotion_t.
            call("dirp_get_rjpeg_resolution", unsafe { (self.resolution)(h, &mut size) })?;
            let (w, h_px) = (size.width, size.height);
            if (w as i64, h_px as i64) != (raw.width() as i64, raw.height() as i64) {
                return Err(failed(format!(
                    "DJI's library reads the image as {w}x{h_px}, its raw block holds {}x{}",
                    raw.width(),
                    raw.height()
                )));
            }
            let mut p = MeasurementParams::default();
            // SAFETY: as above.
            call("dirp_get_measurement_params", unsafe { (self.get_params)(h, &mut p) })?;
            let params = params_of(p).with(overrides).map_err(&failed)?;
            if !overrides.is_empty() {
                let set = MeasurementParams {
                    distance: params.distance_m,
                    humidity: params.humidity_percent,
                    emissivity: params.emissivity,
                    reflection: params.reflected_c,
                };
                // SAFETY: `set` is a readable dirp_measurement_params_t.
                call("dirp_set_measurement_params", unsafe { (self.set_params)(h, &set) })?;
            }
            let n = raw.pixels().len();
            let bytes = i32::try_from(n * 4).map_err(|_| failed(format!("{w}x{h_px} is too large")))?;
            let mut celsius = vec![f32::NAN; n];
            // SAFETY: `celsius` holds `bytes` bytes of f32, the size passed.
            call("dirp_measure_ex", unsafe { (self.measure)(h, celsius.as_mut_ptr(), bytes) })?;
            Ok((celsius, params))
        })?;
        let table = CelsiusTable::from_measured(raw, &celsius).map_err(|spread| {
            failed(format!(
                "DJI's library gives one count temperatures {spread:.3} °C apart (more than {MAX_SPREAD_C} °C): \
                 they cannot be kept per count"
            ))
        })?;
        Ok((table, params))
    }

    /// Runs `body` with a handle on `rjpeg`, destroyed afterwards; `body`'s `call` turns a
    /// return code into an error naming the call.
    fn with_handle<T>(
        &self,
        rjpeg: &[u8],
        file: &Path,
        body: impl FnOnce(Handle, &dyn Fn(&'static str, i32) -> Result<(), ThermalError>) -> Result<T, ThermalError>,
    ) -> Result<T, ThermalError> {
        let call = |name: &'static str, code: i32| -> Result<(), ThermalError> {
            if code == 0 {
                Ok(())
            } else {
                Err(ThermalError::DjiSdk {
                    path: file.to_owned(),
                    problem: format!("DJI's library: {name} returned {code} ({})", code_meaning(code)),
                })
            }
        };
        let size = i32::try_from(rjpeg.len()).map_err(|_| ThermalError::DjiSdk {
            path: file.to_owned(),
            problem: format!("{} bytes is more than DJI's library takes", rjpeg.len()),
        })?;
        let _one_at_a_time = self.lock.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        let mut handle: Handle = std::ptr::null_mut();
        // SAFETY: `rjpeg` outlives the handle (destroyed below, before this returns).
        call("dirp_create_from_rjpeg", unsafe { (self.create)(rjpeg.as_ptr(), size, &mut handle) })?;
        if handle.is_null() {
            return Err(ThermalError::DjiSdk {
                path: file.to_owned(),
                problem: "DJI's library: dirp_create_from_rjpeg gave no handle".into(),
            });
        }
        let result = body(handle, &call);
        // SAFETY: the handle came from dirp_create_from_rjpeg and is destroyed once.
        unsafe { (self.destroy)(handle) };
        result
    }
}

fn params_of(p: MeasurementParams) -> DjiParams {
    DjiParams {
        distance_m: p.distance,
        humidity_percent: p.humidity,
        emissivity: p.emissivity,
        reflected_c: p.reflection,
    }
}

/// Loads DJI's `libv_*` libraries beside `library`, each after those it needs (passes until no
/// more load).
fn load_siblings(library: &Path) -> Vec<libloading::Library> {
    let Some(dir) = library.parent() else { return Vec::new() };
    let mut pending: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        let n = n.to_ascii_lowercase();
                        (n.starts_with("libv_") || n.starts_with("v_")) && n.contains(std::env::consts::DLL_SUFFIX)
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    pending.sort();
    let mut loaded = Vec::new();
    loop {
        let before = pending.len();
        // SAFETY: DJI's own libraries beside the one the user named.
        pending.retain(|p| match unsafe { libloading::Library::new(p) } {
            Ok(lib) => {
                loaded.push(lib);
                false
            }
            Err(_) => true,
        });
        if pending.is_empty() || pending.len() == before {
            return loaded;
        }
    }
}

/// The library the user chose (`None`: the environment's, if any).
static CHOSEN: Mutex<Option<PathBuf>> = Mutex::new(None);
/// Libraries loaded, by the path the user named (each loaded once per process).
static LOADED: OnceLock<Mutex<HashMap<PathBuf, Arc<DjiSdk>>>> = OnceLock::new();

/// Chooses DJI's library for this process (the CLI's `--dji-sdk`, the app's setting); `None`
/// falls back to `RGBT_LABEL_DJI_SDK`.
pub fn choose(path: Option<PathBuf>) {
    *CHOSEN.lock().unwrap_or_else(|p| p.into_inner()) = path.filter(|p| !p.as_os_str().is_empty());
}

/// The library chosen for this process, if any (not the environment's).
pub fn chosen() -> Option<PathBuf> {
    CHOSEN.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

/// Where DJI's library is to be loaded from: the chosen path, else `RGBT_LABEL_DJI_SDK`.
pub fn configured() -> Option<PathBuf> {
    chosen().or_else(|| std::env::var_os(ENV_VAR).filter(|v| !v.is_empty()).map(PathBuf::from))
}

/// DJI's library as configured, loaded on first use: `Ok(None)` where none is configured, an
/// error naming the path where it does not load.
pub fn active() -> Result<Option<Arc<DjiSdk>>, ThermalError> {
    let Some(named) = configured() else { return Ok(None) };
    let loaded = LOADED.get_or_init(|| Mutex::new(HashMap::new()));
    let mut loaded = loaded.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(sdk) = loaded.get(&named) {
        return Ok(Some(sdk.clone()));
    }
    let sdk = Arc::new(DjiSdk::load(&named)?);
    loaded.insert(named, sdk.clone());
    Ok(Some(sdk))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file_params() -> DjiParams {
        DjiParams { distance_m: 5.0, humidity_percent: 70.0, emissivity: 1.0, reflected_c: 23.0 }
    }

    #[test]
    fn overrides_outside_djis_ranges_are_refused_and_air_is_named() {
        let ok = ObjectOverrides {
            emissivity: Some(0.95),
            object_distance_m: Some(12.0),
            relative_humidity: Some(0.5),
            reflected_temperature_c: Some(-10.0),
            ..Default::default()
        };
        let p = file_params().with(&ok).unwrap();
        assert_eq!((p.emissivity, p.distance_m, p.humidity_percent, p.reflected_c), (0.95, 12.0, 50.0, -10.0));
        for (bad, word) in [
            (ObjectOverrides { object_distance_m: Some(30.0), ..Default::default() }, "1-25 m"),
            (ObjectOverrides { relative_humidity: Some(0.1), ..Default::default() }, "20-100 %"),
            (ObjectOverrides { emissivity: Some(f64::NAN), ..Default::default() }, "emissivity"),
            (ObjectOverrides { reflected_temperature_c: Some(900.0), ..Default::default() }, "-40-500 °C"),
            (ObjectOverrides { atmospheric_temperature_c: Some(20.0), ..Default::default() }, "no air temperature"),
        ] {
            let e = file_params().with(&bad).unwrap_err();
            assert!(e.contains(word), "{e}");
        }
    }

    #[test]
    fn a_missing_library_is_named_and_a_folder_without_libdirp_says_so() {
        let e = DjiSdk::load(Path::new("/nonexistent/dji_thermal_sdk")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/dji_thermal_sdk") && e.contains("no such file"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = DjiSdk::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("no libdirp") || e.contains("dirp.dll"), "{e}");
        // A file that is not a library.
        let not = dir.path().join("libdirp.so");
        std::fs::write(&not, b"not a library").unwrap();
        let e = DjiSdk::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("cannot load") && e.contains("libdirp.so"), "{e}");
    }
}
