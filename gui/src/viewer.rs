//! The frame viewer: shows one chosen frame of a video, with a frame slider and arrow-key steps.

use std::path::{Path, PathBuf};

use eframe::egui;
use moodshift::media::{FrameReader, VideoFrame};

/// The viewer's state: the open video (if any), the shown frame and the last error.
pub struct Viewer {
    reader: Option<FrameReader>,
    path_text: String,
    frame_index: usize,
    shown: Option<(usize, egui::TextureHandle)>,
    message: Option<String>,
}

impl Viewer {
    /// A viewer with `video` open at `frame` (or an empty one when `video` is `None`).
    pub fn new(video: Option<PathBuf>, frame: usize) -> Self {
        let mut viewer = Viewer {
            reader: None,
            path_text: String::new(),
            frame_index: frame,
            shown: None,
            message: None,
        };
        if let Some(path) = video {
            viewer.path_text = path.display().to_string();
            viewer.open(&path);
            viewer.frame_index = frame;
        }
        viewer
    }

    /// Opens a video, replacing the current one; a failure is shown in the window.
    pub fn open(&mut self, path: &Path) {
        match FrameReader::open(path) {
            Ok(reader) => {
                self.reader = Some(reader);
                self.frame_index = 0;
                self.shown = None;
                self.message = None;
            }
            Err(e) => self.message = Some(e.to_string()),
        }
    }

    /// Frames in the open video (0 when none is open).
    pub fn frame_count(&self) -> usize {
        self.reader.as_ref().map_or(0, |r| r.info().frame_count())
    }

    /// Decodes the chosen frame when it is not the one on screen.
    fn refresh(&mut self, ctx: &egui::Context) {
        let Some(reader) = self.reader.as_mut() else {
            return;
        };
        let count = reader.info().frame_count();
        self.frame_index = self.frame_index.min(count.saturating_sub(1));
        if self
            .shown
            .as_ref()
            .is_some_and(|(i, _)| *i == self.frame_index)
        {
            return;
        }
        match reader.frame(self.frame_index) {
            Ok(frame) => {
                let texture = ctx.load_texture("frame", to_color_image(&frame), Default::default());
                self.shown = Some((self.frame_index, texture));
                self.message = None;
            }
            Err(e) => self.message = Some(e.to_string()),
        }
    }

    /// Draws the whole window.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let count = self.frame_count();
        ctx.input(|i| {
            if i.key_pressed(egui::Key::ArrowRight) {
                self.frame_index = (self.frame_index + 1).min(count.saturating_sub(1));
            }
            if i.key_pressed(egui::Key::ArrowLeft) {
                self.frame_index = self.frame_index.saturating_sub(1);
            }
        });
        self.refresh(&ctx);

        egui::Panel::top("file").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label("Video:");
                let edit = ui.text_edit_singleline(&mut self.path_text);
                let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("Open").clicked() || enter {
                    let path = PathBuf::from(self.path_text.trim());
                    self.open(&path);
                }
            });
        });
        egui::Panel::bottom("timeline").show(ui, |ui| {
            if let Some(message) = &self.message {
                ui.colored_label(egui::Color32::LIGHT_RED, message);
            }
            if let Some(reader) = &self.reader {
                let info = reader.info();
                let count = info.frame_count();
                ui.horizontal(|ui| {
                    ui.spacing_mut().slider_width = (ui.available_width() - 260.0).max(100.0);
                    ui.add(
                        egui::Slider::new(&mut self.frame_index, 0..=count.saturating_sub(1))
                            .text("frame"),
                    );
                    let t = info.frame_time(self.frame_index).unwrap_or(0.0);
                    ui.label(format!("{t:.3} s / {:.3} s", info.video_duration()));
                });
                ui.label(format!(
                    "{}  {}×{}  {} frames  {:.3} fps  (Left/Right arrow keys step one frame)",
                    info.path.display(),
                    info.video.width,
                    info.video.height,
                    count,
                    info.video.avg_frame_rate.as_f64()
                ));
            }
        });
        egui::CentralPanel::default().show(ui, |ui| match &self.shown {
            Some((_, texture)) => {
                let size = texture.size_vec2();
                let scale = (ui.available_width() / size.x)
                    .min(ui.available_height() / size.y)
                    .min(4.0);
                ui.centered_and_justified(|ui| {
                    ui.add(egui::Image::new(texture).fit_to_exact_size(size * scale));
                });
            }
            None => {
                ui.centered_and_justified(|ui| ui.label("Open a video to see its frames."));
            }
        });
    }
}

fn to_color_image(frame: &VideoFrame) -> egui::ColorImage {
    let (w, h) = frame.image.dimensions();
    egui::ColorImage::from_rgb([w as usize, h as usize], frame.image.as_raw())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opens_the_demo_clip_and_reports_missing_files() {
        let viewer = Viewer::new(Some(moodshift::samples::demo_clip()), 5);
        assert_eq!(viewer.frame_count(), 120);
        assert_eq!(viewer.frame_index, 5);
        assert!(viewer.message.is_none());
        let missing = Viewer::new(Some(PathBuf::from("/no/such/video.mp4")), 0);
        assert_eq!(missing.frame_count(), 0);
        assert!(missing.message.as_deref().unwrap().contains("cannot read"));
    }
}
