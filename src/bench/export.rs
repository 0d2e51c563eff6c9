//! The end-to-end export benchmark: a face clip at each of the bench's sizes (`--sizes`) tracked,
//! given one neutral → happy segment over the whole clip and exported, beside a plain ffmpeg
//! transcode of the same file in the same run; with the per-frame cost of each stage (the
//! paper's Table 1).

use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, bail};

use super::BenchOptions;
use crate::appearance::clip::{AppearanceSettings, ProjectRenderer};
use crate::export::preview::Preview;
use crate::export::video::{AppearanceKind, ExportOptions, ExpressionEdit, export_project};
use crate::mapping::ModelSet;
use crate::media::FrameReader;
use crate::media::encode::EncodeSettings;
use crate::project::{Project, Segment, track_project};

/// One clip's export figures.
#[derive(Clone, Debug)]
pub struct ExportBenchRow {
    /// Frame size.
    pub clip: String,
    /// Frames in the clip.
    pub frames: usize,
    /// Tracking and fitting (landmarks + clip fit), ms per frame.
    pub track_ms: f64,
    /// The transformation (mapping, window, QP) of the whole clip, ms per frame.
    pub transform_ms: f64,
    /// Re-rendering and blending one frame's face (one thread), ms.
    pub composite_ms: f64,
    /// Our export end to end (appearance estimate, decode, composite, encode, audio copy),
    /// frames per second.
    pub export_fps: f64,
    /// `ffmpeg -i IN -c:v libx264 -preset P -crf C -c:a copy OUT` on the same file.
    pub ffmpeg_fps: f64,
    /// The editor's frame preview (seek + decode + transform + composite of one frame, in a
    /// scrambled order as when scrubbing): median and worst, ms.
    pub preview_ms: (f64, f64),
    /// The strength calibration before the first export (composite and read-back of a few
    /// frames per segment; cached in the project for the later ones), ms.
    pub calibrate_ms: f64,
}

/// Runs the export benchmark at each of `options.sizes`.
pub fn run_export(options: &BenchOptions) -> anyhow::Result<Vec<ExportBenchRow>> {
    let dir = tempfile::tempdir().context("creating a scratch folder")?;
    let never = AtomicBool::new(false);
    let mut rows = Vec::new();
    for &(w, h) in &options.sizes {
        let clip = dir.path().join(format!("export_{w}x{h}.mp4"));
        let status = Command::new("ffmpeg")
            .args(["-y", "-v", "error", "-i"])
            .arg(crate::samples::demo_clip())
            .arg("-vf")
            .arg(format!("scale=-2:{h},pad={w}:{h}:(ow-iw)/2:0"))
            .args(["-c:v", "libx264", "-preset", "veryfast", "-c:a", "copy"])
            .arg(&clip)
            .status()
            .context("running the ffmpeg CLI (install ffmpeg)")?;
        if !status.success() {
            bail!("ffmpeg could not scale the demo clip to {w}x{h}");
        }
        let project = dir.path().join(format!("export_{w}x{h}.ron"));
        Project::new(&clip, &project, Default::default())?.save(&project)?;
        let start = Instant::now();
        let tracked = track_project(&project, &|_, _| {}, &never)?;
        let frames = tracked.frames;
        let track_ms = start.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64;
        let mut p = Project::load(&project)?;
        p.segments
            .push(Segment::new(0, frames, "happy").from_source("neutral"));
        let models = ModelSet::bundled();
        let start = Instant::now();
        crate::transform::ensure_transformed(&mut p, models)?;
        let transform_ms = start.elapsed().as_secs_f64() * 1e3 / frames.max(1) as f64;
        p.save(&project)?;
        // Composite alone, one thread, on decoded frames.
        let mut renderer = ProjectRenderer::open(&project, &AppearanceSettings::default())?;
        let edit = ExpressionEdit::new(&p, &mut renderer, AppearanceKind::Warp)?;
        let mut reader = FrameReader::open(&clip)?;
        let images: Vec<(usize, image::RgbImage)> = (0..frames)
            .step_by(4)
            .map(|n| Ok((n, reader.frame(n)?.image)))
            .collect::<anyhow::Result<_>>()?;
        // In a pool of one thread: the rasteriser's bands would otherwise share both cores.
        let one_thread = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .context("starting a one-thread pool")?;
        let (composed, seconds) = one_thread.install(|| {
            let start = Instant::now();
            let mut composed = 0usize;
            for (n, mut img) in images {
                composed += usize::from(edit.compose(n, &mut img).is_some());
            }
            (composed, start.elapsed().as_secs_f64())
        });
        let composite_ms = seconds * 1e3 / composed.max(1) as f64;
        let preview_ms = preview_latency(&p, &project, frames)?;
        let mut best_export = 0.0f64;
        let mut best_ffmpeg = 0.0f64;
        let mut calibrate_ms = 0.0f64;
        for _ in 0..options.repeat.max(1) {
            let out = dir.path().join(format!("ours_{w}x{h}.mp4"));
            let report = export_project(
                &project,
                &out,
                models,
                &ExportOptions {
                    settings: EncodeSettings {
                        crf: options.crf,
                        preset: options.preset,
                        ..EncodeSettings::default()
                    },
                    appearance: AppearanceKind::Warp,
                    overwrite: true,
                    cancel: None,
                    progress: None,
                    calibrate: true,
                },
            )?;
            if !report.calibrated.is_empty() {
                calibrate_ms = report.calibrate_ms;
            }
            let seconds = report.transcode.seconds + report.appearance_ms / 1e3;
            best_export = best_export.max(report.transcode.frames as f64 / seconds.max(1e-9));
            let theirs = dir.path().join(format!("ffmpeg_{w}x{h}.mp4"));
            let f = super::ffmpeg_transcode_fps(&clip, &theirs, options, frames)?
                .context("the ffmpeg CLI is needed for the baseline (install ffmpeg)")?;
            best_ffmpeg = best_ffmpeg.max(f);
        }
        rows.push(ExportBenchRow {
            clip: format!("{w}x{h}"),
            frames,
            track_ms,
            transform_ms,
            composite_ms,
            export_fps: best_export,
            ffmpeg_fps: best_ffmpeg,
            preview_ms,
            calibrate_ms,
        });
    }
    Ok(rows)
}

