//! Segmentation networks from published PyTorch checkpoints: checkpoint readers, graph builders
//! (one ONNX graph per architecture, built from the state dict), and the tract backend.

pub mod checkpoint;
pub mod graph;
pub mod mfnet;
pub mod network;
pub mod params;
pub mod preprocess;
pub mod pstnet;
pub mod rewrite;
pub mod runtime;
