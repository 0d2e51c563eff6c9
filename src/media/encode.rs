//! H.264 encoding (libx264) and muxing with every audio stream copied packet for packet.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ffmpeg::{Dictionary, codec, encoder, frame, picture};
use ffmpeg_next as ffmpeg;

use super::color::Range;
use super::decode::WorkingFormat;
use super::probe::MediaInfo;
use super::{MediaError, open_input};

/// x264 speed/quality presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Preset {
    /// Fastest, largest files.
    Ultrafast,
    /// Very fast.
    Superfast,
    /// Fast, good for previews.
    Veryfast,
    /// Faster than fast.
    Faster,
    /// Fast.
    Fast,
    /// x264's default balance.
    #[default]
    Medium,
    /// Slow, smaller files.
    Slow,
    /// Slower.
    Slower,
    /// Slowest, smallest files.
    Veryslow,
}

impl Preset {
    /// x264's name of the preset.
    pub fn as_str(self) -> &'static str {
        match self {
            Preset::Ultrafast => "ultrafast",
            Preset::Superfast => "superfast",
            Preset::Veryfast => "veryfast",
            Preset::Faster => "faster",
            Preset::Fast => "fast",
            Preset::Medium => "medium",
            Preset::Slow => "slow",
            Preset::Slower => "slower",
            Preset::Veryslow => "veryslow",
        }
    }
}

/// Video encoding settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodeSettings {
    /// x264 constant rate factor: 0 lossless, 18 visually transparent, 23 x264's default.
    pub crf: f32,
    /// x264 preset.
    pub preset: Preset,
    /// Move the MP4/MOV index to the front so players can start before the whole file loads.
    pub faststart: bool,
}

impl Default for EncodeSettings {
    fn default() -> Self {
        EncodeSettings {
            crf: 18.0,
            preset: Preset::Medium,
            faststart: true,
        }
    }
}

/// Output containers moodshift writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Container {
    /// MPEG-4 Part 14 (`.mp4`, `.m4v`).
    Mp4,
    /// QuickTime (`.mov`).
    Mov,
    /// Matroska (`.mkv`).
    Mkv,
}

impl Container {
    /// The container named by a file's extension.
    pub fn from_path(path: &Path) -> Result<Self, MediaError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        match ext.as_str() {
            "mp4" | "m4v" => Ok(Container::Mp4),
            "mov" => Ok(Container::Mov),
            "mkv" => Ok(Container::Mkv),
            _ => Err(MediaError::Output {
                path: path.to_path_buf(),
                reason: format!("unsupported output container '.{ext}': use .mp4, .mov or .mkv"),
            }),
        }
    }

    fn muxer_name(self) -> &'static str {
        match self {
            Container::Mp4 => "mp4",
            Container::Mov => "mov",
            Container::Mkv => "matroska",
        }
    }
}

struct AudioCopy {
    out_index: usize,
    in_tb: ffmpeg::Rational,
    out_tb: ffmpeg::Rational,
}

/// An open output file: the H.264 encoder and the muxer with the copied audio streams.
pub(crate) struct Muxer {
    octx: ffmpeg::format::context::Output,
    encoder: encoder::Video,
    enc_tb: ffmpeg::Rational,
    video_tb: ffmpeg::Rational,
    audio: HashMap<usize, AudioCopy>,
    /// Input frame durations by pts, to give every output packet its duration.
    durations: HashMap<i64, i64>,
    path: PathBuf,
    video_packets: usize,
    audio_packets: usize,
}

