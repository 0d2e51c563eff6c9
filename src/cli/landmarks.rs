//! `landmarks`: the tracked mesh drawn over a video.

use std::path::Path;

use moodshift::media::pipeline::TranscodeOptions;
use moodshift::media::{EncodeSettings, Progress, transcode};
use moodshift::track::overlay::Overlay;
use moodshift::track::{MeshModel, TrackerSettings, track_video};

use super::EncodeArgs;
use super::progress::{cancel_flag, count_progress, progress_bar};

pub(super) fn run_landmarks(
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
    let track = track_video(input, settings, &count_progress(&bar), &cancel);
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
