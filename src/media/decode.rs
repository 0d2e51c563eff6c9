//! Decoding: sequential decode in presentation order and frame-exact random access.

use std::path::Path;

use ffmpeg::format::Pixel;
use ffmpeg::{codec, decoder, frame, software};
use ffmpeg_next as ffmpeg;
use image::RgbImage;

use super::color::{self, Chroma, ColorSpec, Planes, PlanesMut, Rect};
use super::probe::{MediaInfo, planar_chroma};
use super::{MediaError, ffmpeg_error, open_input, probe};

/// One decoded video frame in RGB with its position and time.
#[derive(Clone, Debug)]
pub struct VideoFrame {
    /// Frame number in presentation order, from 0.
    pub index: usize,
    /// Presentation timestamp in the stream's time base.
    pub pts: i64,
    /// Presentation time in seconds.
    pub time: f64,
    /// The picture (coded size; display rotation is not applied).
    pub image: RgbImage,
}

/// The 8-bit planar layout frames are worked on in, which is also the encoder's input format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorkingFormat {
    /// Chroma subsampling.
    pub chroma: Chroma,
    /// YUV matrix and range.
    pub color: ColorSpec,
}

impl WorkingFormat {
    /// The format for a stream: its own chroma layout when H.264 can carry it at that size,
    /// otherwise 4:4:4 (odd sizes cannot be subsampled by libx264).
    pub fn for_stream(info: &MediaInfo) -> Self {
        let v = &info.video;
        let source = v.pixel_format.parse::<Pixel>().ok();
        let chroma = match source.and_then(planar_chroma).or_else(|| {
            source.and_then(|p| p.descriptor()).map(|d| {
                match (d.log2_chroma_w(), d.log2_chroma_h()) {
                    (1, 1) => Chroma::Yuv420,
                    (1, 0) => Chroma::Yuv422,
                    _ => Chroma::Yuv444,
                }
            })
        }) {
            Some(Chroma::Yuv420) if v.width.is_multiple_of(2) && v.height.is_multiple_of(2) => {
                Chroma::Yuv420
            }
            Some(Chroma::Yuv422) if v.width.is_multiple_of(2) => Chroma::Yuv422,
            _ => Chroma::Yuv444,
        };
        WorkingFormat {
            chroma,
            color: v.color,
        }
    }

    /// The FFmpeg pixel format of this layout.
    pub fn pixel(self) -> Pixel {
        match self.chroma {
            Chroma::Yuv420 => Pixel::YUV420P,
            Chroma::Yuv422 => Pixel::YUV422P,
            Chroma::Yuv444 => Pixel::YUV444P,
        }
    }
}

/// A decoded frame in the working format.
pub(crate) struct YuvFrame {
    pub frame: frame::Video,
    pub pts: i64,
}

impl YuvFrame {
    fn planes(&self) -> Planes<'_> {
        let f = &self.frame;
        Planes {
            data: [f.data(0), f.data(1), f.data(2)],
            stride: [f.stride(0), f.stride(1), f.stride(2)],
        }
    }

    /// The frame as RGB24.
    pub fn to_rgb(&self, working: WorkingFormat) -> RgbImage {
        let (w, h) = (self.frame.width(), self.frame.height());
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        color::yuv_to_rgb(
            &self.planes(),
            working.chroma,
            working.color,
            w as usize,
            h as usize,
            &mut rgb,
        );
        RgbImage::from_raw(w, h, rgb).expect("buffer size matches")
    }

    /// Writes the RGB pixels of `rect` back into the YUV planes.
    pub fn write_rgb(&mut self, rgb: &RgbImage, rect: Rect, working: WorkingFormat) {
        let (w, h) = (self.frame.width() as usize, self.frame.height() as usize);
        // Decoded pictures share their buffers with the decoder's reference frames: take a
        // private copy before writing (a no-op when the buffer is already ours alone).
        // SAFETY: plain FFI call on a valid, owned AVFrame.
        let ret = unsafe { ffmpeg::ffi::av_frame_make_writable(self.frame.as_mut_ptr()) };
        assert!(ret >= 0, "out of memory copying a frame");
        let stride = [
            self.frame.stride(0),
            self.frame.stride(1),
            self.frame.stride(2),
        ];
        // Split the frame's three planes into disjoint mutable slices.
        let ptrs: [(*mut u8, usize); 3] = std::array::from_fn(|i| {
            let plane = self.frame.data_mut(i);
            (plane.as_mut_ptr(), plane.len())
        });
        // SAFETY: the three planes of an AVFrame are separate allocations (or disjoint parts
        // of one buffer), so the slices do not overlap; they live as long as `self.frame`.
        let data = ptrs.map(|(p, len)| unsafe { std::slice::from_raw_parts_mut(p, len) });
        let [y, u, v] = data;
        color::rgb_to_yuv(
            rgb.as_raw(),
            w,
            h,
            rect,
            working.chroma,
            working.color,
            &mut PlanesMut {
                data: [y, u, v],
                stride,
            },
        );
    }
}

