//! `moodshift export`, `moodshift transform` and `moodshift preview`: the edited video and a
//! still of one edited frame.

use std::path::Path;

use anyhow::{Context, bail};
use image::RgbImage;

use moodshift::appearance::clip::{AppearanceSettings, ProjectRenderer};
use moodshift::export::video::{AppearanceKind, ExportOptions, ExpressionEdit, export_project};
use moodshift::mapping::{Expression, ModelSet};
use moodshift::media::{EncodeSettings, FrameReader};
use moodshift::project::readback::ReadbackRecord;
use moodshift::project::{Project, Segment};
use moodshift::track::TrackerSettings;
use moodshift::transform::timeline::{parse_duration, parse_time};

use super::EncodeArgs;
use super::progress::{cancel_flag, frame_progress, progress_bar};

/// The checks of an export's output and encoder settings, made before any work (tracking, the
/// project's cache): the output's name, folder and container, not an input, not an existing file
/// without `--overwrite`, a CRF x264 takes.
fn check_output(output: &Path, inputs: &[&Path], encode: &EncodeArgs) -> anyhow::Result<()> {
    moodshift::media::OutputFile::create(output, inputs, encode.overwrite)?;
    moodshift::media::encode::Container::from_path(output)?;
    if !(0.0..=51.0).contains(&encode.crf) {
        bail!(
            "--crf {}: give a value from 0 (lossless) to 51 (smallest); 18 is visually transparent",
            encode.crf
        );
    }
    Ok(())
}

/// `moodshift export PROJECT -o OUT`; with `calibrate`, each segment's strength calibrated on
/// this face first (cached in the project); with `check`, the read-back of the output against
/// the source at the end (`moodshift check`).
pub(super) fn run_export(
    project: &Path,
    output: &Path,
    appearance: AppearanceKind,
    models: &[std::path::PathBuf],
    encode: &EncodeArgs,
    check: bool,
    calibrate: bool,
) -> anyhow::Result<()> {
    let set = ModelSet::with_user_models(models)?;
    let loaded = Project::load(project)?;
    check_output(output, &[&loaded.source_path(project), project], encode)?;
    if loaded.segments.is_empty() {
        bail!(
            "{}: no segments to apply (add one with `moodshift segment add`); `moodshift \
             transcode` copies a video unchanged",
            project.display()
        );
    }
    let cancel = cancel_flag();
    let bar = progress_bar("exporting");
    let progress = frame_progress(&bar);
    let result = export_project(
        project,
        output,
        &set,
        &ExportOptions {
            settings: EncodeSettings {
                crf: encode.crf,
                preset: encode.preset,
                ..EncodeSettings::default()
            },
            appearance,
            overwrite: encode.overwrite,
            cancel: Some(&cancel),
            progress: Some(&progress),
            calibrate,
        },
    );
    bar.finish_and_clear();
    let report = result?;
    if !report.calibrated.is_empty() {
        let calibrated = Project::load(project)?;
        println!(
            "strength on this face (posed strength at intensity 1; {:.0} ms):",
            report.calibrate_ms
        );
        for &n in &report.calibrated {
            let segment = &calibrated.segments[n];
            if let Some(s) = calibrated
                .strength
                .iter()
                .find(|s| (s.start, s.end) == (segment.start, segment.end))
            {
                println!(
                    "  segment {}: {}: {}",
                    n + 1,
                    segment.expression,
                    s.describe()
                );
            }
        }
    }
    if report.transformed_now {
        println!("transformed the timeline (cached in {})", project.display());
    }
    let t = &report.transcode;
    println!(
        "{}: {} frames ({} with the new expression), {} audio packets copied, {:.1} s \
         ({:.1} fps; appearance estimated in {:.0} ms)",
        output.display(),
        t.frames,
        report.edited,
        t.audio_packets,
        t.seconds,
        t.fps(),
        report.appearance_ms
    );
    if check {
        let mut loaded = Project::load(project)?;
        let source = loaded.source_path(project);
        let spans = super::check::read_and_check(output, &source, Some(&loaded))?;
        print!(
            "read back (MediaPipe's blendshape network, output over input):\n{}",
            moodshift::export::readback::report(&spans)
        );
        // Kept in the project for the editor's inspector.
        if let Some(curves) = loaded.transformed.as_ref().map(|t| t.fingerprint.clone()) {
            loaded.readback = Some(ReadbackRecord {
                output: std::path::absolute(output).unwrap_or_else(|_| output.to_path_buf()),
                curves,
                spans,
            });
            loaded.save(project)?;
        }
    }
    Ok(())
}

