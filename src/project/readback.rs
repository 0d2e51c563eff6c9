//! The read-back of an export as the project keeps it (computed by `export::readback`): per
//! segment, each cue's change asked for beside the change MediaPipe's blendshape network sees in
//! the output over the input.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// A requested change this large (weight units) is one the read-back should show.
pub const ASKED: f32 = 0.1;

/// An asked change counts as seen when the read-back shows at least this share of it, same sign.
pub const SEEN_SHARE: f32 = 0.5;

/// One cue of a span: the change asked for (none without a project) and the change seen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CueChange {
    /// The cue's name (see [`CUES`]).
    pub cue: String,
    /// The input's mean reading.
    pub input: f32,
    /// The output's mean reading.
    pub output: f32,
    /// Transformed minus tracked weights, mean over the span's edited frames; for a cue whose
    /// strength was calibrated, its posed change over the segment's envelope.
    pub asked: Option<f32>,
    /// Whether `asked` is the posed change of a calibrated cue.
    #[serde(default)]
    pub posed: bool,
}

impl CueChange {
    /// Output minus input.
    pub fn seen(&self) -> f32 {
        self.output - self.input
    }

    /// Whether the change was asked for (at least [`ASKED`]) and is seen (at least
    /// [`SEEN_SHARE`] of it, same sign); none when nothing was asked.
    pub fn shows(&self) -> Option<bool> {
        let asked = self.asked.filter(|a| a.abs() >= ASKED)?;
        Some(self.seen() * asked.signum() >= SEEN_SHARE * asked.abs())
    }
}

/// The read-back of one span of frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpanCheck {
    /// What the span is (`segment 1: happy`, or `whole clip`).
    pub label: String,
    /// First frame.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
    /// Frames where both videos show a face.
    pub frames_read: usize,
    /// The cues, in [`CUES`] order.
    pub cues: Vec<CueChange>,
}

impl SpanCheck {
    /// The asked cues, and whether each shows.
    pub fn asked(&self) -> impl Iterator<Item = (&CueChange, bool)> {
        self.cues.iter().filter_map(|c| c.shows().map(|s| (c, s)))
    }

    /// Whether the edit is seen: some asked cue shows (none when nothing was asked).
    pub fn seen(&self) -> Option<bool> {
        let mut asked = self.asked().peekable();
        asked.peek()?;
        Some(asked.any(|(_, s)| s))
    }
}

/// The read-back of the project's last checked export.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReadbackRecord {
    /// The exported video.
    pub output: PathBuf,
    /// The transformed curves' fingerprint it was made from; a record whose fingerprint differs
    /// from the current curves' is of an older edit.
    pub curves: String,
    /// Per segment.
    pub spans: Vec<SpanCheck>,
}
