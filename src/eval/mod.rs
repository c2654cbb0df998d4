//! Measuring labels and predictions: confusion matrices and IoU conventions ([`metrics`]), folder
//! evaluation ([`evaluate`]), prediction sets and per-frame errors ([`predictions`]), the rules of
//! model review: error filters and overlays, frame order, error regions ([`review`]), and the
//! dataset statistics of the paper's Table I ([`stats`]).

pub mod evaluate;
pub mod metrics;
pub mod predictions;
pub mod review;
pub mod stats;