/// `moodshift transform IN --to E -o OUT`: project beside OUT, track, one segment, export.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_transform_video(
    input: &Path,
    to: Expression,
    from: &str,
    span: Option<&str>,
    intensity: f32,
    ease: &str,
    output: &Path,
    appearance: AppearanceKind,
    encode: &EncodeArgs,
    check: bool,
    calibrate: bool,
) -> anyhow::Result<()> {
    let project_path = output.with_extension("ron");
    check_output(output, &[input], encode)?;
    if project_path.exists() && !encode.overwrite {
        bail!(
            "{} exists (the project this command keeps beside the output); pass --overwrite \
             to replace it",
            project_path.display()
        );
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut project = Project::new(input, &project_path, TrackerSettings::default())?;
    let fps = {
        let (n, d) = project.video.frame_rate;
        if n > 0 && d > 0 {
            f64::from(n) / f64::from(d)
        } else {
            25.0
        }
    };
    let times = project.video.frame_times.clone();
    let (start, end) = match span {
        None => (0, project.video.frames),
        Some(text) => {
            let (a, b) = text
                .split_once("..")
                .with_context(|| format!("--segment {text}: give START..END, e.g. 1.0s..3.5s"))?;
            (
                parse_time(a, &times, fps).map_err(anyhow::Error::msg)?,
                parse_time(b, &times, fps).map_err(anyhow::Error::msg)?,
            )
        }
    };
    let ease = parse_duration(ease, fps).map_err(anyhow::Error::msg)?;
    let length = end.saturating_sub(start);
    let source = match from {
        "auto" => None,
        name => Some(
            name.parse::<Expression>()
                .map_err(anyhow::Error::msg)?
                .name()
                .to_string(),
        ),
    };
    project.segments.push(Segment {
        start,
        end,
        expression: to.name().to_string(),
        intensity,
        ease_in: ease.min(length / 2),
        ease_out: ease.min(length / 2),
        source,
    });
    moodshift::project::check_segments(&project.segments, project.video.frames)
        .map_err(anyhow::Error::msg)?;
    project.save(&project_path)?;
    super::project::run_track(&project_path)?;
    if Project::load(&project_path)?.performance.is_none() {
        bail!(
            "no face was found in {}; nothing to transform (the project {} is kept)",
            input.display(),
            project_path.display()
        );
    }
    run_export(
        &project_path,
        output,
        appearance,
        &[],
        encode,
        check,
        calibrate,
    )?;
    println!("project: {}", project_path.display());
    Ok(())
}

/// `moodshift preview PROJECT --frame N -o PNG`: source | result | result with the target mesh.
pub(super) fn run_preview(
    project_path: &Path,
    frame: usize,
    output: &Path,
    appearance: AppearanceKind,
    overwrite: bool,
) -> anyhow::Result<()> {
    let set = ModelSet::bundled();
    let mut project = Project::load(project_path)?;
    let video = project.verify_source(project_path)?;
    if frame >= project.video.frames {
        bail!(
            "frame {frame} is out of range (the video has {} frames)",
            project.video.frames
        );
    }
    if moodshift::transform::ensure_transformed(&mut project, set)? {
        project.save(project_path)?;
    }
    let mut renderer = ProjectRenderer::open(project_path, &AppearanceSettings::default())?;
    let edit = ExpressionEdit::new(&project, &mut renderer, appearance)?;
    let source = FrameReader::open(&video)?.frame(frame)?.image;
    let mut result = source.clone();
    let changed = edit.compose(frame, &mut result).is_some();
    let mut overlay = result.clone();
    if let Some(points) = edit.target_points(frame) {
        moodshift::track::overlay::draw_points(&mut overlay, &points);
    }
    let (w, h) = source.dimensions();
    let mut sheet = RgbImage::new(w * 3, h);
    for (k, img) in [&source, &result, &overlay].into_iter().enumerate() {
        image::imageops::replace(&mut sheet, img, i64::from(w) * k as i64, 0);
    }
    let out = moodshift::media::OutputFile::create(output, &[project_path, &video], overwrite)?;
    sheet
        .save_with_format(out.temp_path(), image::ImageFormat::Png)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    println!(
        "{}: frame {frame}, source | result | mesh{}",
        output.display(),
        if changed {
            ""
        } else {
            " (outside every segment or without a face: unchanged)"
        }
    );
    Ok(())
}

/// Source frames over their edited versions, `frames` side by side, each scaled by `scale`.
fn contact_sheet(
    project_path: &Path,
    frames: &[usize],
    scale: u32,
    appearance: AppearanceKind,
) -> anyhow::Result<RgbImage> {
    let project = Project::load(project_path)?;
    let video = project.verify_source(project_path)?;
    let mut renderer = ProjectRenderer::open(project_path, &AppearanceSettings::default())?;
    let edit = ExpressionEdit::new(&project, &mut renderer, appearance)?;
    let mut reader = FrameReader::open(&video)?;
    let (w, h) = (project.video.width * scale, project.video.height * scale);
    let mut sheet = RgbImage::new(w * frames.len() as u32, h * 2);
    for (k, &n) in frames.iter().enumerate() {
        let source = reader.frame(n)?.image;
        let mut result = source.clone();
        edit.compose(n, &mut result);
        for (row, img) in [source, result].iter().enumerate() {
            let big = image::imageops::resize(img, w, h, image::imageops::FilterType::Lanczos3);
            image::imageops::replace(
                &mut sheet,
                &big,
                i64::from(w) * k as i64,
                i64::from(h) * row as i64,
            );
        }
    }
    Ok(sheet)
}

/// `moodshift demo`: the bundled talking clip made happy, with its curves, a contact sheet and
/// one re-rendered frame.
pub(super) fn run_demo(output: &Path) -> anyhow::Result<()> {
    let sample = moodshift::samples::carphone();
    if !sample.exists() {
        bail!(
            "the bundled sample {} is missing (run samples/fetch_samples.sh)",
            sample.display()
        );
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let project = output.with_extension("ron");
    let mut p = Project::new(&sample, &project, TrackerSettings::default())?;
    p.save(&project)?;
    super::project::run_track(&project)?;
    p = Project::load(&project)?;
    let frames = p.video.frames;
    p.segments
        .push(Segment::new(0, frames, "happy").from_source("neutral"));
    p.save(&project)?;
    let encode = EncodeArgs {
        crf: 18.0,
        preset: moodshift::media::Preset::Medium,
        overwrite: true,
    };
    run_export(
        &project,
        output,
        AppearanceKind::Warp,
        &[],
        &encode,
        true,
        true,
    )?;
    super::mapping::run_curves(
        &project,
        &output.with_extension("livelink.csv"),
        moodshift::export::curves::CurveFormat::Livelink,
        None,
        true,
    )?;
    super::mapping::run_curves(
        &project,
        &output.with_extension("happy.livelink.csv"),
        moodshift::export::curves::CurveFormat::Livelink,
        Some(&[]),
        true,
    )?;
    let picks: Vec<usize> = [0.1, 0.37, 0.63, 0.9]
        .iter()
        .map(|f| ((frames as f64 * f) as usize).min(frames.saturating_sub(1)))
        .collect();
    let sheet = contact_sheet(&project, &picks, 2, AppearanceKind::Warp)?;
    let sheet_path = output.with_extension("sheet.png");
    let out = moodshift::media::OutputFile::create(&sheet_path, &[&project, &sample], true)?;
    sheet
        .save_with_format(out.temp_path(), image::ImageFormat::Png)
        .with_context(|| format!("writing {}", sheet_path.display()))?;
    out.commit()?;
    println!(
        "{}: frames {picks:?}, source above, happy below",
        sheet_path.display()
    );
    let settings = AppearanceSettings::default();
    super::render::run_render(
        &project,
        60.min(frames.saturating_sub(1)),
        &output.with_extension("render.png"),
        &settings,
        None,
        true,
    )?;
    println!("demo: wrote {}", output.display());
    Ok(())
}
