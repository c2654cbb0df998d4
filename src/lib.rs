#![warn(missing_docs)]
//! rgbt-label: build and audit RGB-thermal semantic-segmentation datasets.
//!
//! The folders are the layers, each using only those above it in this list:
//!
//! | layer | what lives there |
//! |---|---|
//! | [`base`] | pixel planes and PNG I/O, atomic writes, bounded binary reads, jobs, class sets |
//! | [`thermal`] | thermal cameras' own files (FLIR JPEG, FFF, SEQ, 16-bit TIFF), raw counts to °C |
//! | [`render`] | thermal display, hole filling, overlays |
//! | [`dataset`] | layouts, the frame index, frame decoding, every path under a split, the cache, synth |
//! | [`align`] | the calibration file, camera models (OpenCV's), registration, rig calibration from board captures |
//! | [`workflow`] | states and transitions, review records, sidecars, leases, actions on a dataset, export |
//! | [`eval`] | metrics, evaluation, prediction sets, statistics |
//! | [`predict`] | predictions, accept, batch runs; the pixel forest and the networks |
//! | [`edit`] | painting with exact undo, the frame session and workbench, assists |
//! | [`cli`] | the terminal commands, calling the core |
//! | `app` | the egui front end (feature `gui`): reads core state, sends core calls |
//!
//! The core (every layer but `cli` and `app`) never imports egui. Errors are `thiserror` enums in
//! the core, each naming the file involved; the app and CLI add context with `anyhow`.

pub mod align;
pub mod base;
pub mod dataset;
pub mod edit;
pub mod eval;
pub mod interchange;
pub mod predict;
pub mod render;
pub mod thermal;
pub mod train;
pub mod workflow;

pub mod cli;

#[cfg(feature = "gui")]
pub mod app;
