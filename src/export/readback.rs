//! Read-back of an edited video: what a face reader sees. Both videos are tracked with the
//! project's tracker and every frame's 478 landmarks are read by MediaPipe's blendshape network
//! (the critic the rig is calibrated against); per segment, the change the edit asked for (the
//! transformed curves against the tracked ones) is set beside the change the network sees in the
//! output over the input, cue by cue (a cue is a shape or its left/right pair, as in
//! `../shared/tools/eval/readback.py`).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use crate::face::blendshapes::BlendshapeNet;
use crate::face::check::reindex;
use crate::face::rig::slots;
use crate::fit::Presence;
use crate::project::Project;
pub use crate::project::readback::{ASKED, CueChange, ReadbackRecord, SEEN_SHARE, SpanCheck};
use crate::project::strength::tracked_fingerprint;
use crate::track::{TrackerSettings, track_video};
use crate::transform::timeline::perceived;

/// The cues, each the mean of its shapes (ARKit names; a name without a side stands for its
/// left and right shapes); the shapes the network never reports (cheekSquint, cheekPuff,
/// noseSneer, tongueOut; docs/RIG.md) are left out.
pub const CUES: [&str; 13] = [
    "mouthSmile",
    "mouthFrown",
    "mouthUpperUp",
    "mouthLowerDown",
    "mouthStretch",
    "mouthPress",
    "jawOpen",
    "browDown",
    "browInnerUp",
    "browOuterUp",
    "eyeSquint",
    "eyeWide",
    "eyeBlink",
];

/// The mean of a cue over 52 ARKit-ordered values.
pub fn cue_of(cue: &str, values: &[f32]) -> f32 {
    let s = slots(cue);
    s.iter()
        .map(|&k| values.get(k).copied().unwrap_or(0.0))
        .sum::<f32>()
        / s.len().max(1) as f32
}

/// The network's reading of every frame of a video (ARKit order), none where no face is found.
pub struct VideoReading {
    /// Per frame, the 52 scores.
    pub frames: Vec<Option<[f32; 52]>>,
}

impl VideoReading {
    /// Tracks `path` and reads every frame; `progress` gets (frames done, total).
    pub fn of(
        path: &Path,
        net: &BlendshapeNet,
        progress: &dyn Fn(usize, usize),
        cancel: &AtomicBool,
    ) -> anyhow::Result<Self> {
        let track = track_video(path, TrackerSettings::default(), progress, cancel)
            .with_context(|| format!("{}: could not be tracked", path.display()))?;
        let frames = track
            .frames
            .iter()
            .map(|f| {
                let f = f.as_ref().filter(|f| f.points.len() >= 478)?;
                net.scores_for_landmarks(&f.points)
                    .ok()
                    .map(|s| reindex(&s))
            })
            .collect();
        Ok(VideoReading { frames })
    }
}

/// One frame's readings of the input and the output.
type Pair = ([f32; 52], [f32; 52]);

/// Compares the readings of `input` and `output` over `[start, end)`; `asked` gives a frame's
/// (tracked, transformed) weights where the edit changes it.
fn span(
    label: String,
    (start, end): (usize, usize),
    input: &VideoReading,
    output: &VideoReading,
    asked: &dyn Fn(usize) -> Option<(Vec<f32>, Vec<f32>)>,
) -> SpanCheck {
    let both: Vec<Pair> = (start..end)
        .filter_map(|n| Some(((*input.frames.get(n)?)?, (*output.frames.get(n)?)?)))
        .collect();
    let edits: Vec<(Vec<f32>, Vec<f32>)> = (start..end).filter_map(asked).collect();
    let cues = CUES
        .iter()
        .map(|&cue| {
            let mean = |f: &dyn Fn(&Pair) -> f32| {
                both.iter().map(f).sum::<f32>() / both.len().max(1) as f32
            };
            let asked = (!edits.is_empty()).then(|| {
                edits
                    .iter()
                    .map(|(s, t)| cue_of(cue, t) - cue_of(cue, s))
                    .sum::<f32>()
                    / edits.len() as f32
            });
            CueChange {
                cue: cue.to_string(),
                input: mean(&|b| cue_of(cue, &b.0)),
                output: mean(&|b| cue_of(cue, &b.1)),
                asked,
                posed: false,
            }
        })
        .collect();
    SpanCheck {
        label,
        start,
        end,
        frames_read: both.len(),
        cues,
    }
}

