//! What every other layer builds on: pixel planes and PNG I/O with atomic writes ([`raster`]),
//! bounds-checked binary reads ([`bytes`]), Gaussian smoothing ([`filter`]), background jobs with cancel and progress ([`jobs`]),
//! class sets ([`classes`]), and COCO run-length encoding of masks as pycocotools does it ([`rle`]).

pub mod bytes;
pub mod classes;
pub mod files;
pub mod filter;
pub mod jobs;
pub mod raster;
pub mod rle;