/// The editor's preview of single frames in a scrambled order (jumps forward and back, as a
/// user scrubs): each seeks, decodes, transforms the frame from the timeline and composites
/// it. Returns the median and the worst time, ms.
fn preview_latency(
    project: &Project,
    path: &std::path::Path,
    frames: usize,
) -> anyhow::Result<(f64, f64)> {
    let mut preview = Preview::open(project, path, AppearanceKind::Warp)?;
    let models = ModelSet::bundled();
    let mut times = Vec::new();
    // A fixed scramble of the whole clip: 37 is coprime to the clip lengths used here.
    for k in 0..frames.min(40) {
        let n = (k * 37 + 11) % frames;
        let start = Instant::now();
        let f = preview.frame(project, models, n)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(f);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], times[times.len() - 1]))
}

/// Prints export rows as a table.
pub fn print_export(rows: &[ExportBenchRow]) {
    println!(
        "export with a neutral → happy segment over the whole clip (tracked beforehand), beside a plain ffmpeg transcode of the same file"
    );
    println!(
        "{:<10} {:>6} {:>12} {:>15} {:>15} {:>11} {:>11} {:>7} {:>19} {:>13}",
        "clip",
        "frames",
        "track ms/fr",
        "transform ms/fr",
        "composite ms/fr",
        "export fps",
        "ffmpeg fps",
        "ratio",
        "preview ms med/max",
        "calibrate ms"
    );
    for r in rows {
        println!(
            "{:<10} {:>6} {:>12.2} {:>15.3} {:>15.2} {:>11.1} {:>11.1} {:>6.2}× {:>10.1} / {:>6.1} {:>13.0}",
            r.clip,
            r.frames,
            r.track_ms,
            r.transform_ms,
            r.composite_ms,
            r.export_fps,
            r.ffmpeg_fps,
            r.export_fps / r.ffmpeg_fps.max(1e-9),
            r.preview_ms.0,
            r.preview_ms.1,
            r.calibrate_ms
        );
    }
    println!(
        "(track = landmarks + clip fit; transform = mapping + Eq. 6; composite = re-render + mouth warp + pyramid blend, one thread; export = appearance estimate + decode + composite + encode + audio copy, both cores; preview = the editor's one-frame seek + decode + transform + composite, scrambled order; calibrate = the strength calibration before the first export, cached after)"
    );
}
