//! Turning planes into pictures: thermal display (palettes, windows, holes), hole filling for
//! network input, and RGBA overlays of labels, predictions and changes.

pub mod inpaint;
pub mod overlay;
pub mod thermal;