/// How many threads a decoder uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Threads {
    /// One thread: lowest latency, best for seeking.
    Single,
    /// FFmpeg's frame threading on all cores: best for sequential throughput.
    Auto,
}

/// swscale context for pixel formats outside the fast paths.
struct Scaler(software::scaling::Context);

// SAFETY: an SwsContext has no thread affinity; it is owned by one decoder and used by one
// thread at a time.
unsafe impl Send for Scaler {}

/// Sequential video decoder producing frames in the working format.
pub(crate) struct Decoder {
    input: ffmpeg::format::context::Input,
    decoder: decoder::Video,
    stream_index: usize,
    working: WorkingFormat,
    scaler: Option<Scaler>,
    path: std::path::PathBuf,
    eof_sent: bool,
    size: (u32, u32),
    /// The timestamp of the last frame returned since opening or seeking.
    last_pts: Option<i64>,
}

impl Decoder {
    /// Opens the video stream of `info.path` for decoding.
    pub fn open(info: &MediaInfo, threads: Threads) -> Result<Self, MediaError> {
        let path = info.path.as_path();
        let input = open_input(path)?;
        let stream = input
            .stream(info.video.stream_index)
            .ok_or_else(|| MediaError::NoVideo(path.to_path_buf()))?;
        let mut ctx = codec::Context::from_parameters(stream.parameters())
            .map_err(|e| ffmpeg_error(path, e))?;
        ctx.set_threading(ffmpeg::codec::threading::Config {
            kind: match threads {
                Threads::Single => ffmpeg::codec::threading::Type::Slice,
                Threads::Auto => ffmpeg::codec::threading::Type::Frame,
            },
            count: match threads {
                Threads::Single => 1,
                Threads::Auto => 0,
            },
            ..Default::default()
        });
        let mut dec = ctx.decoder();
        dec.set_packet_time_base(stream.time_base());
        let decoder = dec.video().map_err(|e| ffmpeg_error(path, e))?;
        Ok(Decoder {
            input,
            decoder,
            stream_index: info.video.stream_index,
            working: WorkingFormat::for_stream(info),
            scaler: None,
            path: path.to_path_buf(),
            eof_sent: false,
            size: (info.video.width, info.video.height),
            last_pts: None,
        })
    }

    /// The layout of the frames this decoder returns.
    pub fn working(&self) -> WorkingFormat {
        self.working
    }

    /// The next frame in presentation order, or `None` at the end. Packets of other streams
    /// read on the way are handed to `other` with their stream index.
    pub fn next_frame(
        &mut self,
        other: &mut dyn FnMut(usize, ffmpeg::Packet),
    ) -> Result<Option<YuvFrame>, MediaError> {
        let mut decoded = frame::Video::empty();
        loop {
            match self.decoder.receive_frame(&mut decoded) {
                // A damaged stream can give a picture twice or out of order: the frames keep
                // their presentation order, the stray one is dropped.
                Ok(())
                    if decoded
                        .timestamp()
                        .zip(self.last_pts)
                        .is_some_and(|(pts, last)| pts <= last) =>
                {
                    tracing::debug!("dropped a frame decoded out of order");
                }
                Ok(()) => {
                    let frame = self.finish_frame(decoded)?;
                    self.last_pts = Some(frame.pts);
                    return Ok(Some(frame));
                }
                Err(ffmpeg::Error::Eof) => return Ok(None),
                Err(ffmpeg::Error::Other { errno }) if errno == ffmpeg::util::error::EAGAIN => {}
                Err(e) => return Err(ffmpeg_error(&self.path, e)),
            }
            if self.eof_sent {
                return Ok(None);
            }
            let mut packet = ffmpeg::Packet::empty();
            match packet.read(&mut self.input) {
                Ok(()) => {
                    if packet.stream() == self.stream_index {
                        match self.decoder.send_packet(&packet) {
                            Ok(()) => {}
                            // A damaged packet: FFmpeg conceals it and decoding goes on.
                            Err(ffmpeg::Error::InvalidData) => {
                                tracing::debug!("skipped a damaged video packet");
                            }
                            Err(e) => return Err(ffmpeg_error(&self.path, e)),
                        }
                    } else {
                        other(packet.stream(), packet);
                    }
                }
                Err(ffmpeg::Error::Eof) => {
                    self.decoder
                        .send_eof()
                        .map_err(|e| ffmpeg_error(&self.path, e))?;
                    self.eof_sent = true;
                }
                Err(e) => {
                    return Err(MediaError::Invalid {
                        path: self.path.clone(),
                        reason: format!("read error: {e} (the file is truncated or corrupt)"),
                    });
                }
            }
        }
    }

