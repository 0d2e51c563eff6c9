//! Stream facts and the per-frame timestamp index of a media file.

use std::path::{Path, PathBuf};

use ffmpeg::{codec, format, media};
use ffmpeg_next as ffmpeg;

use super::color::{Chroma, ColorSpec, Matrix, Range};
use super::{MediaError, Rational, ffmpeg_error, open_input};

/// Everything moodshift needs to know about an input file before decoding it.
#[derive(Clone, Debug, PartialEq)]
pub struct MediaInfo {
    /// The probed file.
    pub path: PathBuf,
    /// Container format name(s), as FFmpeg reports them (e.g. `mov,mp4,m4a,3gp,3g2,mj2`).
    pub container: String,
    /// Container duration in seconds, when the container states one.
    pub duration: Option<f64>,
    /// The video stream moodshift works on (FFmpeg's "best" video stream).
    pub video: VideoInfo,
    /// Every audio stream, in file order.
    pub audio: Vec<AudioInfo>,
    /// Streams that are neither the chosen video stream nor audio (subtitles, data, cover art).
    pub other_streams: usize,
}

/// Facts about the video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// Stream index in the container.
    pub stream_index: usize,
    /// Codec name (e.g. `h264`).
    pub codec: String,
    /// Coded width in pixels.
    pub width: u32,
    /// Coded height in pixels.
    pub height: u32,
    /// Pixel format name (e.g. `yuv420p`).
    pub pixel_format: String,
    /// Sample (pixel) aspect ratio; 0/1 when unknown.
    pub sample_aspect_ratio: Rational,
    /// Display rotation from the stream's display matrix, in degrees counter-clockwise
    /// (FFmpeg's convention; 90 means the player turns the picture a quarter left).
    pub rotation: f64,
    /// Time base of the timestamps below.
    pub time_base: Rational,
    /// Average frame rate the container states.
    pub avg_frame_rate: Rational,
    /// YUV matrix and range used to convert to RGB.
    pub color: ColorSpec,
    /// Whether the range/matrix were stated in the stream (false: guessed from the size).
    pub color_tagged: bool,
    /// Presentation timestamps and durations of every frame.
    pub frames: FrameIndex,
}

/// Presentation-ordered timestamps of every video frame, in the stream's time base.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FrameIndex {
    /// Presentation timestamp of frame `i`, strictly increasing.
    pub pts: Vec<i64>,
    /// Display duration of frame `i` (time to the next frame; the last from its packet).
    pub duration: Vec<i64>,
    /// Whether frame `i` is a keyframe (a decoder can start there).
    pub keyframe: Vec<bool>,
}

impl FrameIndex {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// True when the stream has no frame.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// The index of the frame with presentation timestamp `pts`.
    pub fn position(&self, pts: i64) -> Option<usize> {
        self.pts.binary_search(&pts).ok()
    }

    /// The frame shown at time `pts` (the last frame starting at or before it).
    pub fn frame_at(&self, pts: i64) -> Option<usize> {
        match self.pts.binary_search(&pts) {
            Ok(i) => Some(i),
            Err(0) => None,
            Err(i) => Some(i - 1),
        }
    }

    /// The last keyframe at or before frame `n`.
    pub fn keyframe_before(&self, n: usize) -> usize {
        (0..=n.min(self.len().saturating_sub(1)))
            .rev()
            .find(|&i| self.keyframe[i])
            .unwrap_or(0)
    }

    /// True when frame durations differ by more than one tick (variable frame rate).
    pub fn is_variable_rate(&self) -> bool {
        let body = &self.duration[..self.duration.len().saturating_sub(1)];
        match (body.iter().min(), body.iter().max()) {
            (Some(lo), Some(hi)) => hi - lo > 1,
            _ => false,
        }
    }
}

/// Facts about one audio stream.
#[derive(Clone, Debug, PartialEq)]
pub struct AudioInfo {
    /// Stream index in the container.
    pub stream_index: usize,
    /// Codec name (e.g. `aac`).
    pub codec: String,
    /// Sample rate in Hz.
    pub sample_rate: u32,
    /// Channel count.
    pub channels: u16,
    /// Time base of the packets.
    pub time_base: Rational,
    /// Number of packets in the stream.
    pub packets: usize,
    /// Stream duration in seconds, from the packets.
    pub duration: f64,
}

