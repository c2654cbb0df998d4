//! What every other layer builds on: pixel planes and PNG I/O with atomic writes ([`raster`]),
//! bounds-checked binary reads ([`bytes`]), Gaussian smoothing ([`filter`]), background jobs with cancel and progress ([`jobs`]),
//! and class sets ([`classes`]).

pub mod bytes;
pub mod classes;
pub mod files;
pub mod filter;
pub mod jobs;
pub mod raster;
