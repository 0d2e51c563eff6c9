//! `moodshift check OUT --against IN`: what MediaPipe's blendshape network sees change in an
//! edited video, per segment beside what the edit asked for.

use std::path::{Path, PathBuf};

use anyhow::Context;

use moodshift::export::readback::{SpanCheck, VideoReading, check, report};
use moodshift::face::blendshapes::BlendshapeNet;
use moodshift::project::Project;

use super::progress::{cancel_flag, progress_bar};

/// Reads both videos and compares them; `project` (default: OUT's or IN's `.ron` beside it when
/// one exists) gives the segments and what they asked for.
pub(super) fn run_check(
    output: &Path,
    input: &Path,
    project: Option<&Path>,
    json: bool,
) -> anyhow::Result<()> {
    let project = match project {
        Some(p) => Some(Project::load(p)?),
        None => beside(output)
            .or_else(|| beside(input))
            .map(|p| Project::load(&p))
            .transpose()?,
    };
    let checks = read_and_check(output, input, project.as_ref())?;
    if json {
        println!("{}", serde_json::to_string_pretty(&checks)?);
    } else {
        print!("{}", report(&checks));
    }
    Ok(())
}

/// Tracks and reads `input` and `output`, and compares them over `project`'s segments.
pub(super) fn read_and_check(
    output: &Path,
    input: &Path,
    project: Option<&Project>,
) -> anyhow::Result<Vec<SpanCheck>> {
    // Both videos must open before either is tracked.
    for path in [input, output] {
        moodshift::media::probe(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let net = BlendshapeNet::load()
        .map_err(anyhow::Error::msg)
        .context("the blendshape network could not be loaded")?;
    let cancel = cancel_flag();
    let mut readings = Vec::new();
    for (what, path) in [("input", input), ("output", output)] {
        let bar = progress_bar(&format!("reading the {what}"));
        let progress = |done: usize, total: usize| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        };
        readings.push(VideoReading::of(path, &net, &progress, &cancel)?);
        bar.finish_and_clear();
    }
    Ok(check(&readings[0], &readings[1], project))
}

/// The project kept beside a video (same name, `.ron`), when there is one.
fn beside(video: &Path) -> Option<PathBuf> {
    let p = video.with_extension("ron");
    p.is_file().then_some(p)
}