/// The read-back of an edit: per segment of `project` (its transformed curves against its
/// tracked ones), or the whole clip when there is no project.
pub fn check(
    input: &VideoReading,
    output: &VideoReading,
    project: Option<&Project>,
) -> Vec<SpanCheck> {
    let frames = input.frames.len().min(output.frames.len());
    let Some(project) = project else {
        return vec![span(
            "whole clip".into(),
            (0, frames),
            input,
            output,
            &|_| None,
        )];
    };
    let perf = project.performance.as_ref();
    let tracked = perf.map(tracked_fingerprint);
    let curves = project.transformed.as_ref();
    let asked = |n: usize| {
        let f = perf?.frames.get(n)?;
        let t = curves?.frames.get(n)?;
        (f.presence != Presence::Absent && f.weights.len() == t.len())
            .then(|| (f.weights.clone(), t.clone()))
    };
    project
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let label = format!("segment {}: {}", i + 1, s.expression);
            let mut checked = span(label, (s.start, s.end.min(frames)), input, output, &asked);
            // A calibrated cue was asked to read as posed: its goal over the segment's envelope.
            let calibrated = project.strength.iter().find(|c| {
                (c.start, c.end) == (s.start, s.end)
                    && c.expression == s.expression
                    && Some(&c.tracked) == tracked.as_ref()
            });
            if let Some(calibrated) = calibrated {
                let edited: Vec<f64> = (s.start..s.end.min(frames))
                    .filter(|&n| asked(n).is_some())
                    .map(|n| perceived(s, n))
                    .collect();
                let share = edited.iter().sum::<f64>() / edited.len().max(1) as f64;
                for cue in &mut checked.cues {
                    if let Some(c) = calibrated.cues.iter().find(|c| c.cue == cue.cue) {
                        cue.asked = Some(c.goal * share as f32);
                        cue.posed = true;
                    }
                }
            }
            checked
        })
        .collect()
}

/// The checks as text: per span, each cue asked for or seen (|change| ≥ 0.05) with both
/// changes, and whether the edit is seen.
pub fn report(checks: &[SpanCheck]) -> String {
    let mut out = String::new();
    for c in checks {
        out += &format!(
            "{} (frames {}–{}, read in {}):\n",
            c.label,
            c.start,
            c.end.saturating_sub(1),
            c.frames_read
        );
        for cue in &c.cues {
            let asked = cue.asked.unwrap_or(0.0);
            if asked.abs() < 0.05 && cue.seen().abs() < 0.05 {
                continue;
            }
            let verdict = match cue.shows() {
                Some(true) => "  seen",
                Some(false) => "  NOT SEEN",
                None => "",
            };
            let posed = if cue.posed { " (posed)" } else { "" };
            let asked = cue
                .asked
                .map_or(String::new(), |a| format!("asked {a:+.2}{posed}, "));
            out += &format!(
                "  {:<14} {asked}seen {:+.2} ({:.2} → {:.2}){verdict}\n",
                cue.cue,
                cue.seen(),
                cue.input,
                cue.output
            );
        }
        match c.seen() {
            Some(true) => out += "  the edit shows\n",
            Some(false) => {
                out += "  the edit does NOT show: no cue asked for moves half as far as asked\n"
            }
            None => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(smile: f32, frames: usize) -> VideoReading {
        let mut s = [0.0f32; 52];
        for k in slots("mouthSmile") {
            s[k] = smile;
        }
        VideoReading {
            frames: vec![Some(s); frames],
        }
    }

    #[test]
    fn a_change_counts_as_seen_when_half_of_it_shows() {
        let (input, output) = (reading(0.1, 10), reading(0.4, 10));
        let asked = |big: f32| {
            move |_| {
                let mut t = vec![0.0; 52];
                for k in slots("mouthSmile") {
                    t[k] = big;
                }
                Some((vec![0.0; 52], t))
            }
        };
        let seen = span("s".into(), (0, 10), &input, &output, &asked(0.5));
        let smile = &seen.cues[0];
        assert_eq!(smile.cue, "mouthSmile");
        assert!((smile.seen() - 0.3).abs() < 1e-6);
        assert_eq!(smile.shows(), Some(true));
        assert_eq!(seen.seen(), Some(true));
        let unseen = span("s".into(), (0, 10), &input, &output, &asked(0.8));
        assert_eq!(unseen.seen(), Some(false));
        assert!(report(&[unseen]).contains("NOT SEEN"));
        let plain = span("s".into(), (0, 10), &input, &output, &|_| None);
        assert_eq!(plain.seen(), None);
    }
}
