//! Datasets on disk: layout detection and the frame index ([`Dataset`]), decoding a frame
//! ([`load_entry`]), every path under a split and the dataset config ([`store`]), the `info` report, the LRU frame cache with its prefetch thread, and the
//! synthetic generator behind `synth` and the bundled sample.
//!
//! Opening a dataset only lists folders: no image is decoded, so ten thousand frames open in a few
//! milliseconds. Frames are decoded on demand (see [`cache`]).

pub mod cache;
pub mod camera;
mod frame;
pub mod index;
mod info;
mod layout;
pub mod store;
pub mod synth;

pub use frame::{FrameData, load_entry};
pub use info::DatasetInfo;
pub use layout::{DEPTH_UNITS_PER_METRE, Dataset, DatasetError, Format, FrameEntry, FrameFolders, Modality};
pub use store::{DATASET_CONFIG_FILE, DatasetConfig};
