#![warn(missing_docs)]
//! rgbt-label: build and audit RGB-thermal semantic-segmentation datasets.
//!
//! Layers: the core modules below never import egui. [`app`] (feature `gui`) is a thin egui front
//! end that reads core state and sends commands; [`cli`] drives the same core from the terminal.
//! Errors are `thiserror` enums in the core, each naming the file involved; the app and CLI add
//! context with `anyhow`.

pub mod assist;
pub mod bytes;
pub mod cache;
pub mod classes;
pub mod cli;
pub mod dataset;
pub mod evaluate;
pub mod export;
pub mod history;
pub mod jobs;
pub mod learn;
pub mod lease;
pub mod metrics;
pub mod model;
pub mod overlay;
pub mod paint;
pub mod predictions;
pub mod prelabel;
pub mod raster;
pub mod review;
pub mod session;
pub mod settings;
pub mod stats;
pub mod synth;
pub mod thermal;
pub mod workflow;

#[cfg(feature = "gui")]
pub mod app;
