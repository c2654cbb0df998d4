//! Inference backends. tract is compiled in and always works; ONNX Runtime is loaded at run time
//! (the `ort` crate with `load-dynamic`) from `libonnxruntime.so`, so that the program builds and
//! runs with no native library and uses the faster one when it is there.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A backend that runs ONNX graphs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// tract (pure Rust).
    Tract,
    /// ONNX Runtime, loaded from its shared library.
    Ort,
}

impl BackendChoice {
    /// Every choice, in menu order.
    pub const ALL: [BackendChoice; 3] = [BackendChoice::Auto, BackendChoice::Tract, BackendChoice::Ort];

    /// Short name for menus.
    pub fn label(self) -> &'static str {
        match self {
            BackendChoice::Auto => "Auto",
            BackendChoice::Tract => "tract",
            BackendChoice::Ort => "ONNX Runtime",
        }
    }

    /// One line for tooltips.
    pub fn describe(self) -> &'static str {
        match self {
            BackendChoice::Auto => "Auto (ONNX Runtime if found, else tract)",
            BackendChoice::Tract => "tract (built in)",
            BackendChoice::Ort => "ONNX Runtime",
        }
    }
}

impl Backend {
    /// Name for the CLI and status lines.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Tract => "tract",
            Backend::Ort => "onnxruntime",
        }
    }
}

/// Which backend to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BackendChoice {
    /// ONNX Runtime when its library is found, else tract.
    #[default]
    Auto,
    /// tract.
    Tract,
    /// ONNX Runtime; an error when its library is not found.
    Ort,
}

/// Where the ONNX Runtime library is looked for. A `configured` path, else `ORT_DYLIB_PATH`, is
/// the only candidate when given (an explicit choice that fails is reported, not replaced); else
/// next to the program (and in its `lib/`), then a Python `onnxruntime` wheel's library under the
/// virtual environment's, the user's and the system's site-packages.
pub fn ort_candidates(configured: Option<&Path>) -> Vec<PathBuf> {
    if let Some(p) = configured {
        return vec![p.to_path_buf()];
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return vec![PathBuf::from(p)];
    }
    let mut folders = Vec::new();
    if let Some(dir) = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_path_buf)) {
        folders.push(dir.join("lib"));
        folders.push(dir);
    }
    for root in python_site_packages() {
        folders.push(root.join("onnxruntime").join("capi"));
    }
    folders.into_iter().flat_map(|dir| library_files(&dir)).collect()
}

/// `libonnxruntime.so` and its versioned names in `dir`, newest name first.
fn library_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                let lib = format!("{}onnxruntime{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
                n == lib || (n.starts_with(&lib) && n[lib.len()..].starts_with('.'))
            })
        })
        .collect();
    found.sort();
    found.reverse();
    found
}

/// site-packages folders of the usual Python installs (no Python is run).
fn python_site_packages() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Some(venv) = std::env::var_os("VIRTUAL_ENV") {
        roots.push(PathBuf::from(venv).join("lib"));
    }
    if let Some(home) = std::env::var_os("HOME") {
        roots.push(PathBuf::from(&home).join(".local/lib"));
        if let Ok(versions) = std::fs::read_dir(PathBuf::from(&home).join(".pyenv/versions")) {
            roots.extend(versions.filter_map(|v| v.ok().map(|v| v.path().join("lib"))));
        }
    }
    roots.extend(["/usr/local/lib", "/usr/lib"].map(PathBuf::from));
    let mut out = Vec::new();
    for root in roots {
        let Ok(entries) = std::fs::read_dir(&root) else { continue };
        for e in entries.filter_map(Result::ok) {
            let name = e.file_name();
            if name.to_string_lossy().starts_with("python3") {
                out.push(e.path().join("site-packages"));
                out.push(e.path().join("dist-packages"));
            }
        }
    }
    out
}

static ORT_ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The process's ONNX Runtime environment, loading the library on first use from the first
/// candidate that loads. The outcome of the first call is kept for the process (ONNX Runtime can
/// be loaded once), so a later `configured` path is ignored.
pub fn ort_environment(configured: Option<&Path>) -> Result<&'static ort::environment::Environment, String> {
    ORT_ENVIRONMENT
        .get_or_init(|| {
            let candidates = ort_candidates(configured);
            let mut tried = Vec::new();
            for path in &candidates {
                match ort::init_from(path) {
                    Ok(builder) => {
                        return builder
                            .with_name("rgbt-label")
                            .build()
                            .map_err(|e| format!("ONNX Runtime from {}: {e}", path.display()));
                    }
                    Err(e) => tried.push(format!("{}: {e}", path.display())),
                }
            }
            Err(if tried.is_empty() {
                "ONNX Runtime library (libonnxruntime.so) not found: set ORT_DYLIB_PATH, put it next to the \
                 program, or `pip install onnxruntime`; or use --backend tract"
                    .to_string()
            } else {
                format!("ONNX Runtime could not be loaded: {}", tried.join("; "))
            })
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// An ONNX Runtime session for a serialised graph, with all graph optimisations.
pub fn ort_session(
    env: &ort::environment::Environment,
    model: &[u8],
    threads: usize,
) -> Result<ort::session::Session, String> {
    let fail = |e: ort::Error<ort::session::builder::SessionBuilder>| e.to_string();
    ort::session::Session::builder(env)
        .map_err(|e| e.to_string())?
        .with_optimization_level(ort::session::builder::GraphOptimizationLevel::All)
        .map_err(fail)?
        .with_intra_threads(threads.max(1))
        .map_err(fail)?
        .commit_from_memory(model)
        .map_err(|e| e.to_string())
}

/// Runs a session with one float input of `shape` (borrowed, not copied) and hands its first
/// output, flattened, to `f` (so the caller can read the logits where ONNX Runtime wrote them).
pub fn ort_run_with<R>(
    session: &mut ort::session::Session,
    shape: [usize; 4],
    input: &[f32],
    f: impl FnOnce(&[f32]) -> R,
) -> Result<R, String> {
    let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
    let tensor = ort::value::TensorRef::from_array_view((dims, input)).map_err(|e| e.to_string())?;
    let name = session.inputs().first().map(|i| i.name().to_owned()).ok_or("the graph has no input")?;
    let outputs = session.run(ort::inputs![name => tensor]).map_err(|e| e.to_string())?;
    let (_, data) = outputs[0].try_extract_tensor::<f32>().map_err(|e| e.to_string())?;
    Ok(f(data))
}
