//! The one home of every on-disk path rgbt-label reads or writes beside a frame's images, and of
//! the dataset config file, which is parsed once when the dataset opens.
//!
//! ```text
//! <root>/rgbt-label.json                          DatasetConfig: classes, allow_self_verify
//! <split>/labels/<name>.png                        FrameEntry::label_path
//! <split>/labels_orig/<name>.png                   the first original of an overwritten label
//! <split>/review/<name>.json                       review sidecar
//! <split>/review/<name>.lock                       edit lease
//! <split>/review/versions/<name>/<sha>.png         label kept at each submit / resubmit / verify
//! <split>/predictions/<model>/<name>.png           stored prediction (class ids)
//! <split>/predictions/<model>/confidence/<name>.png  its top-class confidence
//! <split>/predictions/<model>/uncertainty/<name>.json  its per-frame uncertainty (ranks frames)
//! <split>/scribbles/<name>.png                     the GUI's training scribbles
//! ```
//!
//! `<split>` is the folder that holds `labels/` (for MFNet, the dataset root).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::layout::{DatasetError, FrameEntry};
use crate::base::classes::{Class, ClassSet, ClassSetError};

/// Name of the optional per-dataset settings file at the root.
pub const DATASET_CONFIG_FILE: &str = "rgbt-label.json";
/// Folder beside `labels/` that holds sidecars, leases and kept label versions.
pub const REVIEW_DIR: &str = "review";
/// Folder beside `labels/` that holds stored prediction sets, one folder per model.
pub const PREDICTIONS_DIR: &str = "predictions";
/// Folder beside `labels/` that holds the GUI's training scribbles.
pub const SCRIBBLES_DIR: &str = "scribbles";
/// Folder beside `labels/` where the first original of an overwritten label is kept.
pub const LABELS_ORIG_DIR: &str = "labels_orig";

impl FrameEntry {
    /// An entry with no image files and its label at `<root>/<split>/labels/<name>.png`: tests.
    #[cfg(test)]
    pub(crate) fn bare(root: &Path, split: &str, name: &str) -> Self {
        FrameEntry::new(name.into(), split.into(), std::sync::Arc::new(super::FrameFolders::pst900(&root.join(split))))
    }

    /// The folder that holds this frame's `labels/` (for MFNet, the dataset root).
    pub fn split_dir(&self) -> PathBuf {
        self.label_path().parent().and_then(Path::parent).unwrap_or(Path::new(".")).to_owned()
    }

    fn file_png(&self) -> String {
        format!("{}.png", self.name)
    }

    /// `<split>/labels_orig/<name>.png`: the first original of an overwritten label.
    pub fn original_label_path(&self) -> PathBuf {
        self.split_dir().join(LABELS_ORIG_DIR).join(self.label_path().file_name().unwrap_or_default())
    }

    /// `<split>/review/<name>.json`: the frame's review sidecar.
    pub fn sidecar_path(&self) -> PathBuf {
        self.split_dir().join(REVIEW_DIR).join(format!("{}.json", self.name))
    }

    /// `<split>/review/<name>.lock`: the frame's edit lease.
    pub fn lease_path(&self) -> PathBuf {
        self.split_dir().join(REVIEW_DIR).join(format!("{}.lock", self.name))
    }

    /// `<split>/review/versions/<name>/<hash>.png`: the label as it was at a submit or verify.
    pub fn version_path(&self, hash: &str) -> PathBuf {
        self.split_dir().join(REVIEW_DIR).join("versions").join(&self.name).join(format!("{hash}.png"))
    }

    /// `<split>/predictions/<model>/<name>.png` and `.../confidence/<name>.png`: where `model`'s
    /// prediction and confidence for this frame are stored.
    pub fn prediction_paths(&self, model: &str) -> (PathBuf, PathBuf) {
        let dir = predictions_dir(&self.split_dir()).join(model);
        (dir.join(self.file_png()), dir.join("confidence").join(self.file_png()))
    }

    /// `<split>/predictions/<model>/uncertainty/<name>.json`: the per-frame uncertainty of
    /// `model`'s prediction (mean margin and entropy), which ranks frames least certain first.
    pub fn uncertainty_path(&self, model: &str) -> PathBuf {
        predictions_dir(&self.split_dir()).join(model).join("uncertainty").join(format!("{}.json", self.name))
    }

    /// `<split>/scribbles/<name>.png`: where the GUI keeps this frame's training scribbles.
    pub fn scribble_path(&self) -> PathBuf {
        self.split_dir().join(SCRIBBLES_DIR).join(self.file_png())
    }
}

