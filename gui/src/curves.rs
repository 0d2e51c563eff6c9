//! The curves panel: chosen blendshape curves over the whole clip, tracked (thin) and with the
//! timeline applied (thick), and the playhead; click or drag on it to seek.

use eframe::egui;
use moodshift::face::rig::ARKIT;
use moodshift::project::Project;

/// Curves shown when the panel opens: the smile, the jaw and the brows.
pub const DEFAULT_CURVES: [&str; 4] = [
    "mouthSmileLeft",
    "mouthSmileRight",
    "jawOpen",
    "browInnerUp",
];

/// The panel's state: which curves are shown.
pub struct CurvesPanel {
    /// Indices into [`ARKIT`] of the shown curves.
    pub shown: Vec<usize>,
}

impl Default for CurvesPanel {
    fn default() -> Self {
        CurvesPanel {
            shown: DEFAULT_CURVES
                .iter()
                .filter_map(|n| ARKIT.iter().position(|a| a == n))
                .collect(),
        }
    }
}

const PALETTE: [egui::Color32; 8] = [
    egui::Color32::from_rgb(240, 190, 50),
    egui::Color32::from_rgb(90, 200, 250),
    egui::Color32::from_rgb(240, 100, 90),
    egui::Color32::from_rgb(140, 220, 110),
    egui::Color32::from_rgb(200, 140, 240),
    egui::Color32::from_rgb(250, 150, 60),
    egui::Color32::from_rgb(100, 140, 250),
    egui::Color32::from_rgb(230, 230, 230),
];

impl CurvesPanel {
    /// Shows the curves of `project` (tracked) and `output` (one entry per frame, empty where no
    /// face; none while being computed) over the `visible` frames `[first, end)` (the
    /// timeline's); returns a frame to seek to when clicked.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        project: &Project,
        output: Option<&[Vec<f32>]>,
        playhead: usize,
        visible: (f32, f32),
    ) -> Option<usize> {
        let mut seek = None;
        ui.horizontal(|ui| {
            egui::ComboBox::new("curve-choice", "curves")
                .selected_text(format!("{} shown", self.shown.len()))
                .height(400.0)
                .show_ui(ui, |ui| {
                    for (k, name) in ARKIT.iter().enumerate() {
                        let mut on = self.shown.contains(&k);
                        if ui.checkbox(&mut on, *name).changed() {
                            if on {
                                self.shown.push(k);
                            } else {
                                self.shown.retain(|&x| x != k);
                            }
                        }
                    }
                });
            for (slot, &k) in self.shown.iter().enumerate() {
                ui.colored_label(PALETTE[slot % PALETTE.len()], ARKIT[k]);
            }
            ui.label(match output {
                Some(_) => "thin: tracked · thick: result",
                None => "thin: tracked · (result being computed)",
            });
        });
        let Some(perf) = &project.performance else {
            ui.label("Track the video to see its curves.");
            return None;
        };
        let size = egui::vec2(ui.available_width(), ui.available_height().max(60.0));
        let (response, painter) = ui.allocate_painter(size, egui::Sense::click_and_drag());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Curves"));
        let rect = response.rect.shrink2(egui::vec2(4.0, 6.0));
        painter.rect_filled(response.rect, 2.0, ui.visuals().extreme_bg_color);
        let (first, end) = visible;
        let per_point = (end - first).max(1.0) / rect.width();
        let x_of = |i: usize| rect.left() + (i as f32 + 0.5 - first) / per_point;
        let y_of = |v: f32| rect.bottom() - v.clamp(0.0, 1.0) * rect.height();
        let grid = egui::Stroke::new(0.5, ui.visuals().weak_text_color());
        for v in [0.0, 0.5, 1.0] {
            painter.line_segment(
                [
                    egui::pos2(rect.left(), y_of(v)),
                    egui::pos2(rect.right(), y_of(v)),
                ],
                grid,
            );
        }
        let plot = painter.with_clip_rect(rect.expand2(egui::vec2(0.0, 3.0)));
        for (slot, &k) in self.shown.iter().enumerate() {
            let colour = PALETTE[slot % PALETTE.len()];
            let tracked = polyline(
                perf.frames.iter().map(|f| f.weights.get(k).copied()),
                &x_of,
                &y_of,
            );
            for line in tracked {
                plot.add(egui::Shape::line(
                    line,
                    egui::Stroke::new(1.0, colour.gamma_multiply(0.6)),
                ));
            }
            if let Some(out) = output {
                let lines = polyline(out.iter().map(|w| w.get(k).copied()), &x_of, &y_of);
                for line in lines {
                    plot.add(egui::Shape::line(line, egui::Stroke::new(2.5, colour)));
                }
            }
        }
        let x = x_of(playhead);
        if rect.x_range().contains(x) {
            painter.line_segment(
                [
                    egui::pos2(x, response.rect.top()),
                    egui::pos2(x, response.rect.bottom()),
                ],
                egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 70, 70)),
            );
        }
        if (response.clicked() || response.dragged())
            && let Some(p) = response.interact_pointer_pos()
        {
            let f = (first + (p.x - rect.left()) * per_point).floor();
            seek = Some((f.max(0.0) as usize).min(perf.frames.len().saturating_sub(1)));
        }
        seek
    }
}

/// Runs of consecutive frames with a value, as screen polylines.
fn polyline(
    values: impl Iterator<Item = Option<f32>>,
    x_of: &dyn Fn(usize) -> f32,
    y_of: &dyn Fn(f32) -> f32,
) -> Vec<Vec<egui::Pos2>> {
    let mut lines = vec![Vec::new()];
    for (i, v) in values.enumerate() {
        match v {
            Some(v) => lines
                .last_mut()
                .expect("one line")
                .push(egui::pos2(x_of(i), y_of(v))),
            None if !lines.last().expect("one line").is_empty() => lines.push(Vec::new()),
            None => {}
        }
    }
    lines.retain(|l| l.len() > 1);
    lines
}
