//! Finding a Python with PyTorch: `--python PATH`, then `RGBT_LABEL_PYTHON`, then `python3` on PATH;
//! [`check`] says what is missing and the exact command that installs it. Nothing is downloaded at
//! run time.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::TrainError;

/// The pinned packages the trainer needs (trainer/requirements.txt).
pub const REQUIREMENTS: &str = include_str!("../../trainer/requirements.txt");

/// What the interpreter has.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PythonReport {
    /// The interpreter.
    pub python: PathBuf,
    /// Where it was found (`--python`, `RGBT_LABEL_PYTHON`, `PATH`).
    pub found_by: String,
    /// Its version.
    pub version: String,
    /// torch's version.
    pub torch: String,
    /// How many CUDA GPUs PyTorch sees (`None`: not asked, [`Probe::Quick`]).
    pub cuda_devices: Option<usize>,
}

/// How thoroughly [`check`] looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Probe {
    /// The packages are installed (found, with their versions) without importing them: 0.1 s
    /// instead of the 1.5-3 s an `import torch` takes, which every training start would pay.
    Quick,
    /// torch, numpy and Pillow imported, and the CUDA GPUs counted (`train --check`, `--device
    /// cuda`, the GUI's check in the background).
    Importing,
}

/// The `pip install` line for the pinned requirements.
pub fn pip_command(python: &Path) -> String {
    let packages: Vec<&str> =
        REQUIREMENTS.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).collect();
    format!("{} -m pip install {}", python.display(), packages.join(" "))
}

/// The interpreter to use, and how it was found.
pub fn locate(explicit: Option<&Path>) -> (PathBuf, String) {
    if let Some(p) = explicit {
        return (p.to_owned(), "--python".into());
    }
    if let Some(p) = std::env::var_os("RGBT_LABEL_PYTHON").filter(|p| !p.is_empty()) {
        return (PathBuf::from(p), "RGBT_LABEL_PYTHON".into());
    }
    (PathBuf::from("python3"), "PATH".into())
}

/// Runs the interpreter once to see whether the trainer can run: Python 3.10 or later with torch,
/// numpy and Pillow installed ([`Probe::Quick`]) or importable ([`Probe::Importing`]). The error
/// says what is missing and how to install it.
pub fn check(explicit: Option<&Path>, probe: Probe) -> Result<PythonReport, TrainError> {
    let (python, found_by) = locate(explicit);
    let importing = "import json, sys\n\
        out = {'version': sys.version.split()[0], 'missing': []}\n\
        for name in ('torch', 'numpy', 'PIL'):\n    \
            try:\n        __import__(name)\n    \
            except Exception as e:\n        out['missing'].append(f'{name} ({type(e).__name__}: {e})')\n\
        if not out['missing']:\n    \
            import torch\n    out['torch'] = torch.__version__\n    \
            out['cuda'] = torch.cuda.device_count() if torch.cuda.is_available() else 0\n\
        print(json.dumps(out))\n";
    let quick = "import json, sys, importlib.util, importlib.metadata\n\
        out = {'version': sys.version.split()[0], 'missing': []}\n\
        for name in ('torch', 'numpy', 'PIL'):\n    \
            if importlib.util.find_spec(name) is None:\n        out['missing'].append(f'{name} (not installed)')\n\
        if not out['missing']:\n    \
            out['torch'] = importlib.metadata.version('torch')\n\
        print(json.dumps(out))\n";
    let script = if probe == Probe::Quick { quick } else { importing };
    let output = Command::new(&python).args(["-c", script]).output().map_err(|e| {
        TrainError::Python(format!(
            "cannot run {} (found by {found_by}): {e}. Install Python 3 and PyTorch, then point rgbt-label at \
             it with --python PATH or RGBT_LABEL_PYTHON; the packages: {}",
            python.display(),
            pip_command(Path::new("python3"))
        ))
    })?;
    let text = String::from_utf8_lossy(&output.stdout);
    let Some(report) = text.lines().rev().find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()) else {
        return Err(TrainError::Python(format!(
            "{} (found by {found_by}) did not answer: {}",
            python.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    };
    let missing: Vec<String> = report["missing"]
        .as_array()
        .map(|m| m.iter().filter_map(|v| v.as_str().map(str::to_owned)).collect())
        .unwrap_or_default();
    if !missing.is_empty() {
        return Err(TrainError::Python(format!(
            "{} (found by {found_by}) lacks {}; install the trainer's pinned packages with:\n  {}",
            python.display(),
            missing.join(", "),
            pip_command(&python)
        )));
    }
    let field = |k: &str| report[k].as_str().unwrap_or_default().to_owned();
    Ok(PythonReport {
        python,
        found_by,
        version: field("version"),
        torch: field("torch"),
        cuda_devices: report["cuda"].as_u64().map(|n| n as usize),
    })
}

impl PythonReport {
    /// Checks that `device` (`cpu` or `cuda`) can be used with this interpreter.
    pub fn check_device(&self, device: &str) -> Result<(), TrainError> {
        match device {
            "cpu" => Ok(()),
            "cuda" if self.cuda_devices.unwrap_or(0) > 0 => Ok(()),
            "cuda" => Err(TrainError::Python(format!(
                "the CUDA device was asked for, but {} sees no CUDA GPU (torch {}): train on the CPU",
                self.python.display(),
                self.torch
            ))),
            other => Err(TrainError::Recipe(format!("device {other:?}: expected cpu or cuda"))),
        }
    }
}