impl FrameEntry {
    /// Checks that `<split>/review/` (where sidecars, leases and kept versions are written) does
    /// not lead out of the split folder: in a shared dataset folder a symlink planted there would
    /// make every workflow action write elsewhere. A `review/` that does not exist yet is fine.
    pub fn check_review_dir(&self) -> std::io::Result<()> {
        let split = self.split_dir();
        let review = split.join(REVIEW_DIR);
        let Ok(meta) = std::fs::symlink_metadata(&review) else { return Ok(()) };
        if !meta.file_type().is_symlink() {
            return Ok(());
        }
        let (inside, target) = (split.canonicalize()?, review.canonicalize()?);
        if target.starts_with(&inside) {
            Ok(())
        } else {
            Err(std::io::Error::new(
                std::io::ErrorKind::PermissionDenied,
                format!("{} is a symlink to {}, outside the dataset", review.display(), target.display()),
            ))
        }
    }
}

/// `<split>/predictions/`: the folder whose subfolders are stored prediction sets.
pub fn predictions_dir(split_dir: &Path) -> PathBuf {
    split_dir.join(PREDICTIONS_DIR)
}

/// The dataset's `rgbt-label.json`, every key optional. Read once by [`super::Dataset::open`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DatasetConfig {
    /// A class set replacing the format's, when the file has `classes`.
    pub classes: Option<ClassSet>,
    /// Verifiers may verify labels they submitted themselves (default false).
    pub allow_self_verify: bool,
    /// For folders of camera files: mappings per camera model and object parameters.
    pub thermal_camera: super::camera::CameraSettings,
}

impl DatasetConfig {
    /// Reads `<root>/rgbt-label.json`; the default config when the file does not exist. Malformed
    /// JSON, a wrong type or an invalid class set is an error naming the file.
    pub fn load(root: &Path) -> Result<Self, ClassSetError> {
        let path = root.join(DATASET_CONFIG_FILE);
        if !path.exists() {
            return Ok(Self::default());
        }
        Self::read(&path)
    }

    /// Parses one config file.
    pub fn read(path: &Path) -> Result<Self, ClassSetError> {
        #[derive(Deserialize)]
        struct ConfigFile {
            #[serde(default)]
            name: Option<String>,
            #[serde(default)]
            classes: Option<Vec<Class>>,
            #[serde(default)]
            allow_self_verify: bool,
            #[serde(default)]
            thermal_camera: super::camera::CameraSettings,
        }
        let text = crate::base::files::read_bounded_text(path, crate::base::files::MAX_SMALL_FILE)
            .map_err(|source| ClassSetError::Io { path: path.to_owned(), source })?;
        let parsed: ConfigFile =
            serde_json::from_str(&text).map_err(|source| ClassSetError::Json { path: path.to_owned(), source })?;
        let classes = parsed
            .classes
            .map(|classes| ClassSet::from_classes(parsed.name.unwrap_or_else(|| "custom".into()), classes))
            .transpose()
            .map_err(|reason| ClassSetError::Invalid { path: path.to_owned(), reason })?;
        for (model, mapping) in &parsed.thermal_camera.mappings {
            mapping.check().map_err(|why| ClassSetError::Invalid {
                path: path.to_owned(),
                reason: format!("thermal_camera.mappings[{model:?}]: {why}"),
            })?;
        }
        Ok(Self { classes, allow_self_verify: parsed.allow_self_verify, thermal_camera: parsed.thermal_camera })
    }
}

