//! `moodshift bench`: end-to-end throughput of the media stage beside the ffmpeg CLI on the same
//! file, in the same run; the tracking stages per frame; the edited export ([`export`]).

pub mod export;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail};

use crate::media::color::Rect;
use crate::media::decode::{Decoder, Threads, VideoFrame, WorkingFormat};
use crate::media::encode::{Container, EncodeSettings, Muxer, Preset};
use crate::media::pipeline::TranscodeOptions;
use crate::media::{Edit, FrameProcessor, PassThrough, probe, transcode};

/// What to measure (also the `moodshift bench` arguments).
#[derive(Clone, Debug, clap::Args)]
pub struct BenchOptions {
    /// Frame sizes of the generated test clips and of the export's canvases (add 1920x1080
    /// for a 1080p row).
    #[arg(long, value_delimiter = ',', default_value = "640x480,1280x720", value_parser = parse_size)]
    pub sizes: Vec<(u32, u32)>,
    /// Length of each generated clip in seconds (30 fps).
    #[arg(long, default_value_t = 10)]
    pub seconds: u32,
    /// x264 preset for our encoder and ffmpeg's.
    #[arg(long, value_enum, default_value_t = Preset::Veryfast)]
    pub preset: Preset,
    /// x264 CRF for both.
    #[arg(long, default_value_t = 18.0)]
    pub crf: f32,
    /// Runs per measurement; the best is reported.
    #[arg(long, default_value_t = 2)]
    pub repeat: usize,
    /// Measure this file instead of generated clips.
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Parts to run (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub only: Vec<BenchPart>,
}

/// The parts of `moodshift bench`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchPart {
    /// Decode, encode and transcode beside ffmpeg.
    Media,
    /// The tracking stages per frame.
    Tracking,
    /// The edited export end to end and the editor's frame preview.
    Export,
}

impl BenchOptions {
    /// Whether `part` is to run.
    pub fn runs(&self, part: BenchPart) -> bool {
        self.only.is_empty() || self.only.contains(&part)
    }
}

/// Parses `WIDTHxHEIGHT`.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("'{s}' is not WIDTHxHEIGHT");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let parse = |v: &str| v.parse::<u32>().map_err(|_| bad());
    Ok((parse(w)?, parse(h)?))
}

/// Frames per second of each measurement on one clip.
#[derive(Clone, Debug)]
pub struct MediaBenchRow {
    /// Clip description (size or file name).
    pub clip: String,
    /// Frames in the clip.
    pub frames: usize,
    /// Decode to RGB (multi-threaded decoder).
    pub decode_fps: f64,
    /// Encode only (RGB → YUV → x264 → MP4) from frames held in memory.
    pub encode_fps: f64,
    /// Our pipeline with frames the processor does not want (no RGB conversion at all).
    pub untouched_fps: f64,
    /// Our pipeline, every frame decoded to RGB and passed on unchanged, audio copied.
    pub passthrough_fps: f64,
    /// Our pipeline, every frame decoded to RGB and written back in full.
    pub rewrite_fps: f64,
    /// `ffmpeg -i IN -c:v libx264 -preset P -crf C -c:a copy OUT`.
    pub ffmpeg_fps: Option<f64>,
}

impl MediaBenchRow {
    /// Our pass-through speed as a fraction of ffmpeg's.
    pub fn ratio(&self) -> Option<f64> {
        self.ffmpeg_fps.map(|f| self.passthrough_fps / f)
    }
}

/// Frames not wanted by the processor: measures the pipeline without any RGB conversion.
struct SkipAll;

impl FrameProcessor for SkipAll {
    fn wants_frame(&self, _index: usize) -> bool {
        false
    }

    fn process(&self, _frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        Ok(Edit::Unchanged)
    }
}

/// Every frame marked fully changed: measures the RGB → YUV write-back as well.
struct RewriteAll;

impl FrameProcessor for RewriteAll {
    fn process(&self, _frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        Ok(Edit::Full)
    }
}

/// The clips to measure: `options.input`, or one made by `make` per size in `dir`.
fn bench_clips(
    options: &BenchOptions,
    dir: &Path,
    prefix: &str,
    make: &dyn Fn(&Path, u32, u32) -> anyhow::Result<()>,
) -> anyhow::Result<Vec<(String, PathBuf)>> {
    if let Some(path) = &options.input {
        return Ok(vec![(path.display().to_string(), path.clone())]);
    }
    let mut clips = Vec::new();
    for &(w, h) in &options.sizes {
        let path = dir.join(format!("{prefix}_{w}x{h}.mp4"));
        make(&path, w, h)?;
        clips.push((format!("{w}x{h}"), path));
    }
    Ok(clips)
}

