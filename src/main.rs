//! The `moodshift` command-line tool.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use moodshift::bench::{self, BenchOptions};
use moodshift::export::curves::CurveFormat;
use moodshift::export::video::AppearanceKind;
use moodshift::mapping::Expression;
use moodshift::media::pipeline::TranscodeOptions;
use moodshift::media::{
    EncodeSettings, MediaError, MediaInfo, PassThrough, Preset, Progress, probe, transcode,
};
use moodshift::project::{Project, ProjectError};
use moodshift::track::overlay::Overlay;
use moodshift::track::{MeshModel, TrackError, TrackerSettings, track_video};

mod check_cmd;
mod export_cmd;
mod segment_cmd;

use export_cmd::{run_demo, run_export, run_preview, run_transform_video};

#[derive(Parser)]
#[command(
    name = "moodshift",
    version,
    about = "Post-production facial expression editing for video"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show the streams, timing and frame count of a media file.
    Probe {
        /// The file to inspect.
        input: PathBuf,
        /// Also list every frame's timestamp.
        #[arg(long)]
        frames: bool,
    },
    /// Re-encode a video through moodshift's pipeline (frames unchanged, audio copied).
    Transcode {
        /// The input video.
        input: PathBuf,
        /// The output file (.mp4, .mov or .mkv).
        output: PathBuf,
        #[command(flatten)]
        encode: EncodeArgs,
    },
    /// Track the face and write a copy of the video with landmarks and mesh drawn over it.
    Landmarks {
        /// The input video.
        input: PathBuf,
        /// The output video (.mp4, .mov or .mkv).
        #[arg(short, long)]
        output: PathBuf,
        /// Face-mesh model: 478 (refined lips, eyes, irises) or 468.
        #[arg(long, value_enum, default_value_t = MeshModel::Mesh478)]
        model: MeshModel,
        /// Which face to follow when several are visible at the start (0 = the largest).
        #[arg(long, default_value_t = 0)]
        face: usize,
        #[command(flatten)]
        encode: EncodeArgs,
    },
    /// Check the blendshape rig with MediaPipe's blendshape network: on the canonical face, or
    /// composited into a photo (`--image`) and read back from the re-tracked result.
    Rig {
        /// Composite each main shape at weight 1 into the face of this image, re-track the
        /// result and report the network's reading before and after (docs/RIG.md).
        #[arg(long, conflicts_with_all = ["table", "sheet"])]
        image: Option<PathBuf>,
        /// With --image: write the composited images side by side (untouched first) as PNG.
        #[arg(long, requires = "image")]
        composites: Option<PathBuf>,
        /// Also print the full response table (every output's rise for every shape) as Markdown.
        #[arg(long)]
        table: bool,
        /// Write a contact sheet of every shape (weights 0.5 and 1, front and ¾ view) as PNG.
        #[arg(long)]
        sheet: Option<PathBuf>,
        /// Frame the sheet's views on the mouth instead of the whole face.
        #[arg(long, requires = "sheet")]
        mouth: bool,
        /// Replace the sheet file when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Make a project for a video (tracking comes next, with `moodshift track`).
    New {
        /// The video.
        input: PathBuf,
        /// The project file to write (default: the video's name with .ron, beside it).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Face-mesh model: 478 (refined lips, eyes, irises) or 468.
        #[arg(long, value_enum, default_value_t = MeshModel::Mesh478)]
        model: MeshModel,
        /// Which face to follow when several are visible at the start (0 = the largest).
        #[arg(long, default_value_t = 0)]
        face: usize,
        /// Replace the project file when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Track and fit the face in every frame of a project's video (an interrupted run continues
    /// where it stopped).
    Track {
        /// The project file.
        project: PathBuf,
        /// Take the person's identity (neutral face) from this tracked project of the same
        /// person — ideally a neutral shot — instead of estimating it from this clip, so that an
        /// expression held through the whole clip is measured, not absorbed into the face.
        #[arg(long, value_name = "PROJECT")]
        identity_from: Option<PathBuf>,
    },
    /// Export a tracked project's blendshape curves.
    Curves {
        /// The project file.
        project: PathBuf,
        /// The file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// livelink (Live Link Face CSV), csv or json.
        #[arg(long, value_enum, default_value_t = CurveFormat::Livelink)]
        format: CurveFormat,
        /// Export the transformed curves (the timeline's segments applied, Eq. 6); computed and
        /// cached in the project when the cache is missing or stale.
        #[arg(long)]
        transformed: bool,
        /// Extra model files, used before the bundled ones (with --transformed).
        #[arg(long = "model", requires = "transformed")]
        models: Vec<PathBuf>,
        /// Replace the output when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Export the project's video with its timeline applied: the face re-rendered with the
    /// transformed expression in every segment, the original audio copied untouched.
    Export {
        /// The project file.
        project: PathBuf,
        /// The video to write (.mp4, .mov or .mkv).
        #[arg(short, long)]
        output: PathBuf,
        /// How the face is re-rendered: warp (the frame's own pixels on the new geometry) or
        /// albedo (the clip's static albedo under the estimated lighting).
        #[arg(long, value_enum, default_value_t = AppearanceKind::Warp)]
        appearance: AppearanceKind,
        /// Extra model files, used before the bundled ones.
        #[arg(long = "model")]
        models: Vec<PathBuf>,
        #[command(flatten)]
        encode: EncodeArgs,
        #[command(flatten)]
        steps: StepArgs,
    },
    /// One shot: a new project for IN (beside the output), tracking, one segment and the export.
    Transform {
        /// The input video.
        input: PathBuf,
        /// Target expression.
        #[arg(long)]
        to: Expression,
        /// The expression the clip shows, or `auto` to detect it.
        #[arg(long, default_value = "auto")]
        from: String,
        /// The span to change, `START..END` (frames, seconds like 1.5s, or timecode); default the
        /// whole clip.
        #[arg(long)]
        segment: Option<String>,
        /// Strength in [0, 1].
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        intensity: f32,
        /// Fade-in and fade-out length (frames or seconds).
        #[arg(long, default_value = "0.3s")]
        ease: String,
        /// The video to write; the project is kept beside it (same name, .ron).
        #[arg(short, long)]
        output: PathBuf,
        /// How the face is re-rendered.
        #[arg(long, value_enum, default_value_t = AppearanceKind::Warp)]
        appearance: AppearanceKind,
        #[command(flatten)]
        encode: EncodeArgs,
        #[command(flatten)]
        steps: StepArgs,
    },
    /// Write one frame of a project as source | result | result with the target mesh drawn over.
    Preview {
        /// The project file.
        project: PathBuf,
        /// Frame number (presentation order, from 0).
        #[arg(long)]
        frame: usize,
        /// The PNG to write.
        #[arg(short, long)]
        output: PathBuf,
        /// How the face is re-rendered.
        #[arg(long, value_enum, default_value_t = AppearanceKind::Warp)]
        appearance: AppearanceKind,
        /// Replace the output when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Edit a project's timeline: segments with a target expression, intensity and easing.
    Segment {
        #[command(subcommand)]
        action: segment_cmd::SegmentAction,
    },
    /// Re-render one frame of a tracked project with its tracked expression (estimating the
    /// clip's lighting and albedo first): frame | static albedo | dynamic texture | difference.
    Render {
        /// The project file.
        project: PathBuf,
        /// Frame number (presentation order, from 0).
        #[arg(long)]
        frame: usize,
        /// The PNG to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Tracked frames from the start of the clip the lighting and albedo are estimated from.
        #[arg(long, default_value_t = 20)]
        estimate_frames: usize,
        /// Albedo texture side in texels.
        #[arg(long, default_value_t = 512)]
        texture_size: usize,
        /// Also write the frame's render passes (colour, coverage, depth, normals, UV) as a
        /// multi-layer EXR.
        #[arg(long)]
        passes: Option<PathBuf>,
        /// Replace the output when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Train an expression model (a CycleGAN in blendshape space) from the `--from` domain to the
    /// `--to` domain, on tracked data or on the EMFACS prototypes.
    Train {
        /// Source domain (neutral, happy, sad, angry, surprised, disgusted, fearful, contempt,
        /// calm).
        #[arg(long)]
        from: Expression,
        /// Target domain.
        #[arg(long)]
        to: Expression,
        /// Tracked projects whose segments carry a `source` label, videos, or dataset folders
        /// whose files follow the RAVDESS, MEAD or SAVEE naming (tracked here when not yet).
        #[arg(required_unless_present = "prototypes")]
        data: Vec<PathBuf>,
        /// Train on samples of the EMFACS emotion prototypes instead (how the bundled models
        /// are made; docs/MAPPING.md).
        #[arg(long, conflicts_with = "data")]
        prototypes: bool,
        /// Prototype samples per domain.
        #[arg(long, default_value_t = 2000, requires = "prototypes")]
        samples: usize,
        /// The model file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Where projects for untracked videos go (default: `moodshift-projects` beside the
        /// output).
        #[arg(long)]
        projects: Option<PathBuf>,
        /// Training epochs (at least: small data sets get more, up to `--min-steps` Adam steps).
        #[arg(long, default_value_t = 200)]
        epochs: usize,
        /// The fewest Adam steps to make.
        #[arg(long, default_value_t = 25_000)]
        min_steps: usize,
        /// Adam learning rate (for the first half of training, then falling linearly to 0).
        #[arg(long, default_value_t = 1e-3, allow_negative_numbers = true)]
        rate: f32,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Replace the output when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// What MediaPipe's blendshape network sees change in an edited video: per segment, the
    /// change each cue was asked for and the change seen in the output over the input.
    Check {
        /// The edited video.
        output: PathBuf,
        /// The video it was made from.
        #[arg(long)]
        against: PathBuf,
        /// The project with the segments (default: the `.ron` beside the output or the input).
        #[arg(long)]
        project: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Report which expression a tracked project's frames most likely show, by the
    /// discriminators of the bundled (and given) models.
    Detect {
        /// The project file.
        project: PathBuf,
        /// First frame (default: the first).
        #[arg(long)]
        start: Option<usize>,
        /// Last frame, inclusive (default: the last).
        #[arg(long)]
        end: Option<usize>,
        /// Extra model files, used before the bundled ones.
        #[arg(long = "model")]
        models: Vec<PathBuf>,
    },
    /// Map a tracked project's blendshape curves to another expression frame by frame (the
    /// CycleGAN generators alone, no smoothing or lip correction) and export them.
    Map {
        /// The project file.
        project: PathBuf,
        /// The expression the clip shows, or `auto` to detect it.
        #[arg(long, default_value = "auto")]
        from: String,
        /// The expression to map to.
        #[arg(long)]
        to: Expression,
        /// The file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// livelink (Live Link Face CSV), csv or json.
        #[arg(long, value_enum, default_value_t = CurveFormat::Livelink)]
        format: CurveFormat,
        /// Extra model files, used before the bundled ones.
        #[arg(long = "model")]
        models: Vec<PathBuf>,
        /// Replace the output when it exists.
        #[arg(long)]
        overwrite: bool,
    },
    /// Run the pipeline on the bundled talking clip (samples/carphone_pristine.mp4): track it
    /// (out/demo.ron), make it happy (out/demo.mp4, before/after frames in out/demo.sheet.png),
    /// its tracked and transformed curves (out/demo.livelink.csv, out/demo.happy.livelink.csv)
    /// and frame 60 re-rendered with its tracked expression (out/demo.render.png).
    Demo {
        /// Where to write the result.
        #[arg(short, long, default_value = "out/demo.mp4")]
        output: PathBuf,
    },
    /// Measure throughput beside the ffmpeg CLI on the same files.
    Bench(BenchOptions),
}

/// The steps around an export that can be skipped.
#[derive(clap::Args)]
struct StepArgs {
    /// Skip the read-back of the output (`moodshift check`) at the end.
    #[arg(long)]
    no_check: bool,
    /// Skip the strength calibration on this face (intensity 1 is then the mapping's own
    /// change); drops the project's calibrations.
    #[arg(long)]
    no_calibrate: bool,
}

#[derive(clap::Args)]
struct EncodeArgs {
    /// x264 constant rate factor (0 lossless, 18 visually transparent, 23 x264's default).
    #[arg(long, default_value_t = 18.0, allow_negative_numbers = true)]
    crf: f32,
    /// x264 preset (slower = smaller file at the same quality).
    #[arg(long, value_enum, default_value_t = Preset::Medium)]
    preset: Preset,
    /// Replace the output file when it exists.
    #[arg(long)]
    overwrite: bool,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("MOODSHIFT_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let cancelled = matches!(e.downcast_ref::<MediaError>(), Some(MediaError::Cancelled))
                || matches!(
                    e.downcast_ref::<TrackError>(),
                    Some(TrackError::Media(MediaError::Cancelled))
                )
                || matches!(
                    e.downcast_ref::<ProjectError>(),
                    Some(ProjectError::Track(TrackError::Media(
                        MediaError::Cancelled
                    )))
                );
            if cancelled {
                eprintln!("stopped: cancelled; no output was written");
                ExitCode::from(130)
            } else {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        }
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Probe { input, frames } => {
            let info = probe(&input)?;
            print_info(&info, frames);
            Ok(())
        }
        Command::Transcode {
            input,
            output,
            encode,
        } => {
            let settings = EncodeSettings {
                crf: encode.crf,
                preset: encode.preset,
                ..EncodeSettings::default()
            };
            run_transcode(&input, &output, settings, encode.overwrite)
        }
        Command::Landmarks {
            input,
            output,
            model,
            face,
            encode,
        } => run_landmarks(&input, &output, model, face, &encode),
        Command::Rig {
            image: Some(image),
            composites,
            overwrite,
            ..
        } => run_rig_image(&image, composites.as_deref(), overwrite),
        Command::Rig {
            table,
            sheet,
            mouth,
            overwrite,
            ..
        } => {
            let framing = if mouth {
                moodshift::face::sheet::Framing::Mouth
            } else {
                moodshift::face::sheet::Framing::Face
            };
            run_rig(table, sheet.as_deref(), framing, overwrite)
        }
        Command::New {
            input,
            output,
            model,
            face,
            overwrite,
        } => {
            let output = output.unwrap_or_else(|| input.with_extension("ron"));
            run_new(&input, &output, model, face, overwrite)
        }
        Command::Track {
            project,
            identity_from,
        } => run_track_with(&project, identity_from.as_deref()),
        Command::Train {
            from,
            to,
            data,
            prototypes,
            samples,
            output,
            projects,
            epochs,
            min_steps,
            rate,
            seed,
            overwrite,
        } => {
            let settings = moodshift::mapping::cyclegan::TrainSettings {
                epochs,
                min_steps,
                rate,
                seed,
                ..Default::default()
            };
            let source = if prototypes {
                TrainSource::Prototypes(samples)
            } else {
                TrainSource::Data(data)
            };
            let projects = projects.unwrap_or_else(|| {
                output
                    .parent()
                    .unwrap_or_else(|| Path::new(""))
                    .join("moodshift-projects")
            });
            run_train(from, to, source, &output, &projects, &settings, overwrite)
        }
        Command::Check {
            output,
            against,
            project,
            json,
        } => check_cmd::run_check(&output, &against, project.as_deref(), json),
        Command::Detect {
            project,
            start,
            end,
            models,
        } => run_detect(&project, start, end, &models),
        Command::Map {
            project,
            from,
            to,
            output,
            format,
            models,
            overwrite,
        } => run_map(&project, &from, to, &output, format, &models, overwrite),
        Command::Curves {
            project,
            output,
            format,
            transformed,
            models,
            overwrite,
        } => run_curves(
            &project,
            &output,
            format,
            transformed.then_some(&models[..]),
            overwrite,
        ),
        Command::Segment { action } => segment_cmd::run(action),
        Command::Export {
            project,
            output,
            appearance,
            models,
            encode,
            steps,
        } => run_export(
            &project,
            &output,
            appearance,
            &models,
            &encode,
            !steps.no_check,
            !steps.no_calibrate,
        ),
        Command::Transform {
            input,
            to,
            from,
            segment,
            intensity,
            ease,
            output,
            appearance,
            encode,
            steps,
        } => run_transform_video(
            &input,
            to,
            &from,
            segment.as_deref(),
            intensity,
            &ease,
            &output,
            appearance,
            &encode,
            !steps.no_check,
            !steps.no_calibrate,
        ),
        Command::Preview {
            project,
            frame,
            output,
            appearance,
            overwrite,
        } => run_preview(&project, frame, &output, appearance, overwrite),
        Command::Render {
            project,
            frame,
            output,
            estimate_frames,
            texture_size,
            passes,
            overwrite,
        } => {
            let settings = moodshift::appearance::clip::AppearanceSettings {
                frames: estimate_frames,
                texture_size: texture_size.clamp(16, 8192),
                ..Default::default()
            };
            run_render(
                &project,
                frame,
                &output,
                &settings,
                passes.as_deref(),
                overwrite,
            )
        }
        Command::Demo { output } => run_demo(&output),
        Command::Bench(options) => {
            use moodshift::bench::BenchPart;
            if options.runs(BenchPart::Media) {
                let rows = bench::run_media(&options)?;
                bench::print_media(&rows, &options);
                println!();
            }
            if options.runs(BenchPart::Tracking) {
                let rows = bench::run_tracking(&options)?;
                bench::print_tracking(&rows);
                println!();
            }
            if options.runs(BenchPart::Export) {
                let rows = bench::export::run_export(&options)?;
                bench::export::print_export(&rows);
            }
            Ok(())
        }
    }
}

fn progress_bar(what: &str) -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} {{elapsed_precise}} [{{wide_bar}}] {{pos}}/{{len}} frames  {{per_sec}}  ETA {{eta}}"
        ))
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar
}

/// Moves `bar` along with an export's progress.
fn frame_progress(bar: &ProgressBar) -> impl Fn(Progress) + Sync + '_ {
    move |p: Progress| {
        if bar.length() != Some(p.total as u64) {
            bar.set_length(p.total as u64);
        }
        bar.set_position(p.done as u64);
    }
}

fn cancel_flag() -> Arc<AtomicBool> {
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&cancel);
    // The pipeline checks the flag every frame and removes its partial output.
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
    cancel
}

