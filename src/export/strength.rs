//! Per-person strength calibration, by analysis through synthesis: before an export, a few
//! frames of each segment are composited with the transformed weights and read back by the
//! project's tracker and MediaPipe's blendshape network, and the mapping's change of each main
//! cue is raised (within [`GAIN`]) until the read-back change reaches the posed strength of the
//! change ([`posed_change_between`]: the target's posed change over neutral less the source's,
//! so an edit to neutral takes a posed expression away): intensity 1 then means at least a posed
//! expression on this face, whatever the face's proportions, the rig's reach and the compositing
//! lose on it, and intensity 0.5 half of it. A cue whose read-back does not answer a raised gain
//! keeps the gain before (a change the face reader cannot see is not pushed further), and one
//! whose whole calibration is not seen at the strengths finally kept (the cues' levers act on
//! each other's readings) is taken back to the mapping's own change. A smile or a brow raise
//! the source holds beyond the target's posed one ([`posed_smile`], [`posed_brows`]) is taken
//! down to it. The result
//! is kept in the project ([`SegmentStrength`]) and applied by the transformation, so preview and
//! export agree.

use std::sync::Mutex;

use anyhow::Context;
use image::RgbImage;
use rayon::prelude::*;

use super::readback::cue_of;
use crate::composite::FaceCompositor;
use crate::face::blendshapes::BlendshapeNet;
use crate::face::check::reindex;
use crate::fit::Presence;
use crate::mapping::posed::{posed_brows, posed_change_between, posed_smile};
use crate::mapping::{Expression, ModelSet};
use crate::project::Project;
use crate::project::strength::{CueStrength, SegmentStrength, SlotStrength, tracked_fingerprint};
use crate::track::{FaceTracker, TrackerSettings};
use crate::transform::{Transformer, present_weights, segment_source};

/// Frames of a segment composited and read back (evenly spread over its tracked frames).
pub const SAMPLES: usize = 16;

/// The least and the largest factor on a cue's change: the calibration strengthens an edit that
/// reads weaker than posed and never weakens one (the 16 frames' read-back runs up to a fifth
/// above the whole clip's, and an edit already at posed strength reads as meant); at three times
/// the bundled disgusted model's upper-lip raise the nose and lip folded on d20.
pub const GAIN: (f32, f32) = (1.0, 2.0);

/// Rounds of updating the gains (each followed by a read-back).
pub const ROUNDS: usize = 3;

/// A round changes a gain by at most this factor.
const STEP: f32 = 2.0;

/// A cue within this share of its goal is calibrated.
const CLOSE: f32 = 0.1;

/// The largest constant change added to a cue the mapping does not move (weight units).
pub const OFFSET: f32 = 0.3;

/// The largest constant change added to the raised upper lip (weight units): a posed smile's
/// AU 10, which shows the upper teeth (the compositor uncovers them under a lip raised above
/// the incisors' edge). At 0.3 a smile's lip read +0.12…+0.14 on d20 and d12 against the posed
/// +0.38…+0.47; at 0.6 the nostrils narrow as they do in a real smile (W009's posed happy
/// clip), and every happy edit of the dev clips stopped there, d20's whole clip at +0.24; at
/// 0.8 W009 / d20 / d12 read +0.43 / +0.31 / +0.36 (the lip thinner over more of the upper
/// teeth, no fold, looked at). A jaw offset of 0.6 gaped the mouth of d20's angry edit, and of
/// 0.45 made d20's and d12's angry edits read more surprised: every other cue but the lids
/// stays at [`OFFSET`].
pub const UPPER_LIP_OFFSET: f32 = 0.8;

/// The largest constant change added to the lower lids' raise (eyeSquint, weight units): at
/// 0.3 the sad edits' lids read +0.04…+0.12 against a posed sad face's +0.32…+0.42, at 0.6
/// +0.17…+0.20, at 0.8 W009's +0.23 (her close-up looked at: narrowed lids, the irises showing,
/// no doubled lid).
pub const LID_OFFSET: f32 = 0.8;

/// The largest constant change added to `cue`.
pub fn offset_cap(cue: &str) -> f32 {
    match cue {
        "mouthUpperUp" => UPPER_LIP_OFFSET,
        "eyeSquint" => LID_OFFSET,
        _ => OFFSET,
    }
}