impl MediaInfo {
    /// Number of video frames.
    pub fn frame_count(&self) -> usize {
        self.video.frames.len()
    }

    /// Video duration in seconds: from the first frame's start to the last frame's end.
    pub fn video_duration(&self) -> f64 {
        let f = &self.video.frames;
        match (f.pts.first(), f.pts.last(), f.duration.last()) {
            (Some(&a), Some(&b), Some(&d)) => self.video.time_base.seconds(b + d - a),
            _ => 0.0,
        }
    }

    /// Presentation time of frame `n` in seconds (relative to the stream's zero).
    pub fn frame_time(&self, n: usize) -> Option<f64> {
        self.video
            .frames
            .pts
            .get(n)
            .map(|&p| self.video.time_base.seconds(p))
    }
}

/// Reads the stream facts and builds the frame index by demuxing the whole file
/// (packets only, no decoding: a 2-minute 720p clip takes milliseconds).
pub fn probe(path: &Path) -> Result<MediaInfo, MediaError> {
    let mut input = open_input(path)?;
    let video_stream = input
        .streams()
        .best(media::Type::Video)
        .ok_or_else(|| MediaError::NoVideo(path.to_path_buf()))?;
    let v_index = video_stream.index();
    let v_tb = Rational::from(video_stream.time_base());
    let declared_frames = video_stream.frames();
    let avg_frame_rate = Rational::from(video_stream.avg_frame_rate());
    let rotation = display_rotation(&video_stream);
    let params = video_stream.parameters();
    let ctx = codec::Context::from_parameters(params).map_err(|e| ffmpeg_error(path, e))?;
    let codec_name = ctx.id().name().to_string();
    let dec = ctx.decoder().video().map_err(|e| ffmpeg_error(path, e))?;
    let (width, height) = (dec.width(), dec.height());
    if width == 0 || height == 0 {
        return Err(MediaError::Invalid {
            path: path.to_path_buf(),
            reason: "the video stream has no picture size".into(),
        });
    }
    let pixel_format = dec.format();
    let (color, color_tagged) = color_spec(
        dec.color_space(),
        dec.color_range(),
        pixel_format,
        width,
        height,
    );
    let sar = Rational::from(dec.aspect_ratio());

    let mut audio: Vec<AudioInfo> = Vec::new();
    let mut other_streams = 0;
    for stream in input.streams() {
        if stream.index() == v_index {
            continue;
        }
        let p = stream.parameters();
        if p.medium() == media::Type::Audio {
            let (sample_rate, channels) = audio_format(&p);
            audio.push(AudioInfo {
                stream_index: stream.index(),
                codec: p.id().name().to_string(),
                sample_rate,
                channels,
                time_base: Rational::from(stream.time_base()),
                packets: 0,
                duration: 0.0,
            });
        } else {
            other_streams += 1;
        }
    }
    let container = input.format().name().to_string();
    let duration = (input.duration() > 0).then(|| input.duration() as f64 / 1e6);

    // Demux every packet: the video packets give the frame index, the audio ones the counts.
    let mut entries: Vec<(i64, i64, bool)> = Vec::new();
    let mut audio_span: Vec<(i64, i64)> = vec![(i64::MAX, i64::MIN); audio.len()];
    loop {
        // A fresh packet each time: `read` does not release the payload a packet already holds.
        let mut packet = ffmpeg::Packet::empty();
        match packet.read(&mut input) {
            Ok(()) => {}
            Err(ffmpeg::Error::Eof) => break,
            Err(e) => {
                return Err(MediaError::Invalid {
                    path: path.to_path_buf(),
                    reason: format!(
                        "reading stopped after {} video frames: {e} (the file is truncated or corrupt)",
                        entries.len()
                    ),
                });
            }
        }
        let si = packet.stream();
        if si == v_index {
            if is_discarded(&packet) {
                continue;
            }
            let Some(ts) = packet.pts().or(packet.dts()) else {
                return Err(MediaError::Invalid {
                    path: path.to_path_buf(),
                    reason: "a video packet has no timestamp (raw elementary streams are not supported; remux into MP4/MKV first)".into(),
                });
            };
            entries.push((ts, packet.duration(), packet.is_key()));
        } else if let Some(a) = audio.iter().position(|a| a.stream_index == si) {
            audio[a].packets += 1;
            if let Some(ts) = packet.pts().or(packet.dts()) {
                let span = &mut audio_span[a];
                span.0 = span.0.min(ts);
                span.1 = span.1.max(ts + packet.duration());
            }
        }
    }
    for (a, span) in audio.iter_mut().zip(&audio_span) {
        if span.1 > span.0 {
            a.duration = a.time_base.seconds(span.1 - span.0);
        }
    }
    if entries.is_empty() {
        return Err(MediaError::Invalid {
            path: path.to_path_buf(),
            reason: "the video stream holds no frame".into(),
        });
    }
    if declared_frames > 0 && (entries.len() as i64) < declared_frames {
        return Err(MediaError::Invalid {
            path: path.to_path_buf(),
            reason: format!(
                "the container lists {declared_frames} video frames but only {} can be read (the file is truncated)",
                entries.len()
            ),
        });
    }
    let frames =
        build_index(entries, v_tb, avg_frame_rate).map_err(|reason| MediaError::Invalid {
            path: path.to_path_buf(),
            reason,
        })?;
    Ok(MediaInfo {
        path: path.to_path_buf(),
        container,
        duration,
        video: VideoInfo {
            stream_index: v_index,
            codec: codec_name,
            width,
            height,
            pixel_format: pixel_format
                .descriptor()
                .map(|d| d.name().to_string())
                .unwrap_or_else(|| "unknown".into()),
            sample_aspect_ratio: sar,
            rotation,
            time_base: v_tb,
            avg_frame_rate,
            color,
            color_tagged,
            frames,
        },
        audio,
        other_streams,
    })
}

