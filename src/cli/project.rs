//! `new` and `track`: a project for a video, and its tracking.

use std::path::Path;

use moodshift::media::MediaError;
use moodshift::project::{Project, ProjectError};
use moodshift::track::{MeshModel, TrackError, TrackerSettings};

use super::progress::{cancel_flag, count_progress, progress_bar};

pub(super) fn run_new(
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

pub(super) fn run_track(project: &Path) -> anyhow::Result<()> {
    run_track_with(project, None)
}

pub(super) fn run_track_with(project: &Path, identity_from: Option<&Path>) -> anyhow::Result<()> {
    let cancel = cancel_flag();
    let bar = progress_bar("tracking");
    let result = moodshift::project::track_project_with_identity(
        project,
        identity_from,
        &count_progress(&bar),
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
    if let Some(line) = report.damaged_summary() {
        println!("warning: {line}");
    }
    Ok(())
}
