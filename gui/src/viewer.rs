//! The viewer: the frame on screen as the original, the result, or a split-screen wipe between
//! them, with the tracked landmarks and the output mesh drawn over it on request.

use eframe::egui;
use moodshift::track::overlay::connections;

use crate::worker::Shown;

/// What the viewer shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewMode {
    /// The decoded frame.
    Original,
    /// The frame with the timeline applied.
    Result,
    /// Original left of the wipe line, result right of it.
    Split,
}

/// The viewer's state: the textures of the frame on screen and the display options.
pub struct Viewer {
    /// What to show.
    pub mode: ViewMode,
    /// Where the wipe line sits, 0 (left edge) … 1 (right edge).
    pub wipe: f32,
    /// Draw the output mesh.
    pub show_mesh: bool,
    /// Draw the tracked landmarks' contours.
    pub show_landmarks: bool,
    frame: Option<FrameTextures>,
}

struct FrameTextures {
    index: usize,
    source: egui::TextureHandle,
    result: Option<egui::TextureHandle>,
    edited: bool,
    size: egui::Vec2,
    tracked_mesh: Option<Vec<[f32; 3]>>,
    target_mesh: Option<Vec<[f32; 3]>>,
}

impl Default for Viewer {
    fn default() -> Self {
        Viewer {
            mode: ViewMode::Split,
            wipe: 0.5,
            show_mesh: false,
            show_landmarks: false,
            frame: None,
        }
    }
}

impl Viewer {
    /// Puts a frame from the worker on screen.
    pub fn set_frame(&mut self, ctx: &egui::Context, shown: Shown) {
        let options = egui::TextureOptions::LINEAR;
        let size = egui::vec2(shown.source.size[0] as f32, shown.source.size[1] as f32);
        self.frame = Some(FrameTextures {
            index: shown.index,
            source: ctx.load_texture("viewer-source", shown.source, options),
            result: shown
                .result
                .map(|r| ctx.load_texture("viewer-result", r, options)),
            edited: shown.edited,
            size,
            tracked_mesh: shown.tracked_mesh,
            target_mesh: shown.target_mesh,
        });
    }

    /// The index of the frame on screen.
    pub fn shown_index(&self) -> Option<usize> {
        self.frame.as_ref().map(|f| f.index)
    }

    /// Whether the frame on screen is changed by the timeline.
    pub fn shown_edited(&self) -> bool {
        self.frame.as_ref().is_some_and(|f| f.edited)
    }

    /// Drops the frame on screen (another project opened).
    pub fn clear(&mut self) {
        self.frame = None;
    }

    /// The mode and overlay switches, for the toolbar.
    pub fn controls(&mut self, ui: &mut egui::Ui) {
        ui.selectable_value(&mut self.mode, ViewMode::Original, "Original");
        ui.selectable_value(&mut self.mode, ViewMode::Result, "Result");
        ui.selectable_value(&mut self.mode, ViewMode::Split, "Split");
        ui.separator();
        ui.checkbox(&mut self.show_landmarks, "Landmarks");
        ui.checkbox(&mut self.show_mesh, "Mesh");
    }

    /// Draws the frame into the available space.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let Some(frame) = &self.frame else {
            ui.centered_and_justified(|ui| ui.label("Open a video or a project (File > Open)."));
            return;
        };
        let avail = ui.available_size();
        let scale = (avail.x / frame.size.x)
            .min(avail.y / frame.size.y)
            .max(0.01);
        let size = frame.size * scale;
        let (response, painter) = ui.allocate_painter(avail, egui::Sense::click_and_drag());
        let rect = egui::Rect::from_center_size(response.rect.center(), size);
        let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
        let result = frame.result.as_ref().unwrap_or(&frame.source);
        match self.mode {
            ViewMode::Original => {
                painter.image(frame.source.id(), rect, uv, egui::Color32::WHITE);
            }
            ViewMode::Result => {
                painter.image(result.id(), rect, uv, egui::Color32::WHITE);
            }
            ViewMode::Split => {
                if (response.dragged() || response.clicked())
                    && let Some(p) = response.interact_pointer_pos()
                {
                    self.wipe = ((p.x - rect.left()) / rect.width()).clamp(0.0, 1.0);
                }
                let x = rect.left() + rect.width() * self.wipe;
                let left = egui::Rect::from_min_max(rect.min, egui::pos2(x, rect.bottom()));
                let right = egui::Rect::from_min_max(egui::pos2(x, rect.top()), rect.max);
                let uv_left = egui::Rect::from_min_max(uv.min, egui::pos2(self.wipe, 1.0));
                let uv_right = egui::Rect::from_min_max(egui::pos2(self.wipe, 0.0), uv.max);
                painter.image(frame.source.id(), left, uv_left, egui::Color32::WHITE);
                painter.image(result.id(), right, uv_right, egui::Color32::WHITE);
                painter.line_segment(
                    [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
                    egui::Stroke::new(2.0, egui::Color32::WHITE),
                );
                let font = egui::FontId::proportional(13.0);
                for (anchor, align, text) in [
                    (
                        rect.left_top() + egui::vec2(6.0, 4.0),
                        egui::Align2::LEFT_TOP,
                        "original",
                    ),
                    (
                        rect.right_top() + egui::vec2(-6.0, 4.0),
                        egui::Align2::RIGHT_TOP,
                        "result",
                    ),
                ] {
                    let galley =
                        painter.layout_no_wrap(text.into(), font.clone(), egui::Color32::WHITE);
                    let r = align.anchor_size(anchor, galley.size()).expand(3.0);
                    painter.rect_filled(r, 3.0, egui::Color32::from_black_alpha(150));
                    painter.galley(r.min + egui::vec2(3.0, 3.0), galley, egui::Color32::WHITE);
                }
            }
        }
        let to_screen = |p: &[f32; 3]| {
            egui::pos2(
                rect.left() + p[0] / frame.size.x * rect.width(),
                rect.top() + p[1] / frame.size.y * rect.height(),
            )
        };
        let lines = connections();
        if self.show_mesh
            && let Some(mesh) = &frame.target_mesh
        {
            let stroke = egui::Stroke::new(
                0.5,
                egui::Color32::from_rgba_unmultiplied(255, 170, 60, 110),
            );
            for [a, b] in &lines.tesselation {
                if let (Some(p), Some(q)) = (mesh.get(*a), mesh.get(*b)) {
                    painter.line_segment([to_screen(p), to_screen(q)], stroke);
                }
            }
        }
        if self.show_landmarks
            && let Some(mesh) = &frame.tracked_mesh
        {
            let stroke = egui::Stroke::new(1.2, egui::Color32::from_rgb(80, 230, 255));
            let contours = [
                &lines.lips,
                &lines.left_eye,
                &lines.right_eye,
                &lines.left_eyebrow,
                &lines.right_eyebrow,
                &lines.face_oval,
            ];
            for [a, b] in contours.into_iter().flatten() {
                if let (Some(p), Some(q)) = (mesh.get(*a), mesh.get(*b)) {
                    painter.line_segment([to_screen(p), to_screen(q)], stroke);
                }
            }
        }
    }
}
