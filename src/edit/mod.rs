//! Editing labels: raster operations with exact undo ([`paint`], [`history`]), one frame's working
//! state ([`session`]), the open dataset with navigation and saving ([`workbench`]), and cross-modal assists ([`assist`]).

pub mod accept;
pub mod assist;
pub mod history;
pub mod paint;
pub mod session;
pub mod workbench;
