//! What the Learn state draws: the prediction, uncertainty and scribble textures (rebuilt only
//! when what they show changed) and how each pane lays them over the image.

use egui::{Color32, Pos2};

use super::BACKGROUND_SCRIBBLE;
use crate::app::settings::PaneContent;
use crate::app::{Tool, WorkbenchApp};
use crate::predict::forest;
use crate::render::overlay;

impl WorkbenchApp {
    /// Rebuilds the prediction, uncertainty and scribble textures when what they show changed.
    pub(in crate::app) fn refresh_learn_textures(&mut self, ctx: &egui::Context) {
        let Some(wb) = self.workbench.as_mut() else { return };
        let Some(session) = wb.current_mut() else { return };
        let frame = session.index();
        let (w, h) = session.labels().size();
        let size = [w as usize, h as usize];
        let colors = wb.dataset().classes().color_table();
        let Some(session) = wb.current_mut() else { return };
        let scribble_key = (frame, session.scribble_history().revision());
        let changed = session.take_changed_scribbles().is_some();
        if changed || self.learn.scribble_texture.as_ref().is_none_or(|(k, _)| *k != scribble_key) {
            let mut table = overlay::class_rgba_table(&colors, 255);
            // Background is black in every class set: draw its scribbles in yellow to see them.
            table[0] = BACKGROUND_SCRIBBLE;
            table[forest::NOT_ANNOTATED as usize] = [0, 0, 0, 0];
            let rgba = overlay::class_rgba(session.scribbles(), &table);
            let image = egui::ColorImage::from_rgba_unmultiplied(size, &rgba);
            match &mut self.learn.scribble_texture {
                Some((k, tex)) if k.0 == frame => {
                    tex.set(image, egui::TextureOptions::NEAREST);
                    *k = scribble_key;
                }
                _ => {
                    let tex = ctx.load_texture("scribbles", image, egui::TextureOptions::NEAREST);
                    self.learn.scribble_texture = Some((scribble_key, tex));
                }
            }
        }
        let Some(p) = self.learn.prediction.as_ref().filter(|p| p.frame == frame && p.prediction.size() == (w, h))
        else {
            self.learn.textures = None;
            return;
        };
        let threshold_bits = self.settings.learn.low_confidence.to_bits();
        let key = (frame, p.generation, threshold_bits, p.full);
        if self.learn.textures.as_ref().is_some_and(|(k, _, _)| *k == key) {
            return;
        }
        let rgba = overlay::class_rgba(&p.prediction.labels, &overlay::class_rgba_table(&colors, 255));
        let options = egui::TextureOptions::NEAREST;
        let prediction =
            ctx.load_texture("learn-prediction", egui::ColorImage::from_rgba_unmultiplied(size, &rgba), options);
        let uncertainty = ctx.load_texture(
            "learn-uncertainty",
            egui::ColorImage::from_rgba_unmultiplied(
                size,
                &p.prediction.uncertainty_rgba(self.settings.learn.low_confidence),
            ),
            options,
        );
        self.learn.textures = Some((key, prediction, uncertainty));
    }

    /// Draws the Learn layers of a pane (prediction, uncertainty, scribbles, wand preview). Returns
    /// true when it drew the pane's prediction content itself.
    pub(in crate::app) fn paint_learn_layers(
        &self,
        painter: &egui::Painter,
        image_rect: egui::Rect,
        content: PaneContent,
    ) -> bool {
        let uv = egui::Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
        let mut drew_content = false;
        if let Some((_, prediction, uncertainty)) = &self.learn.textures {
            match content {
                PaneContent::PredictionOverRgb => {
                    painter.image(prediction.id(), image_rect, uv, Color32::from_white_alpha(170));
                    drew_content = true;
                }
                PaneContent::Uncertainty => {
                    painter.image(uncertainty.id(), image_rect, uv, Color32::WHITE);
                    drew_content = true;
                }
                PaneContent::LabelsOverRgb | PaneContent::LabelsOverThermal
                    if self.settings.learn.prediction_over_labels =>
                {
                    let a = (self.settings.learn.prediction_opacity.clamp(0.0, 1.0) * 255.0) as u8;
                    painter.image(prediction.id(), image_rect, uv, Color32::from_white_alpha(a));
                }
                _ => {}
            }
        }
        let scribble_pane = matches!(content, PaneContent::LabelsOverRgb | PaneContent::LabelsOverThermal);
        if (scribble_pane || self.tool == Tool::Scribble)
            && let Some((_, tex)) = &self.learn.scribble_texture
        {
            painter.image(tex.id(), image_rect, uv, Color32::WHITE);
        }
        if let Some((_, tex)) = self.learn.wand.as_ref().and_then(|w| w.texture.as_ref()) {
            painter.image(tex.id(), image_rect, uv, Color32::WHITE);
        }
        if let Some(s) = self.current_suggestion()
            && let Some((w, h)) = self.workbench.as_ref().and_then(|wb| wb.current()).map(|s| s.labels().size())
        {
            // A ring around the suggested region, dark under light so it shows on any image.
            let scale = image_rect.width() / w.max(1) as f32;
            let centre = image_rect.min
                + egui::vec2((s.x as f32 + 0.5) * scale, (s.y as f32 + 0.5) * image_rect.height() / h.max(1) as f32);
            let radius = (s.radius as f32 * scale).max(10.0);
            painter.circle_stroke(centre, radius, egui::Stroke::new(3.5, Color32::from_black_alpha(170)));
            painter.circle_stroke(centre, radius, egui::Stroke::new(2.0, Color32::from_rgb(0, 230, 255)));
            painter.circle_filled(centre, 2.5, Color32::from_rgb(0, 230, 255));
        }
        drew_content
    }
}