/// Writes `settings` as the `thermal_camera` key of `<root>/rgbt-label.json` (atomically), keeping
/// every other key of the file.
pub fn save_camera_settings(root: &Path, settings: &super::camera::CameraSettings) -> Result<(), DatasetError> {
    let path = root.join(DATASET_CONFIG_FILE);
    let write_err = |source: std::io::Error| DatasetError::ConfigWrite { path: path.clone(), source };
    let mut value: serde_json::Value = if path.exists() {
        let text = crate::base::files::read_bounded_text(&path, crate::base::files::MAX_SMALL_FILE)
            .map_err(|source| DatasetError::Io { path: path.clone(), source })?;
        serde_json::from_str(&text)
            .map_err(|source| DatasetError::Classes(ClassSetError::Json { path: path.clone(), source }))?
    } else {
        serde_json::json!({})
    };
    let Some(object) = value.as_object_mut() else {
        return Err(write_err(std::io::Error::other("the file is not a JSON object")));
    };
    object.insert(
        "thermal_camera".into(),
        serde_json::to_value(settings).map_err(|e| write_err(std::io::Error::other(e)))?,
    );
    let text = serde_json::to_string_pretty(&value).map_err(|e| write_err(std::io::Error::other(e)))?;
    crate::base::raster::write_file_atomic(&path, format!("{text}\n").as_bytes()).map_err(write_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_path_hangs_off_the_split_folder() {
        let e = FrameEntry::bare(Path::new("/d"), "test", "f1");
        assert_eq!(e.split_dir(), Path::new("/d/test"));
        assert_eq!(e.original_label_path(), Path::new("/d/test/labels_orig/f1.png"));
        assert_eq!(e.sidecar_path(), Path::new("/d/test/review/f1.json"));
        assert_eq!(e.lease_path(), Path::new("/d/test/review/f1.lock"));
        assert_eq!(e.version_path("ab"), Path::new("/d/test/review/versions/f1/ab.png"));
        let (labels, confidence) = e.prediction_paths("forest");
        assert_eq!(labels, Path::new("/d/test/predictions/forest/f1.png"));
        assert_eq!(confidence, Path::new("/d/test/predictions/forest/confidence/f1.png"));
        assert_eq!(e.scribble_path(), Path::new("/d/test/scribbles/f1.png"));
    }

    #[test]
    fn a_review_folder_leading_out_of_the_dataset_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let elsewhere = tempfile::tempdir().unwrap();
        let e = FrameEntry::bare(dir.path(), "test", "f1");
        std::fs::create_dir_all(e.split_dir()).unwrap();
        assert!(e.check_review_dir().is_ok(), "absent: fine");
        std::os::unix::fs::symlink(elsewhere.path(), e.split_dir().join(REVIEW_DIR)).unwrap();
        let err = e.check_review_dir().unwrap_err().to_string();
        assert!(err.contains("outside the dataset"), "{err}");
        // A symlink within the split is fine.
        std::fs::remove_file(e.split_dir().join(REVIEW_DIR)).unwrap();
        std::fs::create_dir_all(e.split_dir().join("reviews-2026")).unwrap();
        std::os::unix::fs::symlink("reviews-2026", e.split_dir().join(REVIEW_DIR)).unwrap();
        assert!(e.check_review_dir().is_ok());
    }

    #[test]
    fn config_keys_are_optional_and_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(DatasetConfig::load(dir.path()).unwrap(), DatasetConfig::default());
        let path = dir.path().join(DATASET_CONFIG_FILE);
        std::fs::write(&path, r#"{"allow_self_verify": true}"#).unwrap();
        let config = DatasetConfig::load(dir.path()).unwrap();
        assert!(config.allow_self_verify && config.classes.is_none());
        std::fs::write(&path, r#"{"classes":[{"id":0,"name":"bg","color":[0,0,0]}]}"#).unwrap();
        let config = DatasetConfig::load(dir.path()).unwrap();
        assert_eq!(config.classes.unwrap().name, "custom");
        assert!(!config.allow_self_verify);
        // A wrong type is an error, never a silent "not allowed".
        std::fs::write(&path, r#"{"allow_self_verify": "yes"}"#).unwrap();
        let err = DatasetConfig::load(dir.path()).unwrap_err().to_string();
        assert!(err.contains("malformed JSON") && err.contains(DATASET_CONFIG_FILE), "{err}");
    }

    #[test]
    fn override_file_is_validated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgbt-label.json");
        std::fs::write(
            &path,
            r#"{"classes":[{"id":1,"name":"a","color":[1,2,3]},{"id":0,"name":"bg","color":[0,0,0]}]}"#,
        )
        .unwrap();
        let set = DatasetConfig::read(&path).map(|c| c.classes.unwrap()).unwrap();
        assert_eq!(set.classes[0].name, "bg");
        std::fs::write(
            &path,
            r#"{"classes":[{"id":0,"name":"bg","color":[0,0,0]},{"id":2,"name":"a","color":[1,2,3]}]}"#,
        )
        .unwrap();
        assert!(
            DatasetConfig::read(&path).map(|c| c.classes.unwrap()).unwrap_err().to_string().contains("without gaps")
        );
        std::fs::write(&path, "{ not json").unwrap();
        let err = DatasetConfig::read(&path).map(|c| c.classes.unwrap()).unwrap_err().to_string();
        assert!(err.contains("malformed JSON") && err.contains("rgbt-label.json"), "{err}");
    }
}