    fn finish_frame(&mut self, decoded: frame::Video) -> Result<YuvFrame, MediaError> {
        let pts = decoded.timestamp().ok_or_else(|| MediaError::Invalid {
            path: self.path.clone(),
            reason: "a decoded frame has no timestamp".into(),
        })?;
        if (decoded.width(), decoded.height()) != self.size {
            return Err(MediaError::Invalid {
                path: self.path.clone(),
                reason: format!(
                    "the picture size changes mid-stream ({}x{} to {}x{}); this is not supported",
                    self.size.0,
                    self.size.1,
                    decoded.width(),
                    decoded.height()
                ),
            });
        }
        let target = self.working.pixel();
        let same_layout = planar_chroma(decoded.format()) == Some(self.working.chroma)
            && target_size_ok(&decoded);
        let mut out = if same_layout {
            decoded
        } else {
            let (w, h) = self.size;
            if self.scaler.is_none() {
                let ctx = software::scaling::Context::get(
                    decoded.format(),
                    w,
                    h,
                    target,
                    w,
                    h,
                    software::scaling::Flags::BICUBIC
                        | software::scaling::Flags::ACCURATE_RND
                        | software::scaling::Flags::FULL_CHR_H_INT,
                )
                .map_err(|e| ffmpeg_error(&self.path, e))?;
                self.scaler = Some(Scaler(ctx));
            }
            let mut converted = frame::Video::new(target, w, h);
            self.scaler
                .as_mut()
                .expect("scaler created above")
                .0
                .run(&decoded, &mut converted)
                .map_err(|e| ffmpeg_error(&self.path, e))?;
            converted
        };
        // yuvj* formats have the same layout; the encoder takes the plain one plus a range tag.
        out.set_format(target);
        Ok(YuvFrame { frame: out, pts })
    }

    /// Repositions the demuxer at the keyframe whose presentation timestamp is `pts`
    /// (or the nearest keyframe before it) and clears the decoder.
    pub fn seek(&mut self, pts: i64) -> Result<(), MediaError> {
        // SAFETY: plain FFI call on the owned, open format context.
        let ret = unsafe {
            ffmpeg::ffi::av_seek_frame(
                self.input.as_mut_ptr(),
                self.stream_index as i32,
                pts,
                ffmpeg::ffi::AVSEEK_FLAG_BACKWARD,
            )
        };
        if ret < 0 {
            return Err(ffmpeg_error(&self.path, ffmpeg::Error::from(ret)));
        }
        self.decoder.flush();
        self.eof_sent = false;
        self.last_pts = None;
        Ok(())
    }
}

fn target_size_ok(frame: &frame::Video) -> bool {
    // The fast path needs whole chroma blocks for 4:2:x layouts (odd sizes go through swscale).
    match planar_chroma(frame.format()) {
        Some(Chroma::Yuv420) => frame.width().is_multiple_of(2) && frame.height().is_multiple_of(2),
        Some(Chroma::Yuv422) => frame.width().is_multiple_of(2),
        _ => true,
    }
}

