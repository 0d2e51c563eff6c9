//! Expression transformation (paper §5, Eq. 6): for every frame of a timeline segment, the
//! tracked weights v are mapped to the target expression by the CycleGAN generator, averaged
//! over a window of 2k + 1 frames weighted by the target discriminator's confidence, and solved
//! for the weights v* that stay near that average while the key lip vertices stay where the
//! tracked expression put them (a box-constrained QP, [`qp`]). The segment's intensity and its
//! ease-in / ease-out envelope ([`timeline`]) decide how much of `v* − v` a frame gets; frames
//! outside segments keep their tracked weights.

pub mod qp;
pub mod timeline;

use rayon::prelude::*;
use sha2::{Digest, Sha256};

use crate::face::rig::{self, Rig};
use crate::face::topology::{
    INNER_LIP_LOWER, INNER_LIP_UPPER, OUTER_LIP_LOWER, OUTER_LIP_UPPER, Template,
};
use crate::fit::Presence;
use crate::mapping::{Expression, ModelSet, Route};
use crate::project::strength::{
    SegmentStrength, SlotStrength, hash_performance, tracked_fingerprint,
};
use crate::project::{
    LipTerm, Project, Segment, TransformSettings, TransformedCurves, check_segments,
};

pub use qp::{LipQp, QpError};

/// Why a project could not be transformed.
#[derive(Debug, thiserror::Error)]
pub enum TransformError {
    /// The project has not been tracked.
    #[error("the project has no tracking yet; run `moodshift track` first")]
    NotTracked,
    /// The timeline is not valid.
    #[error("{0}")]
    Segments(String),
    /// No model maps the segment's source to its target.
    #[error("segment {segment}: {message}")]
    Mapping {
        /// Segment number, from 1.
        segment: usize,
        /// What is missing.
        message: String,
    },
    /// The QP solver failed on a frame.
    #[error("frame {frame}: {source}")]
    Solver {
        /// The frame.
        frame: usize,
        /// The solver's failure.
        source: QpError,
    },
}

/// The rows B̄ of Eq. 6: for each key vertex its x, y and z, one column per weight (cm per unit
/// weight) of the subject's rig.
pub fn key_rows(rig: &Rig, key_vertices: &[usize]) -> Vec<Vec<f64>> {
    let mut rows = Vec::with_capacity(key_vertices.len() * 3);
    for &v in key_vertices {
        for c in 0..3 {
            rows.push(
                rig.deltas
                    .iter()
                    .map(|d| d.get(v).map_or(0.0, |p| f64::from(p[c])))
                    .collect(),
            );
        }
    }
    rows
}

/// Changes whenever the transformation itself changes what it makes of the same inputs, so
/// curves cached by an older build are made again.
const CURVES_REVISION: &str =
    "dear non-articulating shapes, lids kept open by a lift, smiles held down (2026-12-23)";