fn run_new(
    input: &Path,
    output: &Path,
    model: MeshModel,
    face: usize,
    overwrite: bool,
) -> anyhow::Result<()> {
    // The same checks as any output: never the input, existing files only with --overwrite.
    moodshift::media::OutputFile::create(output, &[input], overwrite)?;
    let settings = TrackerSettings {
        model,
        face_index: face,
        ..TrackerSettings::default()
    };
    let project = Project::new(input, output, settings)?;
    project.save(output)?;
    println!(
        "{}: project for {} ({} frames, {}x{}); next: moodshift track {}",
        output.display(),
        input.display(),
        project.video.frames,
        project.video.width,
        project.video.height,
        output.display()
    );
    Ok(())
}

pub(crate) fn run_track(project: &Path) -> anyhow::Result<()> {
    run_track_with(project, None)
}

fn run_track_with(project: &Path, identity_from: Option<&Path>) -> anyhow::Result<()> {
    let cancel = cancel_flag();
    let bar = progress_bar("tracking");
    let result = moodshift::project::track_project_with_identity(
        project,
        identity_from,
        &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        &cancel,
    );
    bar.finish_and_clear();
    let report = match result {
        Err(ProjectError::Track(TrackError::Media(MediaError::Cancelled))) => {
            eprintln!(
                "stopped: tracking interrupted; the frames tracked so far are kept, run \
                 `moodshift track {}` again to continue",
                project.display()
            );
            std::process::exit(130);
        }
        r => r?,
    };
    if report.resumed_at > 0 && report.resumed_at < report.frames {
        println!("continued from frame {}", report.resumed_at);
    }
    print!(
        "{}: face in {} of {} frames",
        project.display(),
        report.found,
        report.frames
    );
    match report.mean_error {
        Some((px, iod)) => println!(
            "; mean landmark error {px:.2} px ({:.2} % of the interocular distance); fit {:.1} ms/frame",
            iod * 100.0,
            report.fit_ms_per_frame
        ),
        None => println!("; nothing to fit"),
    }
    Ok(())
}

