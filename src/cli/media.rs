//! `probe` and `transcode`: the media layer on its own.

use std::path::Path;

use moodshift::media::pipeline::TranscodeOptions;
use moodshift::media::{EncodeSettings, MediaInfo, PassThrough, transcode};

use super::progress::{cancel_flag, frame_progress, progress_bar};

pub(super) fn run_transcode(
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

pub(super) fn print_info(info: &MediaInfo, frames: bool) {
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
