//! The strength of an edit on this face, as the project keeps it (found by
//! `export::strength`): per segment, the gain each cue's change is given so that the
//! re-tracked output reads as a posed expression.

use serde::{Deserialize, Serialize};

use crate::face::rig::slots as slots_of;

/// One cue's calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CueStrength {
    /// The read-back cue (`mouthSmile`, `browInnerUp`, …).
    pub cue: String,
    /// The factor on the mapping's change of the cue's shapes.
    pub gain: f32,
    /// A constant change added to the cue's shapes (weight units), for a cue the mapping
    /// does not move.
    #[serde(default)]
    pub offset: f32,
    /// The posed change the calibration aims at.
    pub goal: f32,
    /// The change read back on the calibration frames without the gain, and with it.
    pub seen_before: f32,
    /// See `seen_before`.
    pub seen_after: f32,
}

/// A calibration per ARKit slot: the mapping's change of slot k becomes
/// `gain[k] × change + offset[k]`.
#[derive(Clone, Debug, PartialEq)]
pub struct SlotStrength {
    /// Factors on the mapping's change.
    pub gain: Vec<f32>,
    /// Changes added.
    pub offset: Vec<f32>,
}

impl SlotStrength {
    /// No calibration: gains 1, nothing added.
    pub fn none() -> Self {
        SlotStrength {
            gain: vec![1.0; 52],
            offset: vec![0.0; 52],
        }
    }

    /// The calibrated target weights of a frame: `tracked` plus the calibrated change to
    /// `mapped`, in [0, 1].
    pub fn apply(&self, tracked: &[f32], mapped: &[f32]) -> Vec<f32> {
        mapped
            .iter()
            .zip(tracked)
            .enumerate()
            .map(|(k, (&g, &v))| {
                let gain = self.gain.get(k).copied().unwrap_or(1.0);
                let offset = self.offset.get(k).copied().unwrap_or(0.0);
                (v + gain * (g - v) + offset).clamp(0.0, 1.0)
            })
            .collect()
    }
}

/// The calibration of one segment: valid while its span, target, source and the tracked
/// performance are the same.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentStrength {
    /// First frame of the segment.
    pub start: usize,
    /// One past its last frame.
    pub end: usize,
    /// Target expression.
    pub expression: String,
    /// Source expression (resolved, never `auto`).
    pub source: String,
    /// Fingerprint of the tracked weights and identity it was measured on.
    pub tracked: String,
    /// Frames composited and read back.
    pub frames: usize,
    /// The calibrated cues (those of the target's posed change the mapping moves).
    pub cues: Vec<CueStrength>,
}

impl SegmentStrength {
    /// Whether this calibration is the one of a segment with these properties.
    pub fn matches(
        &self,
        (start, end): (usize, usize),
        expression: &str,
        source: &str,
        tracked: &str,
    ) -> bool {
        self.start == start
            && self.end == end
            && self.expression == expression
            && self.source == source
            && self.tracked == tracked
    }

    /// Per ARKit slot (52), the factor on the mapping's change and the change added.
    pub fn slots(&self) -> SlotStrength {
        let mut slots = SlotStrength::none();
        for c in &self.cues {
            for k in slots_of(&c.cue) {
                if k < 52 {
                    (slots.gain[k], slots.offset[k]) = (c.gain, c.offset);
                }
            }
        }
        slots
    }

    /// The cues as text: `browInnerUp ×1.60 (posed +0.61, read +0.19 → +0.55)`, an added
    /// change as `mouthUpperUp +0.30`.
    pub fn describe(&self) -> String {
        self.cues
            .iter()
            .map(|c| {
                let lever = if c.offset != 0.0 {
                    format!("{:+.2}", c.offset)
                } else {
                    format!("×{:.2}", c.gain)
                };
                format!(
                    "{} {lever} (posed {:+.2}, read {:+.2} → {:+.2})",
                    c.cue, c.goal, c.seen_before, c.seen_after
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Feeds the tracked identity and every frame's presence and weights to `h`.
pub fn hash_performance(h: &mut sha2::Sha256, perf: &super::Performance) {
    use sha2::Digest;
    for p in &perf.identity {
        for c in p {
            h.update(c.to_le_bytes());
        }
    }
    for f in &perf.frames {
        h.update([f.presence as u8]);
        for w in &f.weights {
            h.update(w.to_le_bytes());
        }
    }
}

/// The fingerprint of what a calibration was measured on: the tracked identity and every
/// frame's presence and weights.
pub fn tracked_fingerprint(perf: &super::Performance) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    hash_performance(&mut h, perf);
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}