/// The most one round changes a constant change by (weight units).
const OFFSET_STEP: f32 = 0.3;

/// The largest constant change taken away from such a cue (weight units): all of it, since the
/// weights stay at or above 0 — an edit to neutral may lower a held upper-lip raise to the
/// estimated neutral face's, whereas a raise added beyond [`OFFSET`] flattens the nostrils.
pub const OFFSET_TAKEN: f32 = 1.0;

/// A raised gain must move the read-back at least this much toward the goal to be kept, at its
/// step and at the end.
const ANSWER: f32 = 0.02;

/// The mapping must move a cue at least this much (mean, weight units) toward its goal for
/// the cue to be scaled: a change the model does not make cannot be strengthened.
const MOVED: f32 = 0.02;

/// One frame to calibrate on: its number, its image and the network's reading of it.
struct Sample {
    index: usize,
    image: RgbImage,
    reading: [f32; 52],
}

/// The trackers free for the parallel read-backs (one is made when none is free) and the
/// network.
struct Readers {
    free: Mutex<Vec<FaceTracker>>,
    net: BlendshapeNet,
}

impl Readers {
    fn new() -> anyhow::Result<Self> {
        Ok(Readers {
            free: Mutex::new(Vec::new()),
            net: BlendshapeNet::load().map_err(anyhow::Error::msg)?,
        })
    }

    /// Reads a face image with the network: the 52 scores in ARKit order, none without a face.
    fn read(&self, image: &RgbImage) -> anyhow::Result<Option<[f32; 52]>> {
        let free = self.free.lock().ok().and_then(|mut f| f.pop());
        let mut tracker = match free {
            Some(t) => t,
            None => FaceTracker::new(TrackerSettings::default())?,
        };
        let reading = read(&mut tracker, &self.net, image);
        if let Ok(mut f) = self.free.lock() {
            f.push(tracker);
        }
        reading
    }
}

/// Reads a face image with the network: the 52 scores in ARKit order, none without a face.
fn read(
    tracker: &mut FaceTracker,
    net: &BlendshapeNet,
    image: &RgbImage,
) -> anyhow::Result<Option<[f32; 52]>> {
    // Detected, then tracked again from its own landmarks' ROI, as a video's frame is (from the
    // frame before's): the reading is the one the read-back of the whole video gives.
    tracker.reset();
    let Some(found) = tracker.track(image)? else {
        return Ok(None);
    };
    tracker.resume(&found.points, true);
    let Some(face) = tracker.track(image)? else {
        return Ok(None);
    };
    if face.points.len() < 478 {
        return Ok(None);
    }
    let raw = net
        .scores_for_landmarks(&face.points)
        .map_err(anyhow::Error::msg)?;
    Ok(Some(reindex(&raw)))
}