/// Sorts packet entries into presentation order and derives each frame's duration.
fn build_index(
    mut entries: Vec<(i64, i64, bool)>,
    tb: Rational,
    avg_frame_rate: Rational,
) -> Result<FrameIndex, String> {
    entries.sort_by_key(|e| e.0);
    if let Some(w) = entries.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(format!(
            "two video frames share the timestamp {} (broken timestamps)",
            w[0].0
        ));
    }
    let nominal = if avg_frame_rate.num > 0 && tb.num > 0 {
        // One frame at the average rate, in ticks.
        ((tb.den as i64 * avg_frame_rate.den as i64) as f64
            / (tb.num as i64 * avg_frame_rate.num as i64) as f64)
            .round()
            .max(1.0) as i64
    } else {
        1
    };
    let n = entries.len();
    let mut index = FrameIndex {
        pts: Vec::with_capacity(n),
        duration: Vec::with_capacity(n),
        keyframe: Vec::with_capacity(n),
    };
    for i in 0..n {
        let (pts, pkt_dur, key) = entries[i];
        let dur = if i + 1 < n {
            entries[i + 1].0 - pts
        } else if pkt_dur > 0 {
            pkt_dur
        } else {
            nominal
        };
        index.pts.push(pts);
        index.duration.push(dur);
        index.keyframe.push(key);
    }
    if !index.keyframe[0] {
        // Streams cut mid-GOP: decoding still starts at the first packet.
        index.keyframe[0] = true;
    }
    Ok(index)
}

fn is_discarded(packet: &ffmpeg::Packet) -> bool {
    use ffmpeg::packet::Ref;
    // AV_PKT_FLAG_DISCARD marks packets that only prime the decoder (edit lists).
    unsafe { ((*packet.as_ptr()).flags & ffmpeg::ffi::AV_PKT_FLAG_DISCARD) != 0 }
}

