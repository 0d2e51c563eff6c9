//! `moodshift-gui`: the desktop editor.

use std::path::PathBuf;

use clap::Parser;
use eframe::egui;
use moodshift_gui::Editor;
use moodshift_gui::viewer::ViewMode;

#[derive(Parser)]
#[command(name = "moodshift-gui", version, about = "moodshift desktop editor")]
struct Args {
    /// A project file (.ron) or a video (a new project is made beside it).
    path: Option<PathBuf>,
    /// Frame to show first (from 0).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// Viewer mode to start in.
    #[arg(long, value_parser = ["original", "result", "split"], default_value = "split")]
    view: String,
    /// Draw the output mesh over the frame.
    #[arg(long)]
    mesh: bool,
    /// Draw the tracked landmarks over the frame.
    #[arg(long)]
    landmarks: bool,
    /// Select this segment (from 1) at start.
    #[arg(long)]
    select: Option<usize>,
    /// Curves to show (ARKit names, comma-separated).
    #[arg(long, value_delimiter = ',')]
    curves: Vec<String>,
    /// Window size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x800")]
    size: String,
    /// Where the split-screen wipe starts, 0 (left) … 1 (right).
    #[arg(long, default_value_t = 0.5)]
    wipe: f32,
    /// Once everything is on screen, save a screenshot of the window here and quit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Track the opened video, redrawing continuously, print the UI's frame rate while the
    /// tracking runs, and quit (the responsiveness benchmark).
    #[arg(long)]
    measure_tracking: bool,
}

struct App {
    editor: Editor,
    /// Frame times while tracking, for `--measure-tracking`.
    tracking_frames: Option<Vec<std::time::Instant>>,
    screenshot: Option<PathBuf>,
    /// Frames drawn since the editor went idle (a screenshot waits for a few).
    settled: usize,
    requested: bool,
    shot: std::sync::Arc<std::sync::Mutex<Option<Result<(), String>>>>,
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.editor.ui(ui);
        if let Some(frames) = self.tracking_frames.as_mut() {
            if measure_tracking(&mut self.editor, frames, ui.ctx()) {
                self.tracking_frames = None;
                ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
            }
            return;
        }
        let Some(path) = self.screenshot.clone() else {
            return;
        };
        let ctx = ui.ctx().clone();
        if let Some(done) = self.shot.lock().expect("screenshot lock").take() {
            if let Err(e) = done {
                eprintln!("error: {e}");
            }
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        self.settled = if self.editor.is_busy() {
            0
        } else {
            self.settled + 1
        };
        if self.settled > 10 && !self.requested {
            self.requested = true;
            let shot = self.shot.clone();
            let repaint = ctx.clone();
            ctx.request_screenshot(move |image| {
                let [w, h] = image.size;
                let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
                let result = image::RgbaImage::from_raw(w as u32, h as u32, rgba)
                    .ok_or_else(|| "bad screenshot buffer".to_string())
                    .and_then(|img| {
                        img.save(&path)
                            .map_err(|e| format!("{}: {e}", path.display()))
                    });
                if result.is_ok() {
                    println!("{}: {w}×{h} screenshot", path.display());
                }
                *shot.lock().expect("screenshot lock") = Some(result);
                repaint.request_repaint();
            });
        }
        ctx.request_repaint();
    }
}

/// `--measure-tracking`: starts the tracking once the project is open, records every frame
/// drawn while it runs and prints the frame rate when it ends (then returns true).
fn measure_tracking(
    editor: &mut Editor,
    frames: &mut Vec<std::time::Instant>,
    ctx: &egui::Context,
) -> bool {
    ctx.request_repaint();
    if editor.document().is_none() {
        return false;
    }
    if frames.is_empty() && !editor.job_running() {
        editor.start_track();
        frames.push(std::time::Instant::now());
        return false;
    }
    if editor.job_running() {
        frames.push(std::time::Instant::now());
        return false;
    }
    let seconds = frames
        .last()
        .zip(frames.first())
        .map_or(0.0, |(b, a)| b.duration_since(*a).as_secs_f64());
    let gaps: Vec<f64> = frames
        .windows(2)
        .map(|w| w[1].duration_since(w[0]).as_secs_f64() * 1e3)
        .collect();
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    println!(
        "UI while tracking: {} frames in {seconds:.1} s = {:.1} fps; frame time median {:.1} ms, \
         95th percentile {:.1} ms, worst {:.1} ms; {}",
        frames.len(),
        frames.len() as f64 / seconds.max(1e-9),
        pct(0.5),
        pct(0.95),
        pct(1.0),
        editor.status().map_or("", |(m, _)| m)
    );
    true
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let (w, h) = args
        .size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<f32>().ok()?, h.parse::<f32>().ok()?)))
        .unwrap_or((1280.0, 800.0));
    let mut editor = Editor::new(args.path, moodshift_gui::recent::config_dir());
    editor.playhead = args.frame;
    editor.selected = args.select.and_then(|s| s.checked_sub(1));
    editor.viewer.mode = match args.view.as_str() {
        "original" => ViewMode::Original,
        "result" => ViewMode::Result,
        _ => ViewMode::Split,
    };
    editor.viewer.show_mesh = args.mesh;
    editor.viewer.wipe = args.wipe.clamp(0.0, 1.0);
    editor.viewer.show_landmarks = args.landmarks;
    if !args.curves.is_empty() {
        editor.set_curves(&args.curves);
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("moodshift")
            .with_inner_size([w, h]),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    let app = App {
        editor,
        tracking_frames: args.measure_tracking.then(Vec::new),
        screenshot: args.screenshot,
        settled: 0,
        requested: false,
        shot: Default::default(),
    };
    match eframe::run_native("moodshift", options, Box::new(|_cc| Ok(Box::new(app)))) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: cannot open a window: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
