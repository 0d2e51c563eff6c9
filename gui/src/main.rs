//! `moodshift-gui`: the desktop editor. For now it opens a video and shows a chosen frame.

mod viewer;

use std::path::PathBuf;

use clap::Parser;
use eframe::egui;

#[derive(Parser)]
#[command(name = "moodshift-gui", version, about = "moodshift desktop editor")]
struct Args {
    /// Video to open.
    video: Option<PathBuf>,
    /// Frame to show first (from 0).
    #[arg(long, default_value_t = 0)]
    frame: usize,
}

struct App {
    viewer: viewer::Viewer,
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.viewer.ui(ui);
    }
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("moodshift")
            .with_inner_size([960.0, 720.0]),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    let viewer = viewer::Viewer::new(args.video, args.frame);
    match eframe::run_native(
        "moodshift",
        options,
        Box::new(|_cc| Ok(Box::new(App { viewer }))),
    ) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: cannot open a window: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