impl Muxer {
    /// Creates `path` (written as `container`), the encoder for `info`'s video in the `working`
    /// layout, and one stream-copy output per input audio stream; writes the header.
    pub fn create(
        path: &Path,
        container: Container,
        info: &MediaInfo,
        working: WorkingFormat,
        settings: &EncodeSettings,
    ) -> Result<Self, MediaError> {
        let out_err = |reason: String| MediaError::Output {
            path: path.to_path_buf(),
            reason,
        };
        let input = open_input(&info.path)?;
        let mut octx = ffmpeg::format::output_as(path, container.muxer_name())
            .map_err(|e| out_err(format!("cannot create the file: {e}")))?;
        let global_header = octx
            .format()
            .flags()
            .contains(ffmpeg::format::Flags::GLOBAL_HEADER);

        let ist = input
            .stream(info.video.stream_index)
            .ok_or_else(|| MediaError::NoVideo(info.path.clone()))?;
        let src = codec::Context::from_parameters(ist.parameters())
            .and_then(|c| c.decoder().video())
            .map_err(|e| out_err(e.to_string()))?;
        let x264 = encoder::find_by_name("libx264")
            .ok_or_else(|| out_err("this FFmpeg has no libx264 encoder".into()))?;
        let mut enc = codec::Context::new_with_codec(x264)
            .encoder()
            .video()
            .map_err(|e| out_err(e.to_string()))?;
        let tb: ffmpeg::Rational = info.video.time_base.into();
        enc.set_width(info.video.width);
        enc.set_height(info.video.height);
        enc.set_format(working.pixel());
        enc.set_time_base(tb);
        if info.video.avg_frame_rate.num > 0 {
            enc.set_frame_rate(Some(ffmpeg::Rational::from(info.video.avg_frame_rate)));
        }
        enc.set_aspect_ratio(src.aspect_ratio());
        enc.set_colorspace(src.color_space());
        enc.set_color_primaries(src.color_primaries());
        enc.set_color_transfer_characteristic(src.color_transfer_characteristic());
        enc.set_color_range(match working.color.range {
            Range::Full => ffmpeg::color::Range::JPEG,
            Range::Limited => src.color_range(),
        });
        if global_header {
            enc.set_flags(codec::Flags::GLOBAL_HEADER);
        }
        let mut opts = Dictionary::new();
        opts.set("preset", settings.preset.as_str());
        opts.set("crf", &format!("{}", settings.crf));
        opts.set("threads", "auto");
        opts.set("x264-params", "force-cfr=1");
        let encoder = enc
            .open_as_with(x264, opts)
            .map_err(|e| out_err(format!("cannot open the H.264 encoder: {e}")))?;

        let mut vst = octx.add_stream(x264).map_err(|e| out_err(e.to_string()))?;
        vst.set_parameters(&encoder);
        vst.set_time_base(tb);
        if info.video.avg_frame_rate.num > 0 {
            vst.set_avg_frame_rate(ffmpeg::Rational::from(info.video.avg_frame_rate));
        }
        vst.set_metadata(ist.metadata().to_owned());
        let vst_index = vst.index();
        copy_display_matrix(&ist, vst_index, &mut octx);

        let mut audio = HashMap::new();
        for a in &info.audio {
            let ast = input
                .stream(a.stream_index)
                .ok_or_else(|| out_err("audio stream vanished".into()))?;
            let mut ost = octx
                .add_stream(encoder::find(codec::Id::None))
                .map_err(|e| out_err(e.to_string()))?;
            ost.set_parameters(ast.parameters());
            ost.set_time_base(ast.time_base());
            ost.set_metadata(ast.metadata().to_owned());
            // SAFETY: clearing the codec tag of the stream's own parameters, as remuxing requires
            // (the input container's tag may not be valid in the output container).
            unsafe {
                (*ost.parameters().as_mut_ptr()).codec_tag = 0;
                (*ost.as_mut_ptr()).disposition = (*ast.as_ptr()).disposition;
            }
            audio.insert(
                a.stream_index,
                AudioCopy {
                    out_index: ost.index(),
                    in_tb: ast.time_base(),
                    out_tb: ffmpeg::Rational::new(0, 1),
                },
            );
        }
        octx.set_metadata(input.metadata().to_owned());

        let mut header_opts = Dictionary::new();
        if settings.faststart && container != Container::Mkv {
            header_opts.set("movflags", "+faststart");
        }
        octx.write_header_with(header_opts).map_err(|e| {
            out_err(format!(
                "cannot write the header: {e} (an audio codec the container cannot hold? try .mkv)"
            ))
        })?;
        let video_tb = octx.stream(vst_index).map(|s| s.time_base()).unwrap_or(tb);
        for copy in audio.values_mut() {
            copy.out_tb = octx
                .stream(copy.out_index)
                .map(|s| s.time_base())
                .unwrap_or(copy.in_tb);
        }
        let f = &info.video.frames;
        let durations = f
            .pts
            .iter()
            .copied()
            .zip(f.duration.iter().copied())
            .collect();
        Ok(Muxer {
            octx,
            encoder,
            enc_tb: tb,
            video_tb,
            audio,
            durations,
            path: path.to_path_buf(),
            video_packets: 0,
            audio_packets: 0,
        })
    }

