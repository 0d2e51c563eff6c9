//! The streaming export pipeline: a decoder thread, per-frame processing on the rayon pool and an
//! encoder thread, joined by bounded queues so memory stays flat whatever the video's length.
//!
//! ```text
//! demux+decode ──frames (bounded)──▶ RGB + processor (rayon, chunks) ──(bounded)──▶ encode+mux
//!      └──────────────── audio packets, copied untouched ─────────────────────────────▲
//! ```

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use rayon::prelude::*;

use super::color::Rect;
use super::decode::{Decoder, Threads, VideoFrame, WorkingFormat, YuvFrame};
use super::encode::{Container, EncodeSettings, Muxer};
use super::output::OutputFile;
use super::{MediaError, probe};

/// What a processor did to a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edit {
    /// Nothing changed: the decoded samples go to the encoder as they are (bit-exact).
    Unchanged,
    /// Only pixels inside this rectangle changed; the rest keeps its decoded samples.
    Region(Rect),
    /// The whole picture changed.
    Full,
}

/// Per-frame work of an export. Frames are processed in parallel, in any order, so a processor
/// keeps no state between frames (per-clip state is prepared before the export starts).
pub trait FrameProcessor: Sync {
    /// Whether frame `index` needs its pixels; frames that do not are passed on without being
    /// converted to RGB (e.g. frames outside every edited segment).
    fn wants_frame(&self, _index: usize) -> bool {
        true
    }

    /// Edits `frame.image` in place and says which pixels changed.
    fn process(&self, frame: &mut VideoFrame) -> anyhow::Result<Edit>;
}

/// The identity processor: every frame is decoded to RGB and handed on unchanged.
#[derive(Clone, Copy, Debug, Default)]
pub struct PassThrough;

impl FrameProcessor for PassThrough {
    fn process(&self, _frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        Ok(Edit::Unchanged)
    }
}

/// Export progress.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Frames written so far.
    pub done: usize,
    /// Frames in the video.
    pub total: usize,
}

/// Options of one transcode run.
#[derive(Default)]
pub struct TranscodeOptions<'a> {
    /// Encoder settings.
    pub settings: EncodeSettings,
    /// Replace an existing output file.
    pub overwrite: bool,
    /// Set to true (e.g. by Ctrl-C) to stop; the run then returns [`MediaError::Cancelled`].
    pub cancel: Option<&'a AtomicBool>,
    /// Called from the encoder thread after each frame is written.
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
}

/// What a finished transcode did.
#[derive(Clone, Debug)]
pub struct TranscodeReport {
    /// Video frames written.
    pub frames: usize,
    /// Audio packets copied.
    pub audio_packets: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
}

