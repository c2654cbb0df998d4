//! The integration tests, as one test crate: one binary to compile and link instead of one per file
//! (issue #30: each extra binary re-linked the whole graph). Each module is what used to be its own
//! `tests/<name>.rs`; run one with `cargo test --test suite <module>::`.

mod common;

mod camera_folders;
mod cli;
mod dji_sdk;
mod hostile_inputs;
mod index;
mod interchange;
mod layers;
mod learn;
mod models;
mod rank;
mod real_cameras;
mod real_formats;
mod real_rigs;
mod segment;
mod thermal_files;
mod train;

// The GUI tests: egui_kittest drives the real app, and the real window under Xvfb.
#[cfg(feature = "gui")]
mod app;
#[cfg(feature = "gui")]
mod daily_use;
#[cfg(feature = "gui")]
mod layout;
#[cfg(feature = "gui")]
mod review_trail;
#[cfg(feature = "gui")]
mod session;
#[cfg(feature = "gui")]
mod train_window;
#[cfg(feature = "gui")]
mod window;
#[cfg(feature = "gui")]
mod windows;
