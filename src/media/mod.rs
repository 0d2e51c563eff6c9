//! The media stage: probing, frame-exact decoding, H.264 encoding with audio stream copy, and
//! the streaming export pipeline every later stage plugs its per-frame work into.

pub mod color;
pub mod decode;
pub mod encode;
pub mod output;
pub mod pipeline;
pub mod probe;

use std::path::{Path, PathBuf};
use std::sync::Once;

use ffmpeg_next as ffmpeg;

pub use decode::{FrameReader, Frames, VideoFrame};
pub use encode::{EncodeSettings, Preset};
pub use output::OutputFile;
pub use pipeline::{Edit, FrameProcessor, PassThrough, Progress, TranscodeReport, transcode};
pub use probe::{AudioInfo, FrameIndex, MediaInfo, VideoInfo, probe};

/// Errors of the media stage. Every variant names the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum MediaError {
    /// The file does not exist or cannot be read.
    #[error("cannot read '{path}': {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// FFmpeg could not open or understand the file.
    #[error("'{path}' is not a readable video file: {reason}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// FFmpeg's explanation.
        reason: String,
    },
    /// The file has no video stream.
    #[error("'{0}' has no video stream")]
    NoVideo(PathBuf),
    /// The file is damaged or uses something we cannot process.
    #[error("'{path}': {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Writing the output failed.
    #[error("cannot write '{path}': {reason}")]
    Output {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A frame index outside the clip was requested.
    #[error("frame {frame} is out of range: '{path}' has {count} frames")]
    FrameOutOfRange {
        /// The file.
        path: PathBuf,
        /// The requested frame.
        frame: usize,
        /// Frames in the clip.
        count: usize,
    },
    /// The user stopped the work (Ctrl-C or a cancel button).
    #[error("cancelled")]
    Cancelled,
    /// A per-frame processor failed.
    #[error("processing frame {frame} failed: {source}")]
    Processing {
        /// The frame index.
        frame: usize,
        /// The processor's error.
        source: anyhow::Error,
    },
}

/// A rational number (time bases, frame rates, aspect ratios), independent of FFmpeg's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rational {
    /// Numerator.
    pub num: i32,
    /// Denominator.
    pub den: i32,
}

impl Rational {
    /// `num / den`.
    pub const fn new(num: i32, den: i32) -> Self {
        Rational { num, den }
    }

    /// `ticks` of this time base in seconds (0 for a zero denominator).
    pub fn seconds(self, ticks: i64) -> f64 {
        if self.den == 0 {
            0.0
        } else {
            ticks as f64 * f64::from(self.num) / f64::from(self.den)
        }
    }

    /// The value as a float (0 for a zero denominator).
    pub fn as_f64(self) -> f64 {
        self.seconds(1)
    }
}

impl std::fmt::Display for Rational {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.num, self.den)
    }
}

impl From<ffmpeg::Rational> for Rational {
    fn from(r: ffmpeg::Rational) -> Self {
        Rational::new(r.numerator(), r.denominator())
    }
}

impl From<Rational> for ffmpeg::Rational {
    fn from(r: Rational) -> Self {
        ffmpeg::Rational::new(r.num, r.den)
    }
}

/// Initialises FFmpeg once per process and keeps its console logging to real errors.
pub fn init() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        ffmpeg::init().expect("FFmpeg initialisation");
        ffmpeg::util::log::set_level(ffmpeg::util::log::Level::Fatal);
    });
}

/// Opens a file for demuxing with a clear error for missing, empty and non-media files.
pub(crate) fn open_input(path: &Path) -> Result<ffmpeg::format::context::Input, MediaError> {
    init();
    let meta = std::fs::metadata(path).map_err(|source| MediaError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if meta.is_dir() {
        return Err(MediaError::Unreadable {
            path: path.to_path_buf(),
            reason: "it is a directory".into(),
        });
    }
    if meta.len() == 0 {
        return Err(MediaError::Unreadable {
            path: path.to_path_buf(),
            reason: "the file is empty (0 bytes)".into(),
        });
    }
    ffmpeg::format::input(path).map_err(|e| MediaError::Unreadable {
        path: path.to_path_buf(),
        reason: describe(e),
    })
}

pub(crate) fn ffmpeg_error(path: &Path, e: ffmpeg::Error) -> MediaError {
    MediaError::Invalid {
        path: path.to_path_buf(),
        reason: describe(e),
    }
}

/// FFmpeg's error text, with a hint for the common "not a media file" case.
fn describe(e: ffmpeg::Error) -> String {
    match e {
        ffmpeg::Error::InvalidData => {
            "no known container format (invalid data, or a truncated file missing its index)".into()
        }
        other => other.to_string(),
    }
}