impl TranscodeReport {
    /// Frames per second of wall-clock time.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

/// Frames queued between stages (per queue).
const QUEUE_DEPTH: usize = 4;

/// Decodes `input`, runs `processor` on every frame and encodes the result to `output` (H.264,
/// container from the extension) with every audio stream copied and every frame's timestamp
/// kept. The output appears under its name only when complete.
pub fn transcode(
    input: &Path,
    output: &Path,
    processor: &dyn FrameProcessor,
    options: &TranscodeOptions<'_>,
) -> Result<TranscodeReport, MediaError> {
    let start = Instant::now();
    let container = Container::from_path(output)?;
    let out = OutputFile::create(output, &[input], options.overwrite)?;
    let info = probe(input)?;
    let working = WorkingFormat::for_stream(&info);
    let total = info.frame_count();
    let muxer = Muxer::create(
        out.temp_path(),
        container,
        &info,
        working,
        &options.settings,
    )?;
    let never = AtomicBool::new(false);
    let cancel = options.cancel.unwrap_or(&never);
    let chunk = (2 * rayon::current_num_threads()).clamp(2, 16);

    let (frame_tx, frame_rx) = mpsc::sync_channel::<YuvFrame>(QUEUE_DEPTH.max(chunk));
    let (audio_tx, audio_rx) = mpsc::channel::<(usize, ffmpeg_next::Packet)>();
    let (enc_tx, enc_rx) = mpsc::sync_channel::<YuvFrame>(QUEUE_DEPTH.max(chunk));

    let (decoded, processed, written) = std::thread::scope(|s| {
        let info = &info;
        let decode = s.spawn(move || -> Result<usize, MediaError> {
            let mut decoder = Decoder::open(info, Threads::Auto)?;
            let mut count = 0;
            let mut forward = |stream: usize, packet| {
                // The encoder thread may have stopped on an error; its result tells why.
                let _ = audio_tx.send((stream, packet));
            };
            while let Some(frame) = decoder.next_frame(&mut forward)? {
                if cancel.load(Ordering::Relaxed) {
                    return Err(MediaError::Cancelled);
                }
                if frame_tx.send(frame).is_err() {
                    break;
                }
                count += 1;
            }
            Ok(count)
        });

        let progress = options.progress;
        let encode = s.spawn(move || -> Result<(usize, usize), MediaError> {
            let mut muxer = muxer;
            for (done, frame) in (1..).zip(enc_rx) {
                while let Ok((stream, packet)) = audio_rx.try_recv() {
                    muxer.write_copied(stream, packet)?;
                }
                muxer.write_frame(frame.frame, frame.pts)?;
                if let Some(report) = progress {
                    report(Progress { done, total });
                }
            }
            // The decoder thread has ended (it closed the frame queue): take the audio tail.
            for (stream, packet) in audio_rx {
                muxer.write_copied(stream, packet)?;
            }
            if cancel.load(Ordering::Relaxed) {
                return Err(MediaError::Cancelled);
            }
            muxer.finish()
        });

        let processed = process_frames(frame_rx, enc_tx, processor, info, working, chunk, cancel);
        (decode.join(), processed, encode.join())
    });

    // Report the root cause: a decode or processing error explains a closed queue downstream.
    let decoded = decoded.map_err(|_| internal("the decoder thread panicked"))?;
    let written = written.map_err(|_| internal("the encoder thread panicked"))?;
    let decoded = decoded?;
    let processed = processed?;
    let (video_packets, audio_packets) = written?;
    if decoded != processed || processed != video_packets {
        return Err(internal(&format!(
            "frame count mismatch: decoded {decoded}, processed {processed}, written {video_packets}"
        )));
    }
    out.commit()?;
    Ok(TranscodeReport {
        frames: video_packets,
        audio_packets,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn internal(what: &str) -> MediaError {
    MediaError::Invalid {
        path: "<pipeline>".into(),
        reason: what.into(),
    }
}

/// Takes frames in chunks, processes each chunk in parallel and passes them on in order.
fn process_frames(
    frames: mpsc::Receiver<YuvFrame>,
    encoder: mpsc::SyncSender<YuvFrame>,
    processor: &dyn FrameProcessor,
    info: &super::MediaInfo,
    working: WorkingFormat,
    chunk: usize,
    cancel: &AtomicBool,
) -> Result<usize, MediaError> {
    let index = &info.video.frames;
    let mut next_index = 0usize;
    let mut batch: Vec<(usize, YuvFrame)> = Vec::with_capacity(chunk);
    let mut count = 0;
    loop {
        batch.clear();
        for frame in frames.iter() {
            // Decoded frames arrive in presentation order; the index maps pts to frame numbers.
            let n = index.position(frame.pts).unwrap_or(next_index);
            next_index = n + 1;
            batch.push((n, frame));
            if batch.len() == chunk {
                break;
            }
        }
        if batch.is_empty() {
            return Ok(count);
        }
        if cancel.load(Ordering::Relaxed) {
            return Err(MediaError::Cancelled);
        }
        batch
            .par_iter_mut()
            .try_for_each(|(n, frame)| process_one(*n, frame, processor, info, working))?;
        for (_, frame) in batch.drain(..) {
            if encoder.send(frame).is_err() {
                // The encoder stopped; its own error is reported by the caller.
                return Ok(count);
            }
            count += 1;
        }
    }
}

fn process_one(
    n: usize,
    frame: &mut YuvFrame,
    processor: &dyn FrameProcessor,
    info: &super::MediaInfo,
    working: WorkingFormat,
) -> Result<(), MediaError> {
    if !processor.wants_frame(n) {
        return Ok(());
    }
    let mut video = VideoFrame {
        index: n,
        pts: frame.pts,
        time: info.video.time_base.seconds(frame.pts),
        image: frame.to_rgb(working),
    };
    let edit = processor
        .process(&mut video)
        .map_err(|source| MediaError::Processing { frame: n, source })?;
    let (w, h) = (video.image.width() as usize, video.image.height() as usize);
    match edit {
        Edit::Unchanged => {}
        Edit::Region(rect) => frame.write_rgb(&video.image, rect, working),
        Edit::Full => frame.write_rgb(&video.image, Rect::full(w, h), working),
    }
    Ok(())
}