/// Frame-exact random access to the frames of a video.
///
/// `frame(n)` returns exactly the picture a sequential decode gives as its `n`-th frame: it seeks
/// to the keyframe before `n` and decodes forward to the frame whose timestamp the index lists for
/// `n`. Reading forward from the last position decodes on without seeking (cheap scrubbing and
/// playback).
pub struct FrameReader {
    info: MediaInfo,
    decoder: Decoder,
    /// Index of the next frame the decoder will return, when known.
    next: Option<usize>,
}

impl FrameReader {
    /// Probes and opens a video for random access.
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        let info = probe(path)?;
        Self::with_info(info)
    }

    /// Opens a video already probed.
    pub fn with_info(info: MediaInfo) -> Result<Self, MediaError> {
        let decoder = Decoder::open(&info, Threads::Single)?;
        Ok(FrameReader {
            info,
            decoder,
            next: Some(0),
        })
    }

    /// The probed facts of the video.
    pub fn info(&self) -> &MediaInfo {
        &self.info
    }

    /// Frame `n` (presentation order, from 0) as RGB.
    pub fn frame(&mut self, n: usize) -> Result<VideoFrame, MediaError> {
        let index = &self.info.video.frames;
        if n >= index.len() {
            return Err(MediaError::FrameOutOfRange {
                path: self.info.path.clone(),
                frame: n,
                count: index.len(),
            });
        }
        let target = index.pts[n];
        let mut start = index.keyframe_before(n);
        // Decode on from the current position when no keyframe lies between, or it is close.
        let forward = self
            .next
            .is_some_and(|k| k <= n && (start <= k || n - k <= 8));
        if !forward {
            self.seek_to(start)?;
        }
        loop {
            match self.decode_until(target)? {
                Found::Frame(f) => {
                    self.next = Some(n + 1);
                    return Ok(VideoFrame {
                        index: n,
                        pts: f.pts,
                        time: self.info.video.time_base.seconds(f.pts),
                        image: f.to_rgb(self.decoder.working()),
                    });
                }
                Found::Overshot if start > 0 => {
                    // The demuxer landed after the wanted keyframe: go one keyframe further back.
                    start = self.info.video.frames.keyframe_before(start - 1);
                    self.seek_to(start)?;
                }
                Found::Overshot | Found::End => {
                    self.next = None;
                    return Err(MediaError::Invalid {
                        path: self.info.path.clone(),
                        reason: format!("frame {n} (pts {target}) could not be decoded"),
                    });
                }
            }
        }
    }

    fn seek_to(&mut self, keyframe: usize) -> Result<(), MediaError> {
        let pts = self.info.video.frames.pts[keyframe];
        self.decoder.seek(pts)?;
        self.next = None;
        Ok(())
    }

    fn decode_until(&mut self, target: i64) -> Result<Found, MediaError> {
        loop {
            let Some(f) = self.decoder.next_frame(&mut |_, _| {})? else {
                return Ok(Found::End);
            };
            if f.pts == target {
                return Ok(Found::Frame(f));
            }
            if f.pts > target {
                return Ok(Found::Overshot);
            }
        }
    }
}

enum Found {
    Frame(YuvFrame),
    Overshot,
    End,
}

/// Every frame of a video in presentation order, decoded with frame threading on all cores: the
/// input of sequential passes such as tracking.
pub struct Frames {
    info: MediaInfo,
    decoder: Decoder,
    next: usize,
}

impl Frames {
    /// Probes and opens a video for one sequential pass.
    pub fn open(path: &Path) -> Result<Self, MediaError> {
        let info = probe(path)?;
        let decoder = Decoder::open(&info, Threads::Auto)?;
        Ok(Frames {
            info,
            decoder,
            next: 0,
        })
    }

    /// The probed facts of the video.
    pub fn info(&self) -> &MediaInfo {
        &self.info
    }
}

impl Iterator for Frames {
    type Item = Result<VideoFrame, MediaError>;

    fn next(&mut self) -> Option<Self::Item> {
        let frame = match self.decoder.next_frame(&mut |_, _| {}) {
            Ok(Some(f)) => f,
            Ok(None) => return None,
            Err(e) => return Some(Err(e)),
        };
        let index = self
            .info
            .video
            .frames
            .position(frame.pts)
            .unwrap_or(self.next);
        self.next = index + 1;
        Some(Ok(VideoFrame {
            index,
            pts: frame.pts,
            time: self.info.video.time_base.seconds(frame.pts),
            image: frame.to_rgb(self.decoder.working()),
        }))
    }
}