/// What `moodshift train` learns from.
enum TrainSource {
    /// Projects, videos and dataset folders.
    Data(Vec<PathBuf>),
    /// This many EMFACS prototype samples per domain.
    Prototypes(usize),
}

fn run_train(
    from: Expression,
    to: Expression,
    source: TrainSource,
    output: &Path,
    projects_dir: &Path,
    settings: &moodshift::mapping::cyclegan::TrainSettings,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::mapping::{ExpressionModel, training};
    if from == to {
        bail!("--from and --to are both {from}; a model maps between two different expressions");
    }
    let inputs = match &source {
        TrainSource::Data(data) => training::resolve(data, from, to)?,
        TrainSource::Prototypes(_) => Vec::new(),
    };
    let sources: Vec<&Path> = inputs
        .iter()
        .map(|i| match i {
            training::Input::Project(p) => p.as_path(),
            training::Input::Video { path, .. } => path.as_path(),
        })
        .collect();
    let out = moodshift::media::OutputFile::create(output, &sources, overwrite)?;
    let cancel = cancel_flag();
    let data = match source {
        TrainSource::Prototypes(n) => training::prototype_data(from, to, n, settings.seed),
        TrainSource::Data(_) => {
            let bar = progress_bar("tracking");
            let projects = training::prepare(
                &inputs,
                projects_dir,
                &|i, n, done, total| {
                    bar.set_message(format!("clip {} of {n}", i + 1));
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                },
                &cancel,
            );
            bar.finish_and_clear();
            training::gather(&projects?, from, to)?
        }
    };
    println!(
        "training {from} → {to} on {} {from} and {} {to} frames, {} frames of other \
         expressions ({})",
        data.xs.len(),
        data.ys.len(),
        data.others.len(),
        data.summary.source
    );
    let epochs = settings.effective_epochs(data.xs.len().max(data.ys.len()));
    let bar = ProgressBar::new(epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} epoch {pos}/{len} {msg} ({eta} left)")
            .expect("a valid template"),
    );
    let started = std::time::Instant::now();
    let model = ExpressionModel::train(from, to, &data, settings, &mut |_, l| {
        if cancel.load(Ordering::Relaxed) {
            bar.finish_and_clear();
            let _ = std::fs::remove_file(out.temp_path());
            eprintln!("stopped: training interrupted; no model was written");
            std::process::exit(130);
        }
        bar.inc(1);
        bar.set_message(format!(
            "G {:.3}  D {:.3}  cycle {:.4}{}",
            l.generators,
            l.discriminators,
            l.cycle,
            l.held_out
                .map_or(String::new(), |d| format!("  held-out distance {d:.4}"))
        ));
    })
    .context("no training samples")?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    std::fs::write(out.temp_path(), model.to_bytes())
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    println!(
        "{}: trained in {seconds:.0} s; final losses: generators {:.3}, discriminators {:.3}, \
         cycle L1 {:.4} per weight{}",
        output.display(),
        model.losses.generators,
        model.losses.discriminators,
        model.losses.cycle,
        model.losses.held_out.map_or(String::new(), |d| format!(
            "; held-out distance to the other domain {d:.4}"
        ))
    );
    println!("mean change G makes on the {from} frames (largest first):");
    for (name, change) in model.mean_change(&data.xs).iter().take(12) {
        println!("  {name:20} {change:+.3}");
    }
    Ok(())
}