/// The fingerprint of everything the transformed curves depend on: the segments, the
/// transformation settings, the models and the tracked performance.
pub fn fingerprint(project: &Project, models: &ModelSet) -> String {
    let mut h = Sha256::new();
    h.update(CURVES_REVISION);
    h.update(ron::ser::to_string(&project.segments).unwrap_or_default());
    h.update(ron::ser::to_string(&project.transform).unwrap_or_default());
    h.update(ron::ser::to_string(&project.strength).unwrap_or_default());
    for m in models.models() {
        h.update(m.to_bytes());
    }
    if let Some(perf) = &project.performance {
        hash_performance(&mut h, perf);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The source expression of segment `number` (from 0): the one it names, or detected from its
/// tracked frames; none when the segment has no tracked frame.
pub fn segment_source(
    project: &Project,
    models: &ModelSet,
    number: usize,
) -> Result<Option<Expression>, TransformError> {
    let perf = project
        .performance
        .as_ref()
        .ok_or(TransformError::NotTracked)?;
    let segment = project
        .segments
        .get(number)
        .ok_or_else(|| TransformError::Segments(format!("there is no segment {}", number + 1)))?;
    let mapping_error = |message: String| TransformError::Mapping {
        segment: number + 1,
        message,
    };
    let tracked: Vec<Vec<f32>> = (segment.start..segment.end.min(perf.frames.len()))
        .filter(|&i| perf.frames[i].presence == Presence::Tracked)
        .map(|i| perf.frames[i].weights.clone())
        .collect();
    if tracked.is_empty() {
        return Ok(None);
    }
    match segment.source.as_deref() {
        Some(name) if name != "auto" => name.parse::<Expression>().map(Some),
        _ => models
            .detect(&tracked)
            .best()
            .map(Some)
            .ok_or_else(|| "no models to detect the source expression with".to_string()),
    }
    .map_err(mapping_error)
}

/// The weights the transformation gives each frame: the tracked ones where the face was found
/// or interpolated, empty where it is absent.
pub fn present_weights(project: &Project) -> Vec<Vec<f32>> {
    project.performance.as_ref().map_or_else(Vec::new, |perf| {
        perf.frames
            .iter()
            .map(|f| {
                if f.presence != Presence::Absent && f.weights.len() == 52 {
                    f.weights.clone()
                } else {
                    Vec::new()
                }
            })
            .collect()
    })
}

/// Transforms every segment of a tracked project with `models` and the project's settings.
pub fn transform(
    project: &Project,
    models: &ModelSet,
) -> Result<TransformedCurves, TransformError> {
    transform_with(project, models, &project.transform)
}

/// [`transform`] with other settings (window 0 and α 0 give the paper's per-frame "cg" curves,
/// window 0 alone its "lip+cg").
pub fn transform_with(
    project: &Project,
    models: &ModelSet,
    settings: &TransformSettings,
) -> Result<TransformedCurves, TransformError> {
    let perf = project
        .performance
        .as_ref()
        .ok_or(TransformError::NotTracked)?;
    check_segments(&project.segments, perf.frames.len()).map_err(TransformError::Segments)?;
    if let Some(&bad) = settings.key_vertices.iter().find(|&&v| v >= 468) {
        return Err(TransformError::Segments(format!(
            "key vertex {bad} is not a mesh vertex (0–467)"
        )));
    }
    let mut frames: Vec<Vec<f32>> = perf.frames.iter().map(|f| f.weights.clone()).collect();
    let mut sources = Vec::with_capacity(project.segments.len());
    if project.segments.is_empty() {
        return Ok(TransformedCurves {
            fingerprint: fingerprint(project, models),
            sources,
            frames,
        });
    }
    let transformer = Transformer::new(&perf.identity, settings);
    let present = present_weights(project);
    let tracked = tracked_fingerprint(perf);
    for (number, segment) in project.segments.iter().enumerate() {
        let target: Expression =
            segment
                .expression
                .parse()
                .map_err(|message| TransformError::Mapping {
                    segment: number + 1,
                    message,
                })?;
        let Some(source) = segment_source(project, models, number)? else {
            sources.push(String::new());
            continue;
        };
        sources.push(source.name().to_string());
        let route = models
            .route(source, target)
            .map_err(|message| TransformError::Mapping {
                segment: number + 1,
                message,
            })?;
        let strength = segment_strength(project, segment, source, &tracked);
        for (i, v) in transformer.segment(segment, &route, &present, &strength)? {
            frames[i] = v;
        }
    }
    Ok(TransformedCurves {
        fingerprint: fingerprint(project, models),
        sources,
        frames,
    })
}

/// The strength calibration of `segment` (from `source`) on this face when the project has a
/// current one (`tracked`: the performance's [`tracked_fingerprint`]), else none.
pub fn segment_strength(
    project: &Project,
    segment: &Segment,
    source: Expression,
    tracked: &str,
) -> SlotStrength {
    project
        .strength
        .iter()
        .find(|s| {
            s.matches(
                (segment.start, segment.end),
                &segment.expression,
                source.name(),
                tracked,
            )
        })
        .map_or_else(SlotStrength::none, SegmentStrength::slots)
}

/// Half-width (frames) of the window over which the articulation lip term averages the
/// expression's lip offset: about a second in all at 30 fps, longer than a syllable.
pub const OFFSET_HALF_WINDOW: usize = 15;

/// The share of a clip's frames whose inner-lip gap (13 over 14) is at most its "closed"
/// reading: the tracker's gap for this person's touching lips.
pub const CLOSED_SHARE: f64 = 0.1;

/// Openings (cm over the closed reading) from which the articulation term's change of the
/// opening ramps in, and from which it is given in full: a fitted gap this close to closed may
/// still be touching lips (on d20 the fit reads lips our tracker sees touching at up to 3 mm over
/// the closed reading), and an added opening would part them; a ramp this long adds the change
/// as a gain on the opening rather than a step (W009 → surprised: MediaPipe's lip motion r 0.957
/// against 0.879 over 3–8 mm).
pub const CLOSURE_RAMP_CM: (f64, f64) = (0.4, 1.5);

/// The articulation term may narrow the speech's opening to this fraction, never close it.
pub const NARROWEST_OPENING: f64 = 0.25;

/// Shapes that move the lips but do not articulate speech: the mouth corners' pulls, the
/// dimples, the cheeks and the nose. Under the articulation term they cost
/// [`NON_ARTICULATING_COST`] times as much to move away from the target, so the key vertices'
/// correction goes to the jaw and the lips' own raise, lowering, roll, press, pucker and funnel —
/// with equal costs the solver spread it over every shape and pulled a disgusted mouth's corners
/// into a smile and dimples that neither the speech nor the expression holds.
pub const NON_ARTICULATING: [&str; 17] = [
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthLeft",
    "mouthRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "mouthShrugUpper",
    "mouthShrugLower",
];

/// How much dearer a [`NON_ARTICULATING`] shape is to move than the others (articulation term).
/// At 30 W009 → disgusted reads happy on 1 of 10 frames (7 at 1); at 100 d20 → surprised's
/// mouth interior changed colour more from frame to frame than the source's (5.42 against 5.37).
pub const NON_ARTICULATING_COST: f64 = 30.0;

/// Eq. 6 for the key-vertex rows under the settings' lip term: the articulation term makes the
/// [`NON_ARTICULATING`] shapes dear and holds the [`HELD_SHAPES`] down.
pub fn lip_problem(rows: Vec<Vec<f64>>, settings: &TransformSettings) -> LipQp {
    let costs = shape_costs(settings.lip);
    match settings.lip {
        LipTerm::Paper => LipQp::with_costs(rows, settings.alpha, costs),
        LipTerm::Articulation => {
            let held = rig::ARKIT
                .iter()
                .enumerate()
                .filter(|(_, name)| HELD_SHAPES.contains(name))
                .map(|(i, _)| i)
                .collect();
            LipQp::held(rows, settings.alpha, costs, held, HELD_COST)
        }
    }
}

/// Shapes the articulation term's correction may not raise above both their source and their
/// target (priced [`HELD_COST`] there): the smile's corner pulls. Dear alone, they still rose
/// where the key vertices needed a correction the expression's own shapes could not give: the
/// disgusted model lowers d20's lower lip (mouthLowerDown 0.86), the term takes it back for the
/// speech, and smiles and dimples came up that neither the speech nor the expression holds
/// (read-back smile +0.37; face-api: happy on 7 of 10 frames, W009 on 4). Held down, d20 → and
/// W009 → disgusted read happy on 4 and 0 of 10 frames, d20 → fearful reads fearful on 7 (5),
/// and W009's happy → neutral P(happy) 0.31 → 0.28. Holding every non-articulating shape, or
/// holding them within [source, target] both ways, took the removal's smile back (P(happy) 0.44
/// and 0.47) and halved d20's fear (0.48 → 0.24–0.29).
pub const HELD_SHAPES: [&str; 4] = [
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
];

/// The price per squared unit of a [`HELD_SHAPES`] weight above both its source and its target
/// (ten times a dear shape's cost; at 100 W009 → disgusted read happy on 2 of 10 frames).
pub const HELD_COST: f64 = 300.0;

/// The cost of moving each weight away from its target under a lip term.
fn shape_costs(lip: LipTerm) -> Vec<f64> {
    rig::ARKIT
        .iter()
        .map(|name| match lip {
            LipTerm::Articulation if NON_ARTICULATING.contains(name) => NON_ARTICULATING_COST,
            _ => 1.0,
        })
        .collect()
}

/// Eq. 6 for one subject: the subject's key-vertex rows and the settings, ready to transform
/// segments.
pub struct Transformer {
    problem: LipQp,
    window: usize,
    lip: LipTerm,
    /// B̄ (rows × weights), for the articulation term's offsets.
    rows: Vec<Vec<f64>>,
    /// Rows of B̄ holding the y of the inner-lip centres 13 and 14 with their neutral heights,
    /// when both are key vertices.
    inner: Option<((usize, f64), (usize, f64))>,
    /// Per row of B̄: +1 for a y row of an upper-lip key vertex, −1 for a lower-lip one, else 0.
    sides: Vec<f64>,
    /// The lids' aperture per weight, for keeping blinks.
    lids: Option<LidRows>,
    /// Each eye's neutral lid aperture (cm), with [`LidRows`] the aperture at any weights.
    lid_neutral: [f64; 2],
}

impl Transformer {
    /// The transformer for a subject's neutral (the tracked identity) and settings.
    pub fn new(identity: &[[f32; 3]], settings: &TransformSettings) -> Self {
        let rig = Rig::for_subject(&Template::bundled(), identity);
        let rows = key_rows(&rig, &settings.key_vertices);
        let row_y = |v: usize| {
            settings
                .key_vertices
                .iter()
                .position(|&k| k == v)
                .map(|i| (3 * i + 1, f64::from(rig.neutral[v][1])))
        };
        let upper: Vec<usize> = [&INNER_LIP_UPPER[1..10], &OUTER_LIP_UPPER[1..10]].concat();
        let lower: Vec<usize> = [&INNER_LIP_LOWER[1..10], &OUTER_LIP_LOWER[1..10]].concat();
        let sides = settings
            .key_vertices
            .iter()
            .flat_map(|v| {
                let side = if upper.contains(v) {
                    1.0
                } else if lower.contains(v) {
                    -1.0
                } else {
                    0.0
                };
                [0.0, side, 0.0]
            })
            .collect();
        Transformer {
            problem: lip_problem(rows.clone(), settings),
            window: settings.window,
            lip: settings.lip,
            inner: row_y(13).zip(row_y(14)),
            sides,
            rows,
            lids: lid_rows(&rig),
            lid_neutral: lid_neutral(&rig),
        }
    }

    /// B̄ x.
    fn key_offsets(&self, x: &[f64]) -> Vec<f64> {
        self.rows
            .iter()
            .map(|r| r.iter().zip(x).map(|(a, b)| a * b).sum())
            .collect()
    }

    /// The source's inner-lip gap (cm, 13 over 14) at weights `v`; none without those keys.
    fn inner_gap(&self, v: &[f32]) -> Option<f64> {
        let ((up, up0), (low, low0)) = self.inner?;
        let height = |row: usize, rest: f64| {
            rest + self.rows[row]
                .iter()
                .zip(v)
                .map(|(a, &b)| a * f64::from(b.clamp(0.0, 1.0)))
                .sum::<f64>()
        };
        Some(height(up, up0) - height(low, low0))
    }

    /// The clip's closed reading: the gap at or below which [`CLOSED_SHARE`] of its frames with
    /// a face lie (`weights[i]` empty where frame i has none).
    fn closed_gap(&self, weights: &[Vec<f32>]) -> Option<f64> {
        let mut gaps: Vec<f64> = weights
            .iter()
            .filter(|w| !w.is_empty())
            .filter_map(|w| self.inner_gap(w))
            .collect();
        if gaps.is_empty() {
            return None;
        }
        gaps.sort_by(f64::total_cmp);
        Some(gaps[((gaps.len() - 1) as f64 * CLOSED_SHARE).round() as usize])
    }

    /// The output weights of every frame of `segment` with a face (`weights[i]` empty where
    /// frame i has none), mapped along `route`, the mapping's change calibrated by `strength`
    /// (the segment's strength on this face, [`segment_strength`]).
    pub fn segment(
        &self,
        segment: &Segment,
        route: &Route<'_>,
        weights: &[Vec<f32>],
        strength: &SlotStrength,
    ) -> Result<Vec<(usize, Vec<f32>)>, TransformError> {
        self.segment_part(
            segment,
            route,
            weights,
            segment.start..segment.end,
            strength,
        )
    }

    /// [`Transformer::segment`] for the frames of `part` only (an interactive preview solves
    /// the frame on screen): each gets exactly what the whole segment would give it, since
    /// only its window's frames are mapped.
    pub fn segment_part(
        &self,
        segment: &Segment,
        route: &Route<'_>,
        weights: &[Vec<f32>],
        part: std::ops::Range<usize>,
        strength: &SlotStrength,
    ) -> Result<Vec<(usize, Vec<f32>)>, TransformError> {
        let k = self.window;
        let reach = match self.lip {
            LipTerm::Paper => k,
            LipTerm::Articulation => k.max(OFFSET_HALF_WINDOW),
        };
        let first = segment.start.max(part.start.saturating_sub(reach));
        let last = segment
            .end
            .min(weights.len())
            .min(part.end.saturating_add(reach));
        let frames: Vec<usize> = (first..last).filter(|&i| !weights[i].is_empty()).collect();
        let closed = match self.lip {
            LipTerm::Paper => None,
            LipTerm::Articulation => self.closed_gap(weights),
        };
        // G(v) and D(G(v)) once per frame, and the key vertices' move B̄(G(v) − v).
        let mapped: Vec<(usize, Vec<f32>, f32, Vec<f64>)> = frames
            .par_iter()
            .map(|&i| {
                let g = route.map(&weights[i]);
                let w = route.target_score(&g);
                let g = strength.apply(&weights[i], &g);
                let change: Vec<f64> = g
                    .iter()
                    .zip(&weights[i])
                    .map(|(a, b)| f64::from(a - b))
                    .collect();
                (i, g, w, self.key_offsets(&change))
            })
            .collect();
        let at = |i: usize| mapped.binary_search_by_key(&i, |m| m.0).ok();
        // Frames i − h … i + h inside the segment and inside the run of frames with a face.
        let around = |n: usize, h: usize| {
            let i = mapped[n].0;
            let mut window = vec![n];
            for step in 1..=h {
                match i.checked_sub(step).and_then(at) {
                    Some(m) => window.push(m),
                    None => break,
                }
            }
            for step in 1..=h {
                match at(i + step) {
                    Some(m) => window.push(m),
                    None => break,
                }
            }
            window
        };
        mapped
            .par_iter()
            .enumerate()
            .filter(|(_, (i, _, _, _))| part.contains(i))
            .map(|(n, (i, _, _, _))| {
                let i = *i;
                let v: Vec<f64> = weights[i].iter().map(|&x| f64::from(x)).collect();
                let window = around(n, k);
                let total: f64 = window.iter().map(|&m| f64::from(mapped[m].2)).sum();
                let mut a = vec![0.0f64; v.len()];
                for &m in &window {
                    // Uniform weights when the discriminator rejects every frame of the window.
                    let w = if total > 1e-12 {
                        f64::from(mapped[m].2) / total
                    } else {
                        1.0 / window.len() as f64
                    };
                    for (x, g) in a.iter_mut().zip(&mapped[m].1) {
                        *x += w * f64::from(*g);
                    }
                }
                let offset = match self.lip {
                    LipTerm::Paper => vec![0.0; self.rows.len()],
                    LipTerm::Articulation => {
                        self.steady_offset(&mapped, &around(n, OFFSET_HALF_WINDOW), weights, closed)
                    }
                };
                let solved = self
                    .problem
                    .solve_offset(&a, &v, &offset)
                    .map_err(|source| TransformError::Solver { frame: i, source })?;
                let mut solved = solved;
                if let Some(lids) = &self.lids {
                    keep_blinks(lids, &v, &mut solved);
                    keep_lids_open(lids, self.lid_neutral, &v, &mut solved);
                }
                let e = timeline::envelope(segment, i);
                let out = v
                    .iter()
                    .zip(&solved)
                    .map(|(&x, &s)| (x + e * (s - x)) as f32)
                    .collect();
                Ok((i, out))
            })
            .collect()
    }
}

impl Transformer {
    /// The articulation term's offset for a frame (`window[0]` of `mapped`): the expression's
    /// move of the key vertices averaged over `window` (so it carries the expression, not the
    /// speech), except for the lips' opening: the expression's mean change of the inner-lip gap
    /// is given to the frames whose lips are apart and not to those near the clip's `closed`
    /// reading, so the output opens and closes with the source — a closure stays closed — and
    /// opens by the expression's amount while it speaks.
    fn steady_offset(
        &self,
        mapped: &[(usize, Vec<f32>, f32, Vec<f64>)],
        window: &[usize],
        weights: &[Vec<f32>],
        closed: Option<f64>,
    ) -> Vec<f64> {
        let mut offset = vec![0.0; self.rows.len()];
        for &m in window {
            for (o, d) in offset.iter_mut().zip(&mapped[m].3) {
                *o += d / window.len() as f64;
            }
        }
        let (Some(((up, _), (low, _))), Some(closed)) = (self.inner, closed) else {
            return offset;
        };
        let gap_over = |m: usize| {
            self.inner_gap(&weights[mapped[m].0])
                .map_or(0.0, |g| (g - closed).max(0.0))
        };
        let change = offset[up] - offset[low];
        // The expression's change of the opening, given in full to frames clearly open, none to
        // frames within the fit's noise of the closed reading, and never narrowing an opening
        // below NARROWEST_OPENING of it.
        let over = gap_over(window[0]);
        let t =
            ((over - CLOSURE_RAMP_CM.0) / (CLOSURE_RAMP_CM.1 - CLOSURE_RAMP_CM.0)).clamp(0.0, 1.0);
        let wanted = (change * t * t * (3.0 - 2.0 * t)).max(-(1.0 - NARROWEST_OPENING) * over);
        // The lower lip (with the jaw) gives way: the upper lip rides on the skull, and closed
        // lips cannot drop with a jaw that stays up.
        for (o, side) in offset.iter_mut().zip(&self.sides) {
            if *side < 0.0 {
                *o -= wanted - change;
            }
        }
        offset
    }
}

/// Source eyeBlink weights from which a blink counts as one (the lids closing), and from which
/// the eye counts as shut.
pub const BLINK: (f64, f64) = (0.3, 0.6);

/// Per eye (subject's left, right): its eyeBlink slot and the lid aperture's change per unit of
/// each weight (upper minus lower lid mid-point height, 386 − 374 and 159 − 145, cm).
type LidRows = [(usize, Vec<f64>); 2];

/// An expression may narrow an open eye to this share of the source's lid aperture on the rig,
/// no further. Real posed faces keep most of theirs: W009's posed sad, angry, disgusted and
/// happy clips (MEAD) hold 0.84–1.05 of her neutral speech's aperture on average and at least
/// 0.70 on nine frames in ten (MediaPipe's Face Landmarker, lid mid-points over the eye corners'
/// distance), where our edits of d20 held a third of his: slits under the lowered brows. The
/// image narrows more than the rig where the fitted lids sit outside the visible opening (the
/// eye layer's lid bands follow the lids; d20 → sad: 0.69 of the rig's aperture, 0.35 of the
/// image's); at 0.7 d20 → sad keeps 0.51 of his, W009 → sad 0.82 (her posed sad 0.84); at 0.8
/// W009's sad read sad on 5 of 10 frames instead of 7.
pub const NARROWEST_LIDS: f64 = 0.7;

/// The lid shapes that give back an eye's narrowing below [`NARROWEST_LIDS`], first to last;
/// between the blink and the squint the upper lid is lifted ([`LID_LIFT`]).
const NARROWING_LIDS: [&str; 3] = ["eyeBlink", "eyeSquint", "cheekSquint"];

/// The most eyeWide (weight) that lifts the upper lid of an eye the expression narrows below
/// [`NARROWEST_LIDS`], so that its squint keeps the lower lid's raise: a real squint raises the
/// lower lid and the cheek and keeps most of the aperture (W009's posed sad reads eyeSquint +0.40
/// at 0.84 of her neutral aperture), where the rig's squint also lowers the upper lid, and giving
/// the squint back took the cue with it. With the lift W009 → sad reads eyeSquint +0.22 (+0.18
/// without; P(sad) 0.65 → 0.70), d20 → sad +0.15 (+0.12), d20 → happy +0.13 (+0.08); the lift
/// used averages 0.09 on W009 → sad, at most 0.15, and the eyeWide read-back does not move.
pub const LID_LIFT: f64 = 0.5;
/// Each eye's lid aperture on the rig's neutral (cm; the mid-points of [`LidRows`]).
fn lid_neutral(rig: &Rig) -> [f64; 2] {
    [(386, 374), (159, 145)]
        .map(|(upper, lower)| f64::from(rig.neutral[upper][1] - rig.neutral[lower][1]))
}

/// The lid aperture of a rig eye (cm): `neutral` plus each weight's change.
fn aperture(neutral: f64, rows: &[f64], w: &[f64]) -> f64 {
    neutral + rows.iter().zip(w).map(|(a, x)| a * x).sum::<f64>()
}

/// An open eye stays open: where the expression narrows a source eye's lid aperture below
/// [`NARROWEST_LIDS`] of the source's, its blink gives back its narrowing, the upper lid is
/// lifted ([`LID_LIFT`]), then its squint and cheek raise give back theirs, as far as that
/// reaches; the brows keep theirs. A closing source eye
/// (a blink, [`keep_blinks`]) is left to its blink.
fn keep_lids_open(lids: &LidRows, neutral: [f64; 2], source: &[f64], out: &mut [f64]) {
    for ((side, (blink, rows)), neutral) in ["Left", "Right"].into_iter().zip(lids).zip(neutral) {
        if source.get(*blink).is_none_or(|&b| b >= BLINK.0) {
            continue;
        }
        let wanted = NARROWEST_LIDS * aperture(neutral, rows, source);
        let mut short = wanted - aperture(neutral, rows, out);
        let slot = |name: &str| rig::index(&format!("{name}{side}"));
        for (n, lid) in NARROWING_LIDS.into_iter().enumerate() {
            if n == 1
                && let Some(wide) = slot("eyeWide").filter(|&k| rows[k] > 0.0)
            {
                lift_lid(rows[wide], &mut out[wide], &mut short);
            }
            // Below rounding (a lift that made the shortfall up leaves ~1e-17 cm of it).
            if short <= 1e-12 {
                break;
            }
            let Some(k) = slot(lid) else {
                continue;
            };
            // What this shape's change over the source closes (its row is negative then).
            let narrowing = -rows[k] * (out[k] - source[k]);
            if narrowing <= 0.0 {
                continue;
            }
            let back = (short / narrowing).min(1.0);
            out[k] -= back * (out[k] - source[k]);
            short -= back * narrowing;
        }
    }
}

/// Raises an eyeWide weight `wide` (opening `opens` cm per unit) towards [`LID_LIFT`] to make
/// up the aperture an eye is `short` of, and takes what it made up off `short`.
fn lift_lid(opens: f64, wide: &mut f64, short: &mut f64) {
    if *short <= 0.0 {
        return;
    }
    let add = (*short / opens).min((LID_LIFT - *wide).max(0.0));
    *wide += add;
    *short -= add * opens;
}

/// The rig's [`LidRows`]; none without an eyeBlink slot.
fn lid_rows(rig: &Rig) -> Option<LidRows> {
    let eye = |side: &str, upper: usize, lower: usize| -> Option<(usize, Vec<f64>)> {
        let blink = crate::face::rig::index(&format!("eyeBlink{side}"))?;
        let rows = rig
            .deltas
            .iter()
            .map(|d| f64::from(d[upper][1] - d[lower][1]))
            .collect();
        Some((blink, rows))
    };
    Some([eye("Left", 386, 374)?, eye("Right", 159, 145)?])
}

/// A blink in the source stays a blink: each eye's output eyeBlink is at least the source's, and
/// as the source's lids close, whatever the expression does to the lids (eyeWide, eyeSquint, the
/// brows lifting the upper lid) fades out: the lid shapes' change fades, and eyeBlink rises to
/// take back what the other shapes still open (a surprised target would otherwise hold the lids
/// open through the blink, and the compositor would stretch the shut lids' lashes over the
/// widened opening).
fn keep_blinks(lids: &LidRows, source: &[f64], out: &mut [f64]) {
    for (side, (blink, rows)) in ["Left", "Right"].into_iter().zip(lids) {
        let Some(&b) = source.get(*blink) else {
            continue;
        };
        let t = ((b - BLINK.0) / (BLINK.1 - BLINK.0)).clamp(0.0, 1.0);
        let closing = t * t * (3.0 - 2.0 * t);
        for lid in ["eyeWide", "eyeSquint"] {
            if let Some(k) = crate::face::rig::index(&format!("{lid}{side}"))
                && let Some(&w) = source.get(k)
            {
                out[k] = w + (1.0 - closing) * (out[k] - w);
            }
        }
        out[*blink] = out[*blink].max(b);
        let opened: f64 = rows
            .iter()
            .zip(source.iter().zip(out.iter()))
            .map(|(a, (s, o))| a * (o - s))
            .sum();
        let per_blink = rows[*blink];
        if opened > 0.0 && per_blink < 0.0 {
            out[*blink] = (out[*blink] + closing * opened / -per_blink).min(1.0);
        }
    }
}

/// The project's transformed curves: the cached ones when they are current, else computed now
/// and cached in `project` (the caller saves it). Returns whether they were computed.
pub fn ensure_transformed(
    project: &mut Project,
    models: &ModelSet,
) -> Result<bool, TransformError> {
    let current = fingerprint(project, models);
    if project
        .transformed
        .as_ref()
        .is_some_and(|t| t.fingerprint == current)
    {
        return Ok(false);
    }
    project.transformed = Some(transform(project, models)?);
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lid aperture of each eye (cm over the neutral's) at `w`.
    fn apertures(lids: &LidRows, w: &[f64]) -> [f64; 2] {
        lids.each_ref()
            .map(|(_, rows)| rows.iter().zip(w).map(|(a, x)| a * x).sum())
    }

    #[test]
    fn a_blink_stays_shut_under_raised_brows_and_an_open_eye_takes_the_expression() {
        let rig = Rig::canonical(&Template::bundled());
        let lids = lid_rows(&rig).unwrap();
        let k = |n: &str| crate::face::rig::index(n).unwrap();
        let surprised = |source: &[f64]| {
            let mut out = source.to_vec();
            for (n, w) in [
                ("browInnerUp", 0.6),
                ("browOuterUpLeft", 0.8),
                ("browOuterUpRight", 0.8),
                ("eyeWideLeft", 0.4),
                ("eyeWideRight", 0.4),
                ("eyeSquintLeft", 0.0),
                ("eyeSquintRight", 0.0),
            ] {
                out[k(n)] = w;
            }
            out
        };
        for (blink, shut) in [(0.7, true), (0.1, false)] {
            let mut source = vec![0.0; 52];
            for n in ["eyeBlinkLeft", "eyeBlinkRight"] {
                source[k(n)] = blink;
            }
            source[k("eyeSquintLeft")] = 0.2;
            let wanted = surprised(&source);
            let mut out = wanted.clone();
            keep_blinks(&lids, &source, &mut out);
            let (before, after) = (apertures(&lids, &source), apertures(&lids, &out));
            let asked = apertures(&lids, &wanted);
            for e in 0..2 {
                assert!(asked[e] > before[e] + 0.05, "the target opens the lids");
                if shut {
                    // The brows' lift taken back by the blink: no more open than the source.
                    assert!(
                        after[e] <= before[e] + 1e-6,
                        "eye {e}: {after:?} over {before:?}"
                    );
                } else {
                    assert_eq!(out, wanted, "an open eye keeps the expression");
                }
            }
            assert!(out[k("eyeBlinkLeft")] >= blink && out[k("eyeBlinkLeft")] <= 1.0);
        }
    }

    #[test]
    fn a_squint_narrows_an_open_eye_to_the_floor_and_no_further_lifting_the_upper_lid_and_the_brows_keep_theirs()
     {
        let rig = Rig::canonical(&Template::bundled());
        let (lids, neutral) = (lid_rows(&rig).unwrap(), lid_neutral(&rig));
        let k = |n: &str| crate::face::rig::index(n).unwrap();
        let open = |w: &[f64]| [0, 1].map(|e| aperture(neutral[e], &lids[e].1, w));
        assert!(
            neutral.iter().all(|&a| a > 0.3),
            "open neutral lids: {neutral:?}"
        );
        let source = vec![0.0; 52];
        let mut wanted = source.clone();
        for (n, w) in [
            ("browDownLeft", 0.5),
            ("browDownRight", 0.5),
            ("eyeSquintLeft", 1.0),
            ("eyeSquintRight", 1.0),
            ("eyeBlinkLeft", 0.4),
            ("eyeBlinkRight", 0.4),
        ] {
            wanted[k(n)] = w;
        }
        let (before, asked) = (open(&source), open(&wanted));
        for e in 0..2 {
            assert!(
                asked[e] < NARROWEST_LIDS * before[e],
                "the target closes the eye: {asked:?}"
            );
        }
        let mut out = wanted.clone();
        keep_lids_open(&lids, neutral, &source, &mut out);
        let after = open(&out);
        for e in 0..2 {
            assert!(
                (after[e] - NARROWEST_LIDS * before[e]).abs() < 1e-9,
                "eye {e}: {after:?} of {before:?}"
            );
        }
        // The brows keep their change; the blink gives back first, then the upper lid lifts
        // (at most LID_LIFT), and only then does the squint give back.
        assert_eq!(out[k("browDownLeft")], 0.5);
        let (blink, lift, squint) = (
            out[k("eyeBlinkLeft")],
            out[k("eyeWideLeft")],
            out[k("eyeSquintLeft")],
        );
        assert!(lift > 0.0 && lift <= LID_LIFT + 1e-12, "lift {lift}");
        assert_eq!(blink, 0.0, "the blink gives back before the lid lifts");
        if lift < LID_LIFT - 1e-9 {
            assert_eq!(squint, 1.0, "a lift within its bound leaves the squint");
        } else {
            assert!(squint < 1.0 && squint > 0.0, "squint {squint}");
        }
        // A narrowing within the floor, and a closing source eye, are left alone.
        let mut mild = source.clone();
        mild[k("eyeSquintLeft")] = 0.05;
        let mut out = mild.clone();
        keep_lids_open(&lids, neutral, &source, &mut out);
        assert_eq!(out, mild);
        let mut blinking = source.clone();
        blinking[k("eyeBlinkLeft")] = BLINK.0;
        blinking[k("eyeBlinkRight")] = BLINK.0;
        let mut out = wanted.clone();
        keep_lids_open(&lids, neutral, &blinking, &mut out);
        assert_eq!(out, wanted);
    }
}