/// Runs the media benchmark and returns one row per clip.
pub fn run_media(options: &BenchOptions) -> anyhow::Result<Vec<MediaBenchRow>> {
    let dir = tempfile::tempdir().context("creating a scratch folder")?;
    let clips = bench_clips(options, dir.path(), "testsrc", &|path, w, h| {
        make_test_clip(path, w, h, options.seconds)
    })?;
    let settings = EncodeSettings {
        crf: options.crf,
        preset: options.preset,
        faststart: false,
    };
    let mut rows = Vec::new();
    for (name, path) in clips {
        let frames = probe(&path)?.frame_count();
        let best = |f: &mut dyn FnMut() -> anyhow::Result<f64>| -> anyhow::Result<f64> {
            let mut best = 0.0f64;
            for _ in 0..options.repeat.max(1) {
                best = best.max(f()?);
            }
            Ok(best)
        };
        let out = dir.path().join("out.mp4");
        let decode_fps = best(&mut || decode_fps(&path))?;
        let encode_fps = best(&mut || encode_fps(&path, &out, &settings))?;
        let pipeline = |processor: &dyn FrameProcessor| -> anyhow::Result<f64> {
            let report = transcode(
                &path,
                &out,
                processor,
                &TranscodeOptions {
                    settings: settings.clone(),
                    overwrite: true,
                    ..Default::default()
                },
            )?;
            Ok(report.fps())
        };
        let mut ffmpeg_fps = None;
        let mut passthrough_fps = 0.0f64;
        // Alternate ours and ffmpeg's so both see the same machine load.
        for _ in 0..options.repeat.max(1) {
            passthrough_fps = passthrough_fps.max(pipeline(&PassThrough)?);
            if let Some(f) = ffmpeg_transcode_fps(&path, &out, options, frames)? {
                ffmpeg_fps = Some(ffmpeg_fps.unwrap_or(0.0f64).max(f));
            }
        }
        let rewrite_fps = best(&mut || pipeline(&RewriteAll))?;
        let untouched_fps = best(&mut || pipeline(&SkipAll))?;
        rows.push(MediaBenchRow {
            clip: name,
            frames,
            decode_fps,
            encode_fps,
            untouched_fps,
            passthrough_fps,
            rewrite_fps,
            ffmpeg_fps,
        });
    }
    Ok(rows)
}

/// Prints rows as a table.
pub fn print_media(rows: &[MediaBenchRow], options: &BenchOptions) {
    println!(
        "media stage, x264 preset {} crf {}, {} rayon threads (best of {})",
        options.preset.as_str(),
        options.crf,
        rayon::current_num_threads(),
        options.repeat.max(1)
    );
    println!(
        "{:<14} {:>6} {:>11} {:>9} {:>10} {:>13} {:>13} {:>11} {:>7}",
        "clip",
        "frames",
        "decode→RGB",
        "encode",
        "untouched",
        "pass-through",
        "full rewrite",
        "ffmpeg CLI",
        "ratio"
    );
    for r in rows {
        let ff = r
            .ffmpeg_fps
            .map_or("n/a".to_string(), |f| format!("{f:.1}"));
        let ratio = r.ratio().map_or("n/a".to_string(), |x| format!("{x:.2}×"));
        println!(
            "{:<14} {:>6} {:>11.1} {:>9.1} {:>10.1} {:>13.1} {:>13.1} {:>11} {:>7}",
            r.clip,
            r.frames,
            r.decode_fps,
            r.encode_fps,
            r.untouched_fps,
            r.passthrough_fps,
            r.rewrite_fps,
            ff,
            ratio
        );
    }
    println!(
        "(frames per second; untouched = pipeline without RGB conversion, pass-through = every \
         frame to RGB and back unchanged, full rewrite = every frame converted back to YUV; \
         ratio = pass-through / ffmpeg CLI transcode of the same file)"
    );
}

