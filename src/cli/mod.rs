//! The `moodshift` command line: the commands' arguments, one module per command, and the one
//! place ([`errors`]) that turns the library's errors into the user's message and exit code.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use moodshift::bench::{self, BenchOptions};
use moodshift::export::curves::CurveFormat;
use moodshift::export::video::AppearanceKind;
use moodshift::mapping::Expression;
use moodshift::media::{EncodeSettings, Preset, probe};
use moodshift::track::MeshModel;

mod check;
mod errors;
mod export;
mod landmarks;
mod mapping;
mod media;
mod progress;
mod project;
mod render;
mod rig;
mod segment;
mod train;

use export::{run_demo, run_export, run_preview, run_transform_video};
use landmarks::run_landmarks;
use mapping::{run_curves, run_detect, run_map};
use media::{print_info, run_transcode};
use project::{run_new, run_track_with};
use render::run_render;
use rig::{run_rig, run_rig_image};
use train::{TrainSource, run_train};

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
        action: segment::SegmentAction,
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

/// Parses the command line, runs the command and reports its outcome.
pub fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("MOODSHIFT_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    errors::exit_code(run(cli.command))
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
        } => check::run_check(&output, &against, project.as_deref(), json),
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
        Command::Segment { action } => segment::run(action),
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