    fn error(&self, what: &str, e: ffmpeg::Error) -> MediaError {
        MediaError::Output {
            path: self.path.clone(),
            reason: format!("{what}: {e}"),
        }
    }

    /// Encodes one frame (presentation order; `pts` in the input's video time base).
    pub fn write_frame(&mut self, mut frame: frame::Video, pts: i64) -> Result<(), MediaError> {
        frame.set_pts(Some(pts));
        frame.set_kind(picture::Type::None);
        self.encoder
            .send_frame(&frame)
            .map_err(|e| self.error("encoding failed", e))?;
        self.drain_encoder()
    }

    fn drain_encoder(&mut self) -> Result<(), MediaError> {
        let mut packet = ffmpeg::Packet::empty();
        loop {
            match self.encoder.receive_packet(&mut packet) {
                Ok(()) => {
                    if let Some(d) = packet.pts().and_then(|p| self.durations.get(&p)) {
                        packet.set_duration(*d);
                    }
                    packet.set_stream(0);
                    packet.rescale_ts(self.enc_tb, self.video_tb);
                    packet.set_position(-1);
                    packet
                        .write_interleaved(&mut self.octx)
                        .map_err(|e| self.error("writing video failed", e))?;
                    self.video_packets += 1;
                }
                Err(ffmpeg::Error::Eof) => return Ok(()),
                Err(ffmpeg::Error::Other { errno }) if errno == ffmpeg::util::error::EAGAIN => {
                    return Ok(());
                }
                Err(e) => return Err(self.error("encoding failed", e)),
            }
        }
    }

    /// Copies one packet of an input audio stream (other streams are ignored).
    pub fn write_copied(
        &mut self,
        in_stream: usize,
        mut packet: ffmpeg::Packet,
    ) -> Result<(), MediaError> {
        let Some(copy) = self.audio.get(&in_stream) else {
            return Ok(());
        };
        packet.rescale_ts(copy.in_tb, copy.out_tb);
        packet.set_position(-1);
        packet.set_stream(copy.out_index);
        packet
            .write_interleaved(&mut self.octx)
            .map_err(|e| self.error("copying audio failed", e))?;
        self.audio_packets += 1;
        Ok(())
    }

    /// Flushes the encoder and writes the trailer. Returns (video packets, audio packets).
    pub fn finish(mut self) -> Result<(usize, usize), MediaError> {
        self.encoder
            .send_eof()
            .map_err(|e| self.error("flushing the encoder failed", e))?;
        self.drain_encoder()?;
        self.octx
            .write_trailer()
            .map_err(|e| self.error("finishing the file failed", e))?;
        Ok((self.video_packets, self.audio_packets))
    }
}

/// Copies the input's display matrix (rotation) to the output video stream.
fn copy_display_matrix(
    ist: &ffmpeg::format::stream::Stream,
    out_index: usize,
    octx: &mut ffmpeg::format::context::Output,
) {
    for sd in ist.side_data() {
        if sd.kind() == codec::packet::side_data::Type::DisplayMatrix {
            let bytes = sd.data();
            // SAFETY: the output stream exists (index from add_stream); the new side-data buffer
            // has exactly `bytes.len()` bytes.
            unsafe {
                let st = *(*octx.as_mut_ptr()).streams.add(out_index);
                let dst = ffmpeg::ffi::av_stream_new_side_data(
                    st,
                    ffmpeg::ffi::AVPacketSideDataType::AV_PKT_DATA_DISPLAYMATRIX,
                    bytes.len(),
                );
                if !dst.is_null() {
                    std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len());
                }
            }
        }
    }
}