/// End-to-end tracking speed on one clip (decode on its own thread, tracking in another).
#[derive(Clone, Debug)]
pub struct TrackBenchRow {
    /// Clip description.
    pub clip: String,
    /// Frames in the clip.
    pub frames: usize,
    /// Milliseconds per frame with the 468-point mesh.
    pub ms_468: f64,
    /// Milliseconds per frame with the 478-point mesh.
    pub ms_478: f64,
    /// Frames in which the face was found (478 model).
    pub found: usize,
    /// Milliseconds to load the detector and the 478 mesh (not in the per-frame figures).
    pub load_ms_478: f64,
    /// Fitting one frame warm-started from the previous one (the steady state), ms.
    pub fit_frame_ms: f64,
    /// The whole clip fit (focal search, identity, every frame) per frame, ms.
    pub fit_clip_ms: f64,
    /// Track (478) and fit end to end, frames per second.
    pub track_fit_fps: f64,
    /// Re-rendering one frame with its fitted expression (passes, shading, composite), ms.
    pub render_ms: f64,
    /// Mapping one frame's weights with the bundled neutral → happy generator and scoring the
    /// result with its discriminator (the paper's expression-mapping stage), µs.
    pub map_us: f64,
    /// Transforming one frame to happy (Eq. 6: window of mapped frames weighted by the
    /// discriminator, lip-correction QP), the clip's frames spread over the machine's threads, ms.
    pub transform_ms: f64,
}

/// Tracks the demo clip scaled onto 640×480 / 1280×720 canvases (or `options.input`).
pub fn run_tracking(options: &BenchOptions) -> anyhow::Result<Vec<TrackBenchRow>> {
    use crate::track::{FaceTracker, MeshModel, TrackerSettings, track_video};
    let dir = tempfile::tempdir().context("creating a scratch folder")?;
    let clips = bench_clips(options, dir.path(), "face", &|path, w, h| {
        let status = Command::new("ffmpeg")
            .args(["-y", "-v", "error", "-i"])
            .arg(crate::samples::demo_clip())
            .arg("-vf")
            .arg(format!("scale=-2:{h},pad={w}:{h}:(ow-iw)/2:0"))
            .args(["-c:v", "libx264", "-preset", "veryfast", "-an"])
            .arg(path)
            .status()
            .context("running the ffmpeg CLI (install ffmpeg)")?;
        if !status.success() {
            bail!("ffmpeg could not scale the demo clip to {w}x{h}");
        }
        Ok(())
    })?;
    let never = std::sync::atomic::AtomicBool::new(false);
    let mut rows = Vec::new();
    for (name, path) in clips {
        let mut ms = [0.0f64; 2];
        let mut load_ms = 0.0;
        let mut found = 0;
        let mut frames = 0;
        let mut last_track = None;
        for (k, model) in [MeshModel::Mesh468, MeshModel::Mesh478]
            .into_iter()
            .enumerate()
        {
            let mut best = f64::MAX;
            for _ in 0..options.repeat.max(1) {
                let settings = TrackerSettings {
                    model,
                    ..TrackerSettings::default()
                };
                let start = Instant::now();
                FaceTracker::new(settings)?;
                load_ms = start.elapsed().as_secs_f64() * 1e3;
                let start = Instant::now();
                let t = track_video(&path, settings, &|_, _| {}, &never)?;
                frames = t.frames.len();
                let per_frame = start.elapsed().as_secs_f64() * 1e3 - load_ms;
                best = best.min(per_frame / frames.max(1) as f64);
                found = t.found();
                last_track = Some(t);
            }
            ms[k] = best;
        }
        let (fit_frame_ms, fit_clip_ms, render_ms, map_us, transform_ms) = match &last_track {
            Some(t) => bench_fit(t)?,
            None => (0.0, 0.0, 0.0, 0.0, 0.0),
        };
        rows.push(TrackBenchRow {
            clip: name,
            frames,
            ms_468: ms[0],
            ms_478: ms[1],
            found,
            load_ms_478: load_ms,
            fit_frame_ms,
            fit_clip_ms,
            track_fit_fps: 1000.0 / (ms[1] + fit_clip_ms).max(1e-9),
            render_ms,
            map_us,
            transform_ms,
        });
    }
    Ok(rows)
}

