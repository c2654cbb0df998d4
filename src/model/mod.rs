//! Segmentation models: reading published checkpoints (and, with the network backends, running them).

pub mod checkpoint;