fn audio_format(p: &codec::Parameters) -> (u32, u16) {
    // SAFETY: reading plain fields of a valid AVCodecParameters.
    unsafe {
        let raw = p.as_ptr();
        (
            (*raw).sample_rate.max(0) as u32,
            (*raw).ch_layout.nb_channels.max(0) as u16,
        )
    }
}

/// Rotation from the display-matrix side data, in degrees (counter-clockwise), 0 when absent.
pub(crate) fn display_rotation(stream: &format::stream::Stream) -> f64 {
    for sd in stream.side_data() {
        if sd.kind() == codec::packet::side_data::Type::DisplayMatrix && sd.data().len() >= 36 {
            // SAFETY: the side data holds nine i32 values (checked length).
            let r =
                unsafe { ffmpeg::ffi::av_display_rotation_get(sd.data().as_ptr() as *const i32) };
            if r.is_finite() {
                let r = if r.abs() < 1e-9 { 0.0 } else { r };
                return r;
            }
        }
    }
    0.0
}

/// The colour interpretation of a stream: its tags, else the usual guess from the frame size.
fn color_spec(
    space: ffmpeg::color::Space,
    range: ffmpeg::color::Range,
    pixel: ffmpeg::format::Pixel,
    width: u32,
    height: u32,
) -> (ColorSpec, bool) {
    use ffmpeg::color::Space;
    use ffmpeg::format::Pixel;
    let jpeg_format = matches!(pixel, Pixel::YUVJ420P | Pixel::YUVJ422P | Pixel::YUVJ444P);
    let range_tagged = range != ffmpeg::color::Range::Unspecified;
    let full = range == ffmpeg::color::Range::JPEG || (!range_tagged && jpeg_format);
    let (matrix, matrix_tagged) = match space {
        Space::BT709 => (Matrix::Bt709, true),
        Space::BT470BG | Space::SMPTE170M | Space::FCC => (Matrix::Bt601, true),
        _ if width >= 1280 || height > 576 => (Matrix::Bt709, false),
        _ => (Matrix::Bt601, false),
    };
    (
        ColorSpec {
            matrix,
            range: if full { Range::Full } else { Range::Limited },
        },
        matrix_tagged && (range_tagged || jpeg_format),
    )
}

/// Chroma layout of an 8-bit planar pixel format the fast paths handle.
pub(crate) fn planar_chroma(pixel: ffmpeg::format::Pixel) -> Option<Chroma> {
    use ffmpeg::format::Pixel;
    match pixel {
        Pixel::YUV420P | Pixel::YUVJ420P => Some(Chroma::Yuv420),
        Pixel::YUV422P | Pixel::YUVJ422P => Some(Chroma::Yuv422),
        Pixel::YUV444P | Pixel::YUVJ444P => Some(Chroma::Yuv444),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_orders_by_pts_and_derives_durations() {
        // Decode order I P B B (pts 0, 3, 1, 2), 1/25 rate in a 1/12800 time base.
        let entries = vec![
            (0, 512, true),
            (1536, 512, false),
            (512, 512, false),
            (1024, 0, false),
        ];
        let idx = build_index(entries, Rational::new(1, 12800), Rational::new(25, 1)).unwrap();
        assert_eq!(idx.pts, vec![0, 512, 1024, 1536]);
        assert_eq!(idx.duration, vec![512, 512, 512, 512]);
        assert_eq!(idx.keyframe, vec![true, false, false, false]);
        assert!(!idx.is_variable_rate());
        assert_eq!(idx.frame_at(700), Some(1));
        assert_eq!(idx.frame_at(-1), None);
        assert_eq!(idx.keyframe_before(3), 0);
    }

    #[test]
    fn duplicate_timestamps_are_rejected() {
        let entries = vec![(0, 1, true), (0, 1, false)];
        assert!(build_index(entries, Rational::new(1, 25), Rational::new(25, 1)).is_err());
    }

    #[test]
    fn variable_rate_is_detected() {
        let entries = vec![
            (0, 0, true),
            (40, 0, false),
            (120, 0, false),
            (160, 40, false),
        ];
        let idx = build_index(entries, Rational::new(1, 1000), Rational::new(25, 1)).unwrap();
        assert!(idx.is_variable_rate());
    }
}