/// The tracked frames `start..=end` of a project (52 weights each).
fn tracked_frames(
    project: &Project,
    start: Option<usize>,
    end: Option<usize>,
) -> anyhow::Result<Vec<Vec<f32>>> {
    let perf = project
        .performance
        .as_ref()
        .context("the project is not tracked yet (run `moodshift track` first)")?;
    let last = perf.frames.len().saturating_sub(1);
    let (a, b) = (start.unwrap_or(0), end.unwrap_or(last).min(last));
    if a > b {
        bail!(
            "the range {a}..={b} holds no frames (the clip has {} frames)",
            perf.frames.len()
        );
    }
    let frames: Vec<Vec<f32>> = perf.frames[a..=b]
        .iter()
        .filter(|f| f.presence == moodshift::fit::Presence::Tracked)
        .map(|f| f.weights.clone())
        .collect();
    if frames.is_empty() {
        bail!("no face was tracked in frames {a}..={b}");
    }
    Ok(frames)
}

fn run_detect(
    project: &Path,
    start: Option<usize>,
    end: Option<usize>,
    models: &[PathBuf],
) -> anyhow::Result<()> {
    let set = moodshift::mapping::ModelSet::with_user_models(models)?;
    let loaded = Project::load(project)?;
    let frames = tracked_frames(&loaded, start, end)?;
    let detection = set.detect(&frames);
    println!("{} frames; discriminator scores:", frames.len());
    for (e, score) in &detection.scores {
        println!("  {:10} {score:.3}", e.name());
    }
    if let Some(best) = detection.best() {
        println!("most likely: {best}");
    }
    Ok(())
}

