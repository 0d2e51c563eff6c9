//! `moodshift segment add|list|remove|set`: edit a project's timeline.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use moodshift::export::curves::timecode;
use moodshift::mapping::Expression;
use moodshift::project::{Project, Segment, timeline_problems};
use moodshift::transform::timeline::{parse_duration, parse_time};

/// What to do to the timeline.
#[derive(Subcommand)]
pub enum SegmentAction {
    /// Add a segment.
    Add {
        /// The project file.
        project: PathBuf,
        /// First frame: frames (120), seconds (1.5s) or timecode (00:00:01:12).
        #[arg(long)]
        start: String,
        /// One past the last frame, in the same forms.
        #[arg(long)]
        end: String,
        /// Target expression.
        #[arg(long)]
        to: Expression,
        #[command(flatten)]
        shape: Shape,
    },
    /// List the segments.
    List {
        /// The project file.
        project: PathBuf,
    },
    /// Remove segment N (numbered from 1, as `list` shows).
    Remove {
        /// The project file.
        project: PathBuf,
        /// The segment's number.
        number: usize,
    },
    /// Change segment N.
    Set {
        /// The project file.
        project: PathBuf,
        /// The segment's number.
        number: usize,
        /// New first frame.
        #[arg(long)]
        start: Option<String>,
        /// New end (one past the last frame).
        #[arg(long)]
        end: Option<String>,
        /// New target expression.
        #[arg(long)]
        to: Option<Expression>,
        #[command(flatten)]
        shape: Shape,
    },
}

/// Intensity, easing and source of a segment (unset: kept, or the defaults for `add`).
#[derive(Args)]
pub struct Shape {
    /// Strength in [0, 1] (add: 1).
    #[arg(long, allow_negative_numbers = true)]
    intensity: Option<f32>,
    /// Fade-in length: frames or seconds (0.5s) (add: 0).
    #[arg(long)]
    ease_in: Option<String>,
    /// Fade-out length (add: 0).
    #[arg(long)]
    ease_out: Option<String>,
    /// The expression the segment shows now, or `auto` to detect it (add: auto).
    #[arg(long)]
    from: Option<String>,
}

fn fps(project: &Project) -> f64 {
    let (n, d) = project.video.frame_rate;
    if n > 0 && d > 0 {
        f64::from(n) / f64::from(d)
    } else {
        25.0
    }
}

fn apply(shape: &Shape, segment: &mut Segment, fps: f64) -> anyhow::Result<()> {
    if let Some(i) = shape.intensity {
        segment.intensity = i;
    }
    if let Some(e) = &shape.ease_in {
        segment.ease_in = parse_duration(e, fps).map_err(anyhow::Error::msg)?;
    }
    if let Some(e) = &shape.ease_out {
        segment.ease_out = parse_duration(e, fps).map_err(anyhow::Error::msg)?;
    }
    if let Some(from) = &shape.from {
        segment.source = if from == "auto" {
            None
        } else {
            Some(
                from.parse::<Expression>()
                    .map_err(anyhow::Error::msg)?
                    .name()
                    .to_string(),
            )
        };
    }
    Ok(())
}

fn describe(project: &Project, n: usize, s: &Segment) -> String {
    let fps = fps(project);
    let time = |f: usize| {
        let t = project
            .video
            .frame_times
            .get(f)
            .copied()
            .unwrap_or(f as f64 / fps);
        timecode(t, fps)
    };
    format!(
        "{n:>3}  frames {}–{} ({} – {})  → {} at {:.2}, ease {} / {} frames, source {}",
        s.start,
        s.end,
        time(s.start),
        time(s.end),
        s.expression,
        s.intensity,
        s.ease_in,
        s.ease_out,
        s.source.as_deref().unwrap_or("auto")
    )
}

/// Checks the edited timeline and saves the project (atomically), dropping a cached
/// transformation made for the old one. A timeline that had `before` problems when loaded
/// (a hand-edited file) may be saved with fewer, one mend at a time; the rest are printed.
fn save(project: &mut Project, path: &Path, before: usize) -> anyhow::Result<()> {
    let problems = timeline_problems(&project.segments, project.video.frames);
    if !problems.is_empty() && problems.len() >= before {
        bail!("{}", problems.join("; "));
    }
    project.transformed = None;
    project.save(path)?;
    if !problems.is_empty() {
        eprintln!(
            "warning: {} problem{} left in the timeline: {}",
            problems.len(),
            if problems.len() == 1 { "" } else { "s" },
            problems.join("; ")
        );
    }
    Ok(())
}

/// The project at `path` with its timeline as stored, and how many problems it has.
fn load_to_mend(path: &Path) -> anyhow::Result<(Project, usize)> {
    let project = Project::load_to_mend(path)?;
    let before = timeline_problems(&project.segments, project.video.frames).len();
    Ok((project, before))
}

fn index(project: &Project, number: usize) -> anyhow::Result<usize> {
    if number == 0 || number > project.segments.len() {
        bail!(
            "there is no segment {number}: the project has {} (see `moodshift segment list`)",
            project.segments.len()
        );
    }
    Ok(number - 1)
}

/// Runs one segment command.
pub(super) fn run(action: SegmentAction) -> anyhow::Result<()> {
    match action {
        SegmentAction::Add {
            project: path,
            start,
            end,
            to,
            shape,
        } => {
            let mut project = Project::load(&path)?;
            let fps = fps(&project);
            let times = project.video.frame_times.clone();
            let mut segment = Segment {
                start: parse_time(&start, &times, fps).map_err(anyhow::Error::msg)?,
                end: parse_time(&end, &times, fps).map_err(anyhow::Error::msg)?,
                expression: to.name().to_string(),
                intensity: 1.0,
                ease_in: 0,
                ease_out: 0,
                source: None,
            };
            apply(&shape, &mut segment, fps)?;
            project.segments.push(segment.clone());
            project.segments.sort_by_key(|s| (s.start, s.end));
            save(&mut project, &path, 0).context("segment not added")?;
            let n = project
                .segments
                .iter()
                .position(|s| *s == segment)
                .unwrap_or(0);
            println!("added {}", describe(&project, n + 1, &segment));
        }
        SegmentAction::List { project: path } => {
            let project = Project::load(&path)?;
            if project.segments.is_empty() {
                println!("{}: no segments", path.display());
            }
            for (n, s) in project.segments.iter().enumerate() {
                println!("{}", describe(&project, n + 1, s));
            }
        }
        SegmentAction::Remove {
            project: path,
            number,
        } => {
            let (mut project, before) = load_to_mend(&path)?;
            let i = index(&project, number)?;
            let removed = project.segments.remove(i);
            save(&mut project, &path, before).context("segment not removed")?;
            println!("removed {}", describe(&project, number, &removed));
        }
        SegmentAction::Set {
            project: path,
            number,
            start,
            end,
            to,
            shape,
        } => {
            let (mut project, before) = load_to_mend(&path)?;
            let i = index(&project, number)?;
            let fps = fps(&project);
            let times = project.video.frame_times.clone();
            let segment = &mut project.segments[i];
            if let Some(t) = start {
                segment.start = parse_time(&t, &times, fps).map_err(anyhow::Error::msg)?;
            }
            if let Some(t) = end {
                segment.end = parse_time(&t, &times, fps).map_err(anyhow::Error::msg)?;
            }
            if let Some(e) = to {
                segment.expression = e.name().to_string();
            }
            apply(&shape, segment, fps)?;
            let changed = segment.clone();
            save(&mut project, &path, before).context("segment not changed")?;
            println!("set {}", describe(&project, number, &changed));
        }
    }
    Ok(())
}
