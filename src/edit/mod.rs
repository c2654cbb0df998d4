//! Editing labels: raster operations ([`paint`]) recorded as exact, tile-based edits ([`gesture`])
//! on a bounded undo history ([`history`]); accepting a prediction ([`accept`]) and cross-modal
//! assists ([`assist`]) as edits of the same kind; one frame's working state ([`session`]) and the
//! open dataset with navigation and saving ([`workbench`]).

pub mod accept;
pub mod assist;
pub mod gesture;
pub mod history;
pub mod paint;
pub mod session;
pub mod workbench;