fn run_map(
    project: &Path,
    from: &str,
    to: Expression,
    output: &Path,
    format: CurveFormat,
    models: &[PathBuf],
    overwrite: bool,
) -> anyhow::Result<()> {
    let set = moodshift::mapping::ModelSet::with_user_models(models)?;
    let mut loaded = Project::load(project)?;
    let from = if from == "auto" {
        let detected = set
            .detect(&tracked_frames(&loaded, None, None)?)
            .best()
            .context("no models")?;
        println!("detected source expression: {detected}");
        detected
    } else {
        from.parse::<Expression>().map_err(anyhow::Error::msg)?
    };
    let route = set.route(from, to).map_err(anyhow::Error::msg)?;
    let out = moodshift::media::OutputFile::create(output, &[project], overwrite)?;
    let perf = loaded
        .performance
        .as_mut()
        .context("the project is not tracked yet")?;
    for f in &mut perf.frames {
        if f.presence != moodshift::fit::Presence::Absent {
            f.weights = route.map(&f.weights);
        }
    }
    let text = moodshift::export::curves::render(&loaded, format).map_err(anyhow::Error::msg)?;
    std::fs::write(out.temp_path(), text)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    let via: Vec<String> = std::iter::once(from.to_string())
        .chain(route.legs.iter().map(|l| l.target().to_string()))
        .collect();
    println!("{}: curves mapped {}", output.display(), via.join(" → "));
    Ok(())
}