/// Fits a tracked clip, maps, transforms and re-renders its frames: (warm per-frame fit ms,
/// whole clip fit per frame ms, render per frame ms, mapping per frame µs, transform per frame
/// ms).
fn bench_fit(track: &crate::track::VideoTrack) -> anyhow::Result<(f64, f64, f64, f64, f64)> {
    use crate::face::{Template, rig::Rig};
    use crate::fit::{FitModel, FitSettings, fit_clip};
    let frames: Vec<Option<&[[f32; 3]]>> = crate::track::point_sets(&track.frames);
    let template = Template::bundled();
    let (w, h) = (track.info.video.width, track.info.video.height);
    let start = Instant::now();
    let fit = fit_clip(&template, &frames, w, h, FitSettings::default())
        .context("no face to fit in the benchmark clip")?;
    let clip_ms = start.elapsed().as_secs_f64() * 1e3 / frames.len().max(1) as f64;
    let model = FitModel::new(
        &Rig::for_subject(&template, &fit.neutral),
        FitSettings::default(),
    );
    let mut previous = None;
    let mut fitted = 0usize;
    let start = Instant::now();
    for points in frames.iter().flatten() {
        let state = model.fit(&fit.camera, points, previous.as_ref(), None);
        previous = Some(state);
        fitted += 1;
    }
    let frame_ms = start.elapsed().as_secs_f64() * 1e3 / fitted.max(1) as f64;
    // Rendering: every fitted frame's mesh into passes, shaded and composited into a frame-sized
    // image (a flat albedo: the cost does not depend on the texture's content).
    let rig = Rig::for_subject(&template, &fit.neutral);
    let albedo = crate::appearance::texture::TextureMap {
        size: 512,
        texels: vec![[1.0; 3]; 512 * 512],
    };
    let lighting = crate::render::Lighting::ambient(0.7);
    let mut canvas = image::RgbImage::new(w, h);
    let mut rendered = 0usize;
    let start = Instant::now();
    for f in &fit.frames {
        let Some(pose) = f.pose else { continue };
        let passes =
            crate::render::render_face(&template, &rig.shape(&f.weights), &pose, &fit.camera, w, h);
        crate::appearance::frames::composite_into(&mut canvas, &passes, &lighting, &albedo);
        rendered += 1;
    }
    let render_ms = start.elapsed().as_secs_f64() * 1e3 / rendered.max(1) as f64;
    let set = crate::mapping::ModelSet::bundled();
    let route = set
        .route(
            crate::mapping::Expression::Neutral,
            crate::mapping::Expression::Happy,
        )
        .map_err(anyhow::Error::msg)?;
    let weights: Vec<&Vec<f32>> = fit
        .frames
        .iter()
        .filter(|f| f.pose.is_some())
        .map(|f| &f.weights)
        .collect();
    let start = Instant::now();
    for w in &weights {
        let mapped = route.map(w);
        std::hint::black_box(route.target_score(&mapped));
    }
    let map_us = start.elapsed().as_secs_f64() * 1e6 / weights.len().max(1) as f64;
    let all: Vec<Vec<f32>> = fit
        .frames
        .iter()
        .map(|f| {
            if f.pose.is_some() {
                f.weights.clone()
            } else {
                Vec::new()
            }
        })
        .collect();
    let segment = crate::project::Segment::new(0, all.len(), "happy").from_source("neutral");
    let transformer = crate::transform::Transformer::new(
        &fit.neutral,
        &crate::project::TransformSettings::default(),
    );
    let start = Instant::now();
    let out = transformer.segment(
        &segment,
        &route,
        &all,
        &crate::project::strength::SlotStrength::none(),
    )?;
    let transform_ms = start.elapsed().as_secs_f64() * 1e3 / out.len().max(1) as f64;
    Ok((frame_ms, clip_ms, render_ms, map_us, transform_ms))
}

/// Prints tracking rows as a table.
pub fn print_tracking(rows: &[TrackBenchRow]) {
    println!(
        "tracking, fitting, mapping, transformation and rendering, whole video pass (decode thread + tracking thread), per frame"
    );
    println!(
        "{:<14} {:>6} {:>14} {:>14} {:>10} {:>13} {:>11} {:>11} {:>14} {:>12} {:>11} {:>16}",
        "clip",
        "frames",
        "468: ms/frame",
        "478: ms/frame",
        "found",
        "478 load ms",
        "fit ms/fr",
        "clip fit ms",
        "track+fit fps",
        "render ms/fr",
        "map µs/fr",
        "transform ms/fr"
    );
    for r in rows {
        println!(
            "{:<14} {:>6} {:>14.2} {:>14.2} {:>10} {:>13.0} {:>11.2} {:>11.2} {:>14.1} {:>12.2} {:>11.1} {:>16.3}",
            r.clip,
            r.frames,
            r.ms_468,
            r.ms_478,
            format!("{}/{}", r.found, r.frames),
            r.load_ms_478,
            r.fit_frame_ms,
            r.fit_clip_ms,
            r.track_fit_fps,
            r.render_ms,
            r.map_us,
            r.transform_ms
        );
    }
}

