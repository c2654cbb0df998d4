//! Small widgets the side panels share.

use egui::{Response, Slider, Ui};

/// A slider with its text, sized to the room left in the row so a narrow panel never grows
/// because of it (egui's default 100-point slider plus a long text did): the slider gets what the
/// text and the value box leave, and where that is too little the text goes on its own line above.
pub fn fitted_slider(ui: &mut Ui, slider: Slider<'_>, text: &str) -> Response {
    const NARROWEST: f32 = 50.0;
    const WIDEST: f32 = 150.0;
    let font = egui::TextStyle::Body.resolve(ui.style());
    let text_width = ui.painter().layout_no_wrap(text.to_owned(), font, egui::Color32::WHITE).size().x;
    let gap = ui.spacing().item_spacing.x;
    // The value box next to the slider: at least egui's interact width; a little slack for digits.
    let value_width = ui.spacing().interact_size.x + 12.0;
    let available = ui.available_width();
    let beside = available - text_width - value_width - 2.0 * gap;
    ui.scope(|ui| {
        if beside >= NARROWEST {
            ui.spacing_mut().slider_width = beside.min(WIDEST);
            ui.add(slider.text(text))
        } else {
            let label = ui.label(text);
            ui.spacing_mut().slider_width = (available - value_width - gap).clamp(NARROWEST.min(available), WIDEST);
            ui.add(slider).labelled_by(label.id)
        }
    })
    .inner
}