pub(crate) fn run_curves(
    project: &Path,
    output: &Path,
    format: CurveFormat,
    transformed_with: Option<&[PathBuf]>,
    overwrite: bool,
) -> anyhow::Result<()> {
    let mut loaded = Project::load(project)?;
    if let Some(models) = transformed_with {
        let set = moodshift::mapping::ModelSet::with_user_models(models)?;
        if loaded.segments.is_empty() {
            bail!(
                "{}: no segments to transform (add one with `moodshift segment add`)",
                project.display()
            );
        }
        let started = std::time::Instant::now();
        if moodshift::transform::ensure_transformed(&mut loaded, &set)? {
            loaded.save(project)?;
            println!(
                "transformed {} segment(s) in {:.2} s (cached in {})",
                loaded.segments.len(),
                started.elapsed().as_secs_f64(),
                project.display()
            );
        }
        let curves = loaded.transformed.clone().expect("just ensured");
        for (n, (segment, source)) in loaded.segments.iter().zip(&curves.sources).enumerate() {
            println!(
                "segment {}: {source} → {} at {:.2}",
                n + 1,
                segment.expression,
                segment.intensity
            );
        }
        loaded =
            moodshift::export::curves::with_transformed_weights(&loaded).expect("just ensured");
    }
    let frames = moodshift::export::curves::save(&loaded, format, output, &[project], overwrite)?;
    println!("{}: {frames} frames of curves", output.display());
    Ok(())
}