/// Writes a testsrc2 + 440 Hz sine clip with the ffmpeg CLI (H.264 + AAC, 30 fps, GOP 60).
pub fn make_test_clip(path: &Path, width: u32, height: u32, seconds: u32) -> anyhow::Result<()> {
    let status = Command::new("ffmpeg")
        .args(["-y", "-v", "error", "-f", "lavfi", "-i"])
        .arg(format!("testsrc2=size={width}x{height}:rate=30"))
        .args([
            "-f",
            "lavfi",
            "-i",
            "sine=frequency=440:sample_rate=48000",
            "-t",
        ])
        .arg(seconds.to_string())
        .args([
            "-c:v", "libx264", "-preset", "veryfast", "-g", "60", "-pix_fmt", "yuv420p", "-c:a",
            "aac", "-b:a", "128k",
        ])
        .arg(path)
        .status()
        .context("running the ffmpeg CLI (install ffmpeg)")?;
    if !status.success() {
        bail!("ffmpeg could not generate {}", path.display());
    }
    Ok(())
}

fn decode_fps(path: &Path) -> anyhow::Result<f64> {
    let info = probe(path)?;
    let mut decoder = Decoder::open(&info, Threads::Auto)?;
    let working = decoder.working();
    let start = Instant::now();
    let mut n = 0usize;
    while let Some(f) = decoder.next_frame(&mut |_, _| {})? {
        std::hint::black_box(f.to_rgb(working));
        n += 1;
    }
    Ok(n as f64 / start.elapsed().as_secs_f64())
}

/// Encodes the clip's first frames (held in memory as RGB) repeatedly to the clip's length.
fn encode_fps(path: &Path, out: &Path, settings: &EncodeSettings) -> anyhow::Result<f64> {
    let mut info = probe(path)?;
    info.audio.clear();
    let mut decoder = Decoder::open(&info, Threads::Auto)?;
    let working: WorkingFormat = decoder.working();
    let mut held = Vec::new();
    while held.len() < 30 {
        match decoder.next_frame(&mut |_, _| {})? {
            Some(f) => held.push((f.to_rgb(working), f)),
            None => break,
        }
    }
    if held.is_empty() {
        bail!("no frame decoded");
    }
    let mut muxer = Muxer::create(out, Container::Mp4, &info, working, settings)?;
    let held_len = held.len();
    let start = Instant::now();
    let total = info.frame_count();
    for (i, &pts) in info.video.frames.pts.iter().enumerate() {
        let (rgb, template) = &mut held[i % held_len];
        let rect = Rect::full(rgb.width() as usize, rgb.height() as usize);
        template.write_rgb(rgb, rect, working);
        muxer.write_frame(template.frame.clone(), pts)?;
    }
    muxer.finish()?;
    Ok(total as f64 / start.elapsed().as_secs_f64())
}

/// `ffmpeg -i IN -c:v libx264 -preset P -crf C -c:a copy OUT` frames per second (none without
/// the ffmpeg CLI).
fn ffmpeg_transcode_fps(
    path: &Path,
    out: &Path,
    options: &BenchOptions,
    frames: usize,
) -> anyhow::Result<Option<f64>> {
    let start = Instant::now();
    let status = Command::new("ffmpeg")
        .args(["-y", "-v", "error", "-i"])
        .arg(path)
        .args([
            "-c:v",
            "libx264",
            "-preset",
            options.preset.as_str(),
            "-crf",
        ])
        .arg(options.crf.to_string())
        .args(["-c:a", "copy"])
        .arg(out)
        .status();
    match status {
        Ok(s) if s.success() => Ok(Some(frames as f64 / start.elapsed().as_secs_f64())),
        Ok(_) => bail!("the ffmpeg CLI failed on {}", path.display()),
        Err(_) => Ok(None),
    }
}