/// Calibrates every segment of `project` that has no current calibration and whose change
/// has a posed reference (between neutral and expressions with one, `posed_change_between`),
/// adding the results to `project.strength`; `decode` gives a frame's image. Returns the
/// segments calibrated now (numbers from 0). The caller recomputes the transformation and saves the project.
pub fn calibrate(
    project: &mut Project,
    models: &ModelSet,
    compositor: &FaceCompositor,
    decode: &mut dyn FnMut(usize) -> anyhow::Result<RgbImage>,
) -> anyhow::Result<Vec<usize>> {
    let Some(perf) = project.performance.as_ref() else {
        return Ok(Vec::new());
    };
    let tracked = tracked_fingerprint(perf);
    // The trackers and the network are loaded for the first segment that needs them (an export
    // whose calibrations are all cached loads nothing).
    let mut lazy: Option<Readers> = None;
    let transformer = Transformer::new(&perf.identity, &project.transform);
    let present = present_weights(project);
    let mut done = Vec::new();
    let mut found = Vec::new();
    for (number, segment) in project.segments.iter().enumerate() {
        let Ok(target) = segment.expression.parse::<Expression>() else {
            continue;
        };
        let Some(source) = segment_source(project, models, number)? else {
            continue;
        };
        let goals = posed_change_between(source, target);
        let span = (segment.start, segment.end);
        if goals.is_empty()
            || project
                .strength
                .iter()
                .any(|s| s.matches(span, &segment.expression, source.name(), &tracked))
        {
            continue;
        }
        let route = models
            .route(source, target)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("segment {}", number + 1))?;
        // The calibration is of intensity 1, without eases.
        let mut full = segment.clone();
        full.intensity = 1.0;
        full.ease_in = 0;
        full.ease_out = 0;
        let frames: Vec<usize> = (segment.start..segment.end.min(perf.frames.len()))
            .filter(|&i| {
                perf.frames[i].presence == Presence::Tracked && perf.frames[i].pose.is_some()
            })
            .collect();
        if lazy.is_none() {
            lazy = Some(Readers::new()?);
        }
        let Some(readers) = lazy.as_ref() else {
            continue;
        };
        let count = SAMPLES.min(frames.len());
        let images = (0..count)
            .map(|k| {
                let index = frames[(k * frames.len() + frames.len() / 2) / count];
                let image = decode(index).with_context(|| format!("decoding frame {index}"))?;
                Ok((index, image))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let samples: Vec<Sample> = images
            .into_par_iter()
            .map(|(index, image)| {
                Ok(readers.read(&image)?.map(|reading| Sample {
                    index,
                    image,
                    reading,
                }))
            })
            .collect::<anyhow::Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        if samples.is_empty() {
            continue;
        }
        let mut goals = goals;
        for (cue, goal) in held(target, &goals, &samples) {
            match goals.iter_mut().find(|(c, _)| *c == cue) {
                Some(own) => own.1 = goal,
                None => goals.push((cue, goal)),
            }
        }
        let mut cues: Vec<CueStrength> = goals
            .iter()
            .map(|&(cue, goal)| CueStrength {
                cue: cue.to_string(),
                gain: 1.0,
                offset: 0.0,
                goal,
                seen_before: 0.0,
                seen_after: 0.0,
            })
            .collect();
        // The samples composited at the cues' strengths and read back: per cue, the mean
        // change asked for and the mean change seen.
        let read_at = |cues: &[CueStrength]| {
            let strength = slot_strength(cues);
            read_round(
                &samples,
                &|s: &Sample| {
                    let f = &perf.frames[s.index];
                    let solved = transformer.segment_part(
                        &full,
                        &route,
                        &present,
                        s.index..s.index + 1,
                        &strength,
                    )?;
                    let (Some((_, out)), Some(pose)) = (solved.into_iter().next(), f.pose.as_ref())
                    else {
                        return Ok(None);
                    };
                    let mut image = s.image.clone();
                    compositor.compose(&mut image, pose, &f.weights, &out, f.irises_px.as_ref());
                    Ok(readers.read(&image)?.map(|r| (f.weights.clone(), out, r)))
                },
                cues,
            )
        };
        let mut levers: Vec<Lever> = Vec::new();
        // Whether the cues' last readings were taken at strengths since taken back.
        let mut stale = false;
        for round in 0..=ROUNDS {
            let (asked, seen) = read_at(&cues)?;
            tracing::debug!(
                "calibration round {round}: {:?}",
                cues.iter()
                    .zip(&seen)
                    .map(|(c, s)| format!("{} ×{:.2} {:+.2}: {:+.3}", c.cue, c.gain, c.offset, s))
                    .collect::<Vec<_>>()
            );
            if round == 0 {
                for (cue, &seen) in cues.iter_mut().zip(&seen) {
                    (cue.seen_before, cue.seen_after) = (seen, seen);
                }
                // The mapping's own change is raised where it moves the cue toward the goal (far
                // enough for the largest gain to reach it); a constant change is added to a cue
                // it leaves (nearly) alone (a posed smile's raised upper lip) or lowers where the
                // posed face raises it (the bundled sad model opens d20's and d12's lids a little,
                // where a posed sad face narrows them: eyeSquint +0.32…+0.42); a cue it raises
                // where the posed face lowers it is its own and stays (the fear model's lid
                // tightener: taken away, W009 → fearful read surprised on 7 of 10 frames, 6
                // with it).
                let mut moves = asked.iter();
                levers = Vec::new();
                cues.retain(|cue| {
                    let lever = Lever::for_cue(cue, *moves.next().unwrap_or(&0.0));
                    levers.extend(lever);
                    lever.is_some()
                });
            } else {
                set_seen(&mut cues, &seen);
                // A step taken back leaves every cue's reading from strengths no longer in use.
                stale = false;
                for (cue, lever) in cues.iter_mut().zip(&mut levers) {
                    stale |= lever.answer(cue);
                }
            }
            if round == ROUNDS || cues.iter().zip(&levers).all(|(c, l)| l.done(c)) {
                break;
            }
            for (cue, lever) in cues.iter_mut().zip(&mut levers) {
                lever.step(cue);
            }
        }
        // The readings at the strengths kept; a lever whose whole change is not seen at least
        // [`ANSWER`] toward the goal there (another cue's lever may have taken its effect) is
        // taken back, and the cues read once more.
        if stale {
            let (_, seen) = read_at(&cues)?;
            set_seen(&mut cues, &seen);
        }
        let mut unseen = false;
        for (cue, lever) in cues.iter_mut().zip(&mut levers) {
            unseen |= lever.unseen_taken_back(cue);
        }
        if unseen {
            let (_, seen) = read_at(&cues)?;
            set_seen(&mut cues, &seen);
        }
        found.push(SegmentStrength {
            start: segment.start,
            end: segment.end,
            expression: segment.expression.clone(),
            source: source.name().to_string(),
            tracked: tracked.clone(),
            frames: samples.len(),
            cues,
        });
        done.push(number);
    }
    for s in found {
        project
            .strength
            .retain(|old| (old.start, old.end) != (s.start, s.end));
        project.strength.push(s);
    }
    Ok(done)
}

/// A source holding a smile or a brow raise at least this much (read-back, mean of the
/// calibration frames) beyond the target's posed level ([`posed_smile`], [`posed_brows`]) has
/// it taken away.
pub const HELD: f32 = 0.05;

/// The goals that take what the source holds beyond the target's posed levels away (`(cue,
/// −excess)`): each added where `goals` have none of their own for the cue, and in place of
/// their own where that takes less away (an edit away from happy takes a posed smile's change,
/// which leaves a broader smile half held: the bundled astronaut's 0.90).
fn held(
    target: Expression,
    goals: &[(&'static str, f32)],
    samples: &[Sample],
) -> Vec<(&'static str, f32)> {
    if samples.is_empty() {
        return Vec::new();
    }
    let smile = posed_smile(target).map(|level| ("mouthSmile", level));
    smile
        .iter()
        .chain(posed_brows(target))
        .filter_map(|&(cue, level)| {
            let held =
                samples.iter().map(|s| cue_of(cue, &s.reading)).sum::<f32>() / samples.len() as f32;
            let goal = level - held;
            let own = goals.iter().find(|(c, _)| *c == cue).map(|g| g.1);
            (held - level >= HELD && own.is_none_or(|g| goal < g)).then_some((cue, goal))
        })
        .collect()
}

/// How the calibration moves one cue: its gain on the mapping's change, or a constant change
/// added to it, by secant steps on the read-back (the first step assumes the read-back
/// proportional to the gain, or moving one for one with the offset, since the rig is calibrated
/// against the same network).
#[derive(Clone, Copy, Debug)]
struct Lever {
    offset: bool,
    /// The largest constant change an offset lever adds.
    cap: f32,
    /// The lever's value and the read-back there, before the last step.
    before: (f32, f32),
    /// The lever's value now.
    at: f32,
    /// The latest value whose read-back fell short of the goal, and the latest that went past
    /// it, with their read-backs: once the goal is bracketed, a step interpolates between them.
    short: Option<(f32, f32)>,
    past: Option<(f32, f32)>,
    /// No further step: the read-back did not answer the last one.
    settled: bool,
}

impl Lever {
    fn new(offset: bool, at: f32, seen: f32) -> Self {
        Lever {
            offset,
            cap: OFFSET,
            before: (at, seen),
            at,
            short: None,
            past: None,
            settled: false,
        }
    }

    /// The lever for a cue whose mapping changes it by `asked` (mean, weight units): a gain
    /// where the change goes toward the goal far enough for the largest gain to reach it, an
    /// added change where it is small or goes down against a raised goal, none where it goes up
    /// against a lowered goal.
    fn for_cue(cue: &CueStrength, asked: f32) -> Option<Self> {
        let toward = asked * cue.goal.signum();
        if toward >= MOVED.max(cue.goal.abs() / GAIN.1) {
            Some(Lever::new(false, 1.0, cue.seen_before))
        } else if toward > -MOVED || cue.goal > 0.0 {
            Some(Lever::new(true, 0.0, cue.seen_before).capped(offset_cap(&cue.cue)))
        } else {
            None
        }
    }

    /// The lever with an added constant change of at most `cap`.
    fn capped(self, cap: f32) -> Self {
        Lever { cap, ..self }
    }

    /// The lever's bounds, in the goal's direction for an offset.
    fn bounds(&self, goal: f32) -> (f32, f32) {
        match (self.offset, goal >= 0.0) {
            (false, _) => GAIN,
            (true, true) => (0.0, self.cap),
            (true, false) => (-OFFSET_TAKEN, 0.0),
        }
    }

    /// Whether the cue needs no further step: within [`CLOSE`] of its goal, settled, or at the
    /// bound it would move past.
    fn done(&self, cue: &CueStrength) -> bool {
        let short = (cue.goal - cue.seen_after) * cue.goal.signum();
        let (lo, hi) = self.bounds(cue.goal);
        let way = self.direction(cue.goal) * short.signum();
        self.settled
            || short.abs() <= CLOSE * cue.goal.abs()
            || (way > 0.0 && self.at >= hi)
            || (way < 0.0 && self.at <= lo)
    }

    /// After a read-back: a step that did not move the read-back at least [`ANSWER`] toward the
    /// goal is taken back, and the lever settles; says whether it was.
    fn answer(&mut self, cue: &mut CueStrength) -> bool {
        let (at, seen) = self.before;
        if self.at == at {
            return false;
        }
        let strengthened = (self.at - at) * self.direction(cue.goal) > 0.0;
        if strengthened && (cue.seen_after - seen) * cue.goal.signum() < ANSWER {
            self.at = at;
            cue.seen_after = seen;
            self.settled = true;
            self.apply(cue);
            return true;
        }
        false
    }

    /// The lever's value that leaves the mapping's change as it is.
    fn initial(&self) -> f32 {
        if self.offset { 0.0 } else { 1.0 }
    }

    /// Takes the lever back to [`Lever::initial`] where it strengthens the cue but the cue's
    /// reading is not [`ANSWER`] nearer the goal than before calibration; says whether it did.
    fn unseen_taken_back(&mut self, cue: &mut CueStrength) -> bool {
        let strengthened = (self.at - self.initial()) * self.direction(cue.goal) > 0.0;
        if strengthened && (cue.seen_after - cue.seen_before) * cue.goal.signum() < ANSWER {
            self.at = self.initial();
            self.settled = true;
            self.apply(cue);
            return true;
        }
        false
    }

    /// +1 where a larger value strengthens the cue toward its goal, −1 where a smaller one does.
    fn direction(&self, goal: f32) -> f32 {
        if self.offset { goal.signum() } else { 1.0 }
    }

    /// One step toward the goal.
    fn step(&mut self, cue: &mut CueStrength) {
        if self.done(cue) {
            return;
        }
        let (at, seen) = self.before;
        let here = (self.at, cue.seen_after);
        if (cue.goal - cue.seen_after) * cue.goal.signum() > 0.0 {
            self.short = Some(here);
        } else {
            self.past = Some(here);
        }
        // The read-back's change per unit of the lever, from the point it is taken from: between
        // the two sides of the goal once both were read (the network answers a gain less and
        // less as it grows, and a secant through the last two points, both past the goal, then
        // stepped far below it: W009 → angry's brows ×1.65 read +0.39, ×2 +0.45, ×1.15 +0.21
        // against the goal +0.31); else measured by the last step, else assumed.
        let (from, slope) = match (self.short, self.past) {
            (Some(a), Some(b)) if (b.0 - a.0).abs() > 1e-6 && (b.1 - a.1).abs() > 1e-4 => {
                (a, (b.1 - a.1) / (b.0 - a.0))
            }
            _ if self.at != at && (cue.seen_after - seen).abs() > 1e-4 => {
                (here, (cue.seen_after - seen) / (self.at - at))
            }
            _ if self.offset => (here, 1.0),
            _ => (here, cue.seen_after / self.at.max(1e-3)),
        };
        let wanted = if slope.abs() > 1e-4 {
            from.0 + (cue.goal - from.1) / slope
        } else {
            self.at + self.direction(cue.goal) * if self.offset { OFFSET_STEP } else { self.at }
        };
        let reach = if self.offset {
            (self.at - OFFSET_STEP, self.at + OFFSET_STEP)
        } else {
            (self.at / STEP, self.at * STEP)
        };
        let (lo, hi) = self.bounds(cue.goal);
        self.before = (self.at, cue.seen_after);
        self.at = wanted.clamp(reach.0, reach.1).clamp(lo, hi);
        self.apply(cue);
    }

    fn apply(&self, cue: &mut CueStrength) {
        if self.offset {
            cue.offset = self.at;
        } else {
            cue.gain = self.at;
        }
    }
}

/// Each cue's reading at the current strengths.
fn set_seen(cues: &mut [CueStrength], seen: &[f32]) {
    for (cue, &seen) in cues.iter_mut().zip(seen) {
        cue.seen_after = seen;
    }
}

/// Per ARKit slot, the gains and offsets of `cues` (1 and 0 elsewhere).
fn slot_strength(cues: &[CueStrength]) -> SlotStrength {
    SegmentStrength {
        start: 0,
        end: 0,
        expression: String::new(),
        source: String::new(),
        tracked: String::new(),
        frames: 0,
        cues: cues.to_vec(),
    }
    .slots()
}

/// One read-back of the samples: `edit` gives a sample's (tracked weights, target weights,
/// reading of the composited frame), none where it has no face; returns per cue the mean
/// change asked for and the mean change seen.
#[allow(clippy::type_complexity)]
fn read_round(
    samples: &[Sample],
    edit: &(dyn Fn(&Sample) -> anyhow::Result<Option<(Vec<f32>, Vec<f32>, [f32; 52])>> + Sync),
    cues: &[CueStrength],
) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
    let edits: Vec<_> = samples
        .par_iter()
        .map(|s| Ok(edit(s)?.map(|e| (s, e))))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let (mut asked, mut seen) = (vec![0.0f32; cues.len()], vec![0.0f32; cues.len()]);
    let mut read = 0usize;
    for (s, (source, target, reading)) in edits.into_iter().flatten() {
        read += 1;
        for (c, cue) in cues.iter().enumerate() {
            asked[c] += cue_of(&cue.cue, &target) - cue_of(&cue.cue, &source);
            seen[c] += cue_of(&cue.cue, &reading) - cue_of(&cue.cue, &s.reading);
        }
    }
    let n = read.max(1) as f32;
    Ok((
        asked.iter().map(|a| a / n).collect(),
        seen.iter().map(|a| a / n).collect(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A calibration frame read with `values` on the named shapes and none elsewhere.
    fn reading(values: &[(&str, f32)]) -> Sample {
        let mut reading = [0.0f32; 52];
        for &(name, v) in values {
            reading[crate::face::rig::index(name).unwrap()] = v;
        }
        Sample {
            index: 0,
            image: RgbImage::new(1, 1),
            reading,
        }
    }

    fn smiling(smile: f32) -> Sample {
        reading(&[("mouthSmileLeft", smile), ("mouthSmileRight", smile)])
    }

    /// The one held goal of `cue`, if any.
    fn held_goal(
        target: Expression,
        goals: &[(&'static str, f32)],
        samples: &[Sample],
        cue: &str,
    ) -> Option<f32> {
        let found: Vec<_> = held(target, goals, samples)
            .into_iter()
            .filter(|(c, _)| *c == cue)
            .collect();
        assert!(found.len() <= 1, "{found:?}");
        found.first().map(|g| g.1)
    }

    #[test]
    fn a_smile_held_beyond_the_targets_posed_one_is_taken_down_to_it() {
        let samples = [smiling(0.30), smiling(0.36)];
        let smile = |t, g: &[(&'static str, f32)], s: &[Sample]| held_goal(t, g, s, "mouthSmile");
        let sad = posed_change_between(Expression::Neutral, Expression::Sad);
        let goal = smile(Expression::Sad, &sad, &samples).unwrap();
        assert!((goal + 0.33).abs() < 1e-6, "goal {goal}");
        // Down to the target's own posed smile, not to none.
        let fear = posed_change_between(Expression::Neutral, Expression::Fearful);
        let goal = smile(Expression::Fearful, &fear, &samples).unwrap();
        assert!((goal + 0.11).abs() < 1e-6, "goal {goal}");
        // A smile within reach of the posed one and a happy target are left alone, and so are
        // goals with a smile of their own (an edit away from happy) that take more away.
        assert!(smile(Expression::Fearful, &fear, &[smiling(0.25)]).is_none());
        let happy = posed_change_between(Expression::Neutral, Expression::Happy);
        assert!(held(Expression::Happy, &happy, &samples).is_empty());
        let away = posed_change_between(Expression::Happy, Expression::Sad);
        assert!(smile(Expression::Sad, &away, &samples).is_none());
        assert!(held(Expression::Sad, &sad, &[]).is_empty());
        // A smile twice a posed one's change (the bundled astronaut's 0.90), edited back to
        // neutral: taken down to a neutral face's, beyond the posed change's −0.405.
        let removal = posed_change_between(Expression::Happy, Expression::Neutral);
        let broad = [smiling(0.88), smiling(0.92)];
        let goal = smile(Expression::Neutral, &removal, &broad).unwrap();
        assert!((goal + 0.89).abs() < 1e-6, "goal {goal}");
        assert!(smile(Expression::Neutral, &removal, &samples).is_none());
    }

    #[test]
    fn brows_resting_raised_are_lowered_for_a_target_whose_posed_face_holds_no_raise() {
        // W009's neutral speech: browInnerUp 0.32, browOuterUp 0.28.
        let high = [reading(&[
            ("browInnerUp", 0.32),
            ("browOuterUpLeft", 0.27),
            ("browOuterUpRight", 0.29),
        ])];
        let goal = |t, cue| held_goal(t, &posed_change_between(Expression::Neutral, t), &high, cue);
        // Anger takes both raises away, disgust the inner one and a little of the outer one,
        // sadness the outer one (its inner raise is its own goal, +0.18).
        assert!((goal(Expression::Angry, "browInnerUp").unwrap() + 0.31).abs() < 1e-6);
        assert!((goal(Expression::Angry, "browOuterUp").unwrap() + 0.27).abs() < 1e-6);
        assert!((goal(Expression::Disgusted, "browInnerUp").unwrap() + 0.31).abs() < 1e-6);
        assert!((goal(Expression::Disgusted, "browOuterUp").unwrap() + 0.06).abs() < 1e-6);
        assert!((goal(Expression::Sad, "browOuterUp").unwrap() + 0.24).abs() < 1e-6);
        assert!(goal(Expression::Sad, "browInnerUp").is_none());
        // Faces that raise their brows keep them, and so does an edit back to neutral.
        for t in [
            Expression::Happy,
            Expression::Surprised,
            Expression::Fearful,
            Expression::Neutral,
        ] {
            assert!(goal(t, "browInnerUp").is_none() && goal(t, "browOuterUp").is_none());
        }
        // Brows at rest (d20 reads 0.00–0.01) are left alone.
        let low = [reading(&[("browInnerUp", 0.01), ("browOuterUpLeft", 0.02)])];
        let angry = posed_change_between(Expression::Neutral, Expression::Angry);
        assert!(held(Expression::Angry, &angry, &low).is_empty());
    }

    fn cue(goal: f32, seen: f32) -> CueStrength {
        CueStrength {
            cue: "eyeSquint".to_string(),
            gain: 1.0,
            offset: 0.0,
            goal,
            seen_before: seen,
            seen_after: seen,
        }
    }

    #[test]
    fn a_lever_whose_change_is_not_seen_in_the_end_is_taken_back() {
        // The lid tightener's gain raised its reading by 0.023 when it was stepped, but the
        // upper lip's added raise took it back to +0.015 over the uncalibrated edit.
        let mut squint = cue(0.225, 0.141);
        let mut lever = Lever::for_cue(&squint, 0.2).unwrap();
        lever.at = 1.6;
        lever.apply(&mut squint);
        squint.seen_after = 0.156;
        assert!(lever.unseen_taken_back(&mut squint));
        assert_eq!((lever.at, squint.gain), (1.0, 1.0));
        // Seen: kept. A lowered goal's added change is seen when the reading falls.
        let mut seen = cue(0.225, 0.141);
        let mut lever = Lever::for_cue(&seen, 0.2).unwrap();
        lever.at = 1.6;
        lever.apply(&mut seen);
        seen.seen_after = 0.17;
        assert!(!lever.unseen_taken_back(&mut seen));
        assert_eq!(seen.gain, 1.6);
        let mut lowered = cue(-0.4, -0.05);
        let mut lever = Lever::for_cue(&lowered, 0.0).unwrap();
        lever.at = -0.5;
        lever.apply(&mut lowered);
        lowered.seen_after = -0.3;
        assert!(!lever.unseen_taken_back(&mut lowered));
        lowered.seen_after = -0.06;
        assert!(lever.unseen_taken_back(&mut lowered));
        assert_eq!(lowered.offset, 0.0);
    }

    #[test]
    fn a_cue_the_mapping_moves_against_a_raised_goal_gets_an_added_change() {
        let raised = cue(0.37, 0.05);
        assert!(!Lever::for_cue(&raised, 0.3).unwrap().offset);
        let against = Lever::for_cue(&raised, -0.1).unwrap();
        assert!(against.offset && against.cap == LID_OFFSET);
        assert!(Lever::for_cue(&raised, 0.0).unwrap().offset);
        // A lowered goal the mapping raises (fear's lid tightener) stays the mapping's own.
        let lowered = cue(-0.125, 0.09);
        assert!(Lever::for_cue(&lowered, 0.2).is_none());
        assert!(Lever::for_cue(&lowered, 0.0).unwrap().offset);
    }

    #[test]
    fn the_lids_and_the_upper_lip_may_be_added_more_than_other_cues() {
        assert_eq!(offset_cap("eyeSquint"), LID_OFFSET);
        assert_eq!(offset_cap("mouthUpperUp"), UPPER_LIP_OFFSET);
        assert_eq!(offset_cap("jawOpen"), OFFSET);
        let mut c = cue(0.37, 0.05);
        let mut lever = Lever::new(true, 0.0, c.seen_before).capped(offset_cap("eyeSquint"));
        for seen in [0.12, 0.18, 0.22] {
            lever.step(&mut c);
            c.seen_after = seen;
            lever.answer(&mut c);
        }
        assert!(c.offset <= LID_OFFSET + 1e-6 && c.offset > OFFSET, "{c:?}");
    }

    #[test]
    fn a_gain_gone_past_the_goal_steps_back_between_the_readings_on_both_sides() {
        // W009 → angry's brows as the calibration read them (gain, read-back): the network
        // answers the gain less and less as it grows.
        let measured = [
            (1.0, 0.054),
            (1.15, 0.21),
            (1.49, 0.323),
            (1.65, 0.392),
            (2.0, 0.45),
        ];
        let read = |g: f32| {
            let k = measured.windows(2).position(|w| g <= w[1].0).unwrap_or(3);
            let ((g0, r0), (g1, r1)) = (measured[k], measured[k + 1]);
            r0 + (r1 - r0) * (g - g0) / (g1 - g0)
        };
        let mut c = cue(0.31, read(1.0));
        let mut lever = Lever::new(false, 1.0, c.seen_before);
        let mut gains = Vec::new();
        for _ in 0..ROUNDS {
            lever.step(&mut c);
            c.seen_after = read(c.gain);
            lever.answer(&mut c);
            gains.push(c.gain);
        }
        // ×2 (past), ×1.65 (past), then between ×1 and ×1.65 — where a secant through the
        // last two readings, both past the goal, stepped to ×1.17 and read +0.22.
        assert!(
            (c.seen_after - c.goal).abs() <= CLOSE * c.goal,
            "gains {gains:?}, read {:.3}",
            c.seen_after
        );
    }
}