pub(crate) fn run_render(
    project: &Path,
    frame: usize,
    output: &Path,
    settings: &moodshift::appearance::clip::AppearanceSettings,
    passes: Option<&Path>,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::appearance::clip::{ProjectRenderer, save_appearance, side_by_side};
    let out = moodshift::media::OutputFile::create(output, &[project], overwrite)?;
    if let Some(p) = passes {
        // Refuse a bad passes path before spending time on the render.
        moodshift::media::OutputFile::create(p, &[project], overwrite)?;
    }
    let mut renderer = ProjectRenderer::open(project, settings)?;
    let r = renderer.render(frame)?;
    side_by_side(&r)
        .save_with_format(out.temp_path(), image::ImageFormat::Png)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    if let Some(exr_out) = passes {
        let path = moodshift::appearance::clip::write_frame_passes(
            &mut renderer,
            frame,
            exr_out,
            &[project],
            overwrite,
        )?;
        println!("{}: colour, depth, normal and uv layers", path.display());
    }
    save_appearance(project, &renderer)?;
    println!(
        "{}: frame {frame}: face PSNR {:.2} dB with the static albedo, {:.2} dB with the dynamic \
         texture ({} face pixels); lighting and albedo from {} frames in {:.0} ms",
        output.display(),
        r.psnr_albedo,
        r.psnr_dynamic,
        r.passes.coverage.iter().filter(|&&c| c >= 1.0).count(),
        renderer.estimated_from.len(),
        renderer.estimate_ms
    );
    Ok(())
}

fn run_landmarks(
    input: &Path,
    output: &Path,
    model: MeshModel,
    face: usize,
    encode: &EncodeArgs,
) -> anyhow::Result<()> {
    // Check the output before spending time on tracking.
    moodshift::media::OutputFile::create(output, &[input], encode.overwrite)?;
    moodshift::media::encode::Container::from_path(output)?;
    let cancel = cancel_flag();
    let bar = progress_bar("tracking");
    let settings = TrackerSettings {
        model,
        face_index: face,
        ..TrackerSettings::default()
    };
    let track = track_video(
        input,
        settings,
        &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
        &cancel,
    );
    bar.finish_and_clear();
    let track = track?;
    let bar = progress_bar("drawing");
    let progress = |p: Progress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
    };
    let result = transcode(
        input,
        output,
        &Overlay {
            frames: &track.frames,
        },
        &TranscodeOptions {
            settings: EncodeSettings {
                crf: encode.crf,
                preset: encode.preset,
                ..EncodeSettings::default()
            },
            overwrite: encode.overwrite,
            cancel: Some(&cancel),
            progress: Some(&progress),
        },
    );
    bar.finish_and_clear();
    result?;
    let total = track.frames.len();
    println!(
        "{}: face found in {} of {} frames ({:.1} %), {} detector start(s)",
        output.display(),
        track.found(),
        total,
        100.0 * track.found() as f64 / total.max(1) as f64,
        track.detections()
    );
    Ok(())
}

fn run_rig(
    table: bool,
    sheet: Option<&Path>,
    framing: moodshift::face::sheet::Framing,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::face::{Template, blendshapes::BlendshapeNet, check, rig};
    let template = Template::bundled();
    let rig = rig::Rig::canonical(&template);
    if let Some(path) = sheet {
        let out = moodshift::media::OutputFile::create(path, &[], overwrite)?;
        let (image, names) = moodshift::face::sheet::contact_sheet(&template, &rig, framing);
        image
            .save_with_format(out.temp_path(), image::ImageFormat::Png)
            .with_context(|| format!("writing {}", path.display()))?;
        out.commit()?;
        println!(
            "{}: {} shapes, 4 per row, each as front 0.5 | front 1 | 3/4 0.5 | 3/4 1: {}",
            path.display(),
            names.len(),
            names.join(", ")
        );
        return Ok(());
    }
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rows = check::response_table(&net, &rig).map_err(anyhow::Error::msg)?;
    println!(
        "| shape | own score 0 → 1 | own rise | largest rise | recognised | monotonic | max move cm |"
    );
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        let curve: Vec<String> = r.own_curve.iter().map(|v| format!("{v:.2}")).collect();
        println!(
            "| {} | {} | {:+.2} | {} {:+.2} | {} | {} | {:.2} |",
            rig::ARKIT[r.shape],
            curve.join(" "),
            r.rise[r.shape],
            rig::ARKIT[r.top()],
            r.rise[r.top()],
            if r.recognised() { "yes" } else { "no" },
            if r.monotonic() { "yes" } else { "no" },
            r.magnitude
        );
    }
    let ok = rows
        .iter()
        .filter(|r| r.recognised() && r.monotonic())
        .count();
    println!(
        "\n{ok} of {} geometric shapes recognised and monotonic",
        rows.len()
    );
    if table {
        let names: Vec<&str> = rig::ARKIT[..51].to_vec();
        println!("\n| shape \\ output | {} |", names.join(" | "));
        println!("|---|{}", "---|".repeat(names.len()));
        for r in &rows {
            let cells: Vec<String> = (0..51).map(|i| format!("{:+.2}", r.rise[i])).collect();
            println!("| {} | {} |", rig::ARKIT[r.shape], cells.join(" | "));
        }
    }
    Ok(())
}

fn run_rig_image(input: &Path, composites: Option<&Path>, overwrite: bool) -> anyhow::Result<()> {
    use moodshift::export::still::{StillFace, round_trip};
    use moodshift::face::blendshapes::BlendshapeNet;
    let out = composites
        .map(|p| moodshift::media::OutputFile::create(p, &[input], overwrite))
        .transpose()?;
    let image = image::open(input)
        .with_context(|| format!("{}: not a readable image", input.display()))?
        .to_rgb8();
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rig = moodshift::face::rig::Rig::canonical(&moodshift::face::Template::bundled());
    let face =
        StillFace::analyse(image, &net, &rig).with_context(|| input.display().to_string())?;
    let rows = round_trip(&face, &rig, &net)?;
    println!("| shape | network before | after (re-tracked) | rise |");
    println!("|---|---|---|---|");
    for r in &rows {
        match r.after {
            Some(a) => println!(
                "| {} | {:.2} | {a:.2} | {:+.2} |",
                r.shape,
                r.before,
                a - r.before
            ),
            None => println!("| {} | {:.2} | face lost | – |", r.shape, r.before),
        }
    }
    if let (Some(out), Some(path)) = (out, composites) {
        let (w, h) = face.image().dimensions();
        let mut sheet = image::RgbImage::new(w * (rows.len() as u32 + 1), h);
        image::imageops::overlay(&mut sheet, face.image(), 0, 0);
        for (i, r) in rows.iter().enumerate() {
            image::imageops::overlay(&mut sheet, &r.image, i64::from(w) * (i as i64 + 1), 0);
        }
        sheet
            .save_with_format(out.temp_path(), image::ImageFormat::Png)
            .with_context(|| format!("writing {}", path.display()))?;
        out.commit()?;
        let names: Vec<&str> = rows.iter().map(|r| r.shape).collect();
        println!("{}: untouched, then {}", path.display(), names.join(", "));
    }
    Ok(())
}

fn run_transcode(
    input: &Path,
    output: &Path,
    settings: EncodeSettings,
    overwrite: bool,
) -> anyhow::Result<()> {
    let cancel = cancel_flag();
    let bar = progress_bar("encoding");
    let progress = frame_progress(&bar);
    let result = transcode(
        input,
        output,
        &PassThrough,
        &TranscodeOptions {
            settings,
            overwrite,
            cancel: Some(&cancel),
            progress: Some(&progress),
        },
    );
    bar.finish_and_clear();
    let report = result?;
    println!(
        "{}: {} frames, {} audio packets copied, {:.1} s ({:.1} fps)",
        output.display(),
        report.frames,
        report.audio_packets,
        report.seconds,
        report.fps()
    );
    Ok(())
}

fn print_info(info: &MediaInfo, frames: bool) {
    let v = &info.video;
    println!("file:       {}", info.path.display());
    println!("container:  {}", info.container);
    if let Some(d) = info.duration {
        println!("duration:   {d:.3} s");
    }
    println!(
        "video:      stream {} {} {}x{} {} sar {} rotation {}°",
        v.stream_index,
        v.codec,
        v.width,
        v.height,
        v.pixel_format,
        v.sample_aspect_ratio,
        v.rotation
    );
    println!(
        "            {:?} {:?}{}  time base {}  avg rate {} ({:.3} fps){}",
        v.color.matrix,
        v.color.range,
        if v.color_tagged { "" } else { " (guessed)" },
        v.time_base,
        v.avg_frame_rate,
        v.avg_frame_rate.as_f64(),
        if v.frames.is_variable_rate() {
            "  variable frame rate"
        } else {
            ""
        }
    );
    println!(
        "frames:     {} ({:.3} s of video, {} keyframes)",
        info.frame_count(),
        info.video_duration(),
        v.frames.keyframe.iter().filter(|&&k| k).count()
    );
    for a in &info.audio {
        println!(
            "audio:      stream {} {} {} Hz {} ch, {} packets, {:.3} s",
            a.stream_index, a.codec, a.sample_rate, a.channels, a.packets, a.duration
        );
    }
    if info.audio.is_empty() {
        println!("audio:      none");
    }
    if info.other_streams > 0 {
        println!(
            "other:      {} stream(s) (not copied on export)",
            info.other_streams
        );
    }
    if frames {
        println!("frame  pts  time_s  duration  key");
        for i in 0..v.frames.len() {
            println!(
                "{i} {} {:.6} {} {}",
                v.frames.pts[i],
                v.time_base.seconds(v.frames.pts[i]),
                v.frames.duration[i],
                u8::from(v.frames.keyframe[i])
            );
        }
    }
}
