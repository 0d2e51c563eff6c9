//! Clip-level fit: the camera's focal length, the subject's identity (neutral shape) and every
//! frame's pose and weights, from the tracked landmarks.
//!
//! 1. The subject's neutral B0 is estimated from the least expressive frames
//!    ([`crate::face::identity`]) and the generic deltas transferred onto it.
//! 2. The focal length is chosen from a geometric grid (0.5–4 × the long side, 10 values) by the
//!    mean reprojection error over every other keyframe (faces are nearly weak-perspective, so
//!    the curve is flat; values within 1 % of the best tie and the middle one is taken).
//! 3. The identity is refined over the keyframes: with their poses and weights held, each vertex
//!    moves to best explain its landmarks in all keyframes (regularised, then smoothed over the
//!    mesh), the deltas are transferred again; [`IDENTITY_ROUNDS`] times.
//! 4. Every frame is fitted in order, warm-started from the previous one; a face lost for more
//!    than a frame restarts cold. Absent frames stay absent; gaps of up to
//!    [`MAX_INTERPOLATED_GAP`] frames between fitted frames are interpolated and flagged.
//!
//! A neutral given from another clip of the person ([`fit_clip_with_identity`]) replaces steps
//! 1 and 3; an estimated one that MediaPipe's network still reads smiling has the smile taken
//! out ([`unsmiling_neutral`]) and steps 2 and 4 are run again with it.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::camera::Camera;
use super::frame::{FitModel, FitSettings, FrameState, VERTICES, interocular};
use super::pose::Pose;
use crate::face::rig::Rig;
use crate::face::topology::Template;
use crate::face::transfer::transfer;
use crate::face::{CanonicalMesh, identity};

/// Longest gap (frames) that is filled by interpolation.
pub const MAX_INTERPOLATED_GAP: usize = 3;

/// Rounds of identity refinement.
pub const IDENTITY_ROUNDS: usize = 5;

/// Keyframes used for the focal search and the identity.
const KEYFRAMES: usize = 16;

/// How a frame's values came about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Presence {
    /// Fitted to this frame's landmarks.
    Tracked,
    /// The face was not found; values interpolated from the neighbours of a short gap.
    Interpolated,
    /// The face was not found; no values.
    Absent,
}

/// One frame of the fitted performance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameFit {
    /// How the values came about.
    pub presence: Presence,
    /// Head pose (absent frames: none).
    pub pose: Option<Pose>,
    /// The 52 ARKit weights in [`crate::face::rig::ARKIT`] order (absent frames: empty).
    pub weights: Vec<f32>,
    /// Mean reprojection error over the 468 landmarks, pixels (tracked frames only).
    pub error_px: Option<f32>,
    /// Interocular distance of the landmarks, pixels (tracked frames only).
    pub interocular_px: Option<f32>,
    /// Eye angles in degrees from the irises, `[left yaw, left pitch, right yaw, right pitch]`
    /// (yaw toward the subject's left, pitch up; relative to the clip's median gaze).
    pub eyes_deg: Option<[f32; 4]>,
    /// The tracked irises as image disks `[x, y, radius]` in pixels, `[subject's left, right]`
    /// (478-landmark tracking only; older projects have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub irises_px: Option<[[f32; 3]; 2]>,
}

/// The fitted clip.
#[derive(Clone, Debug)]
pub struct ClipFit {
    /// The camera.
    pub camera: Camera,
    /// The subject's neutral (468 vertices, cm).
    pub neutral: Vec<[f32; 3]>,
    /// One entry per video frame.
    pub frames: Vec<FrameFit>,
}

impl ClipFit {
    /// Mean reprojection error over the tracked frames: (pixels, fraction of the interocular
    /// distance).
    pub fn mean_error(&self) -> Option<(f64, f64)> {
        let tracked: Vec<(f64, f64)> = self
            .frames
            .iter()
            .filter_map(|f| Some((f64::from(f.error_px?), f64::from(f.interocular_px?))))
            .collect();
        if tracked.is_empty() {
            return None;
        }
        let n = tracked.len() as f64;
        Some((
            tracked.iter().map(|t| t.0).sum::<f64>() / n,
            tracked.iter().map(|t| t.0 / t.1.max(1.0)).sum::<f64>() / n,
        ))
    }
}

/// The network prior's weight in the identity rounds (the fit's own is
/// [`FitSettings::network_prior`]).
const IDENTITY_NETWORK_PRIOR: f64 = 0.5;

/// MediaPipe's blendshape network's reading of every frame with 478 landmarks (ARKit order), for
/// the fit's network prior; none where it is off, the frame has no irises, or the network does
/// not load.
fn network_readings(
    frames: &[Option<&[[f32; 3]]>],
    settings: FitSettings,
) -> Vec<Option<[f32; 52]>> {
    let net = (settings.network_prior > 0.0)
        .then(crate::face::blendshapes::BlendshapeNet::load)
        .and_then(Result::ok);
    frames
        .par_iter()
        .map(|f| {
            let (net, points) = (net.as_ref()?, (*f)?);
            net.scores_for_landmarks(points)
                .ok()
                .map(|s| crate::face::check::reindex(&s))
        })
        .collect()
}

fn keyframes(frames: &[Option<&[[f32; 3]]>]) -> Vec<usize> {
    let present: Vec<usize> = (0..frames.len()).filter(|&i| frames[i].is_some()).collect();
    if present.len() <= KEYFRAMES {
        return present;
    }
    (0..KEYFRAMES)
        .map(|k| present[k * (present.len() - 1) / (KEYFRAMES - 1)])
        .collect()
}

/// Fits a whole clip. `frames[n]` is frame n's landmarks (468 or 478 points, pixels) or `None`.
pub fn fit_clip(
    template: &Template,
    frames: &[Option<&[[f32; 3]]>],
    width: u32,
    height: u32,
    settings: FitSettings,
) -> Option<ClipFit> {
    fit_clip_with_identity(template, frames, width, height, settings, None)
}

/// [`fit_clip`] with the subject's neutral (468 vertices, cm, canonical frame) given instead of
/// estimated — from another clip of the same person, so that an expression held through this
/// whole clip is measured in the weights rather than absorbed into the face (steps 1 and 3 are
/// skipped). An estimated neutral that still smiles has the smile taken out
/// ([`unsmiling_neutral`]) and the clip is fitted again with it.
pub fn fit_clip_with_identity(
    template: &Template,
    frames: &[Option<&[[f32; 3]]>],
    width: u32,
    height: u32,
    settings: FitSettings,
    identity: Option<&[[f32; 3]]>,
) -> Option<ClipFit> {
    let generic = Rig::canonical(template);
    let fit = fit_clip_with_rig(
        template, &generic, frames, width, height, settings, identity,
    )?;
    if identity.is_some() || settings.network_prior <= 0.0 {
        return Some(fit);
    }
    let Some(neutral) = unsmiling_neutral(template, &generic, &fit.neutral) else {
        return Some(fit);
    };
    fit_clip_with_rig(
        template,
        &generic,
        frames,
        width,
        height,
        settings,
        Some(&neutral),
    )
}

/// MediaPipe's blendshape network's mouthSmile reading (either side) of an estimated neutral at
/// or above which the neutral holds a smile: every real neutral face at hand reads 0.00–0.01 (the
/// dev clips, the bundled carphone clip, W009's happy clip with its smile in the weights), the
/// bundled astronaut photo's estimate 0.64–0.68 — a smile held in every frame is absorbed into
/// the face when no frame shows the face without it.
pub const NEUTRAL_SMILE: f32 = 0.05;

/// Bisection steps of taking a smile out of an estimated neutral.
const UNSMILE_STEPS: usize = 8;

/// The estimated `neutral` (468 vertices, cm) with the smile it holds taken out, or none when it
/// holds none ([`NEUTRAL_SMILE`]; or when the network cannot be loaded). The network reads the
/// neutral's frontal landmarks; the face is moved back along the subject rig's smile shapes, in
/// proportion to the smile read on each side, by the least amount (bisection) after which the
/// network reads no smile — the network reads a mouth pulled in beyond neutral as no smile too,
/// so the least amount is the one that does not overshoot. The smile is then measured in the
/// weights, and an edit can take it away. Only the smile: a neutral face's brows, lids and lips
/// read what its anatomy gives them (W009's raised brows 0.3, d12's lids 0.28), and the network
/// cannot tell those from an expression.
pub fn unsmiling_neutral(
    template: &Template,
    generic: &Rig,
    neutral: &[[f32; 3]],
) -> Option<Vec<[f32; 3]>> {
    let net = crate::face::blendshapes::BlendshapeNet::load().ok()?;
    let smiles: Vec<usize> = ["mouthSmileLeft", "mouthSmileRight"]
        .iter()
        .filter_map(|n| crate::face::rig::index(n))
        .collect();
    // The network reads the face at rest: its landmarks alone (no deltas to transfer).
    let smile_read = |face: &[[f32; 3]]| -> Option<Vec<f32>> {
        let points = crate::face::check::frontal_pixels(&crate::face::rig::with_irises(face));
        let read = crate::face::check::reindex(&net.scores_for_landmarks(&points).ok()?);
        Some(smiles.iter().map(|&k| read[k]).collect())
    };
    let smiling = |read: &[f32]| read.iter().any(|&s| s >= NEUTRAL_SMILE);
    let read = smile_read(neutral)?;
    if !smiling(&read) {
        return None;
    }
    let rig = transfer(template, generic, neutral);
    let mut step = vec![[0.0f32; 3]; neutral.len()];
    for (&k, &r) in smiles.iter().zip(&read) {
        for (s, d) in step.iter_mut().zip(&rig.deltas[k]) {
            for a in 0..3 {
                s[a] += r * d[a];
            }
        }
    }
    let at = |t: f32| -> Vec<[f32; 3]> {
        neutral
            .iter()
            .zip(&step)
            .map(|(p, s)| std::array::from_fn(|a| p[a] - t * s[a]))
            .collect()
    };
    // The least t in (0, 1.5] whose face reads no smile; 1.5 when none does.
    let (mut low, mut high) = (0.0f32, 1.5f32);
    if smiling(&smile_read(&at(high))?) {
        return Some(at(high));
    }
    for _ in 0..UNSMILE_STEPS {
        let mid = 0.5 * (low + high);
        if smiling(&smile_read(&at(mid))?) {
            low = mid;
        } else {
            high = mid;
        }
    }
    Some(at(high))
}

/// [`fit_clip_with_identity`] with another generic rig than the bundled one (the rig's build
/// step fits faces with the rig it is making).
pub fn fit_clip_with_rig(
    template: &Template,
    generic: &Rig,
    frames: &[Option<&[[f32; 3]]>],
    width: u32,
    height: u32,
    settings: FitSettings,
    identity: Option<&[[f32; 3]]>,
) -> Option<ClipFit> {
    let seen: Vec<&[[f32; 3]]> = frames.iter().flatten().copied().collect();
    if seen.is_empty() {
        return None;
    }
    let mut neutral = match identity {
        Some(n) => n.to_vec(),
        None => identity::estimate_neutral(&seen, &CanonicalMesh::bundled())?.neutral,
    };
    let keys = keyframes(frames);
    // Each identity round only transfers the generic rig's deltas.
    let subject_rig = |neutral: &[[f32; 3]]| transfer(template, generic, neutral);
    let focal = choose_focal(
        &subject_rig(&neutral),
        frames,
        &keys,
        width,
        height,
        settings,
    );
    let camera = Camera::centred(focal, width, height);
    let rounds = if identity.is_some() {
        0
    } else {
        IDENTITY_ROUNDS
    };
    let readings = network_readings(frames, settings);
    // The identity rounds hold each keyframe's expression near the network's reading, so that
    // an expression held through the clip stays in the weights, not in the estimated neutral.
    let anchored = FitSettings {
        network_prior: if settings.network_prior > 0.0 {
            settings.network_prior.max(IDENTITY_NETWORK_PRIOR)
        } else {
            0.0
        },
        ..settings
    };
    for _ in 0..rounds {
        let rig = subject_rig(&neutral);
        let model = FitModel::new(&rig, anchored);
        let states: Vec<(usize, FrameState)> = keys
            .par_iter()
            .map(|&k| {
                let read = readings[k].as_ref();
                (
                    k,
                    model.fit_read(&camera, frames[k].expect("key"), None, None, read),
                )
            })
            .collect();
        neutral = refine_identity(template, &neutral, &rig, &camera, frames, &states);
    }
    let model = FitModel::new(&subject_rig(&neutral), settings);
    let eyes = super::gaze::eye_angles(frames);
    let mut out = Vec::with_capacity(frames.len());
    let mut previous: Option<FrameState> = None;
    for ((face, eyes), reading) in frames.iter().zip(&eyes).zip(&readings) {
        match face {
            Some(points) => {
                let state = model.fit_read(
                    &camera,
                    points,
                    previous.as_ref(),
                    previous.as_ref().map(|p| &p.weights),
                    reading.as_ref(),
                );
                let mut weights = state.weights;
                if let Some(angles) = eyes {
                    for (name, w) in super::gaze::look_weights(angles) {
                        if let Some(k) = crate::face::rig::index(name) {
                            weights[k] = w;
                        }
                    }
                }
                out.push(FrameFit {
                    presence: Presence::Tracked,
                    pose: Some(rounded(&state.pose)),
                    weights: weights.iter().map(|&w| round(w)).collect(),
                    error_px: Some(state.error_px as f32),
                    interocular_px: Some(interocular(points) as f32),
                    eyes_deg: eyes.map(|a| a.map(|x| x as f32)),
                    irises_px: super::gaze::iris_disks(points),
                });
                previous = Some(state);
            }
            None => {
                previous = None;
                out.push(FrameFit {
                    presence: Presence::Absent,
                    pose: None,
                    weights: Vec::new(),
                    error_px: None,
                    interocular_px: None,
                    eyes_deg: None,
                    irises_px: None,
                });
            }
        }
    }
    fill_short_gaps(&mut out);
    Some(ClipFit {
        camera,
        neutral,
        frames: out,
    })
}

/// A pose to 1e-4 degrees and 1e-5 cm (the file stays readable; far below any visible effect).
fn rounded(p: &Pose) -> Pose {
    Pose {
        rotation_deg: p.rotation_deg.map(|x| (x * 1e4).round() / 1e4),
        translation_cm: p.translation_cm.map(|x| (x * 1e5).round() / 1e5),
    }
}

fn round(w: f64) -> f32 {
    ((w * 1e5).round() / 1e5) as f32
}

/// Mean reprojection error (fraction of the interocular distance) of cold fits of the keyframes.
fn keyframe_error(
    model: &FitModel,
    camera: &Camera,
    frames: &[Option<&[[f32; 3]]>],
    keys: &[usize],
) -> f64 {
    let total: f64 = keys
        .par_iter()
        .map(|&k| {
            let points = frames[k].expect("key");
            model.fit(camera, points, None, None).error_px / interocular(points).max(1.0)
        })
        .sum();
    total / keys.len().max(1) as f64
}

/// Focal length by grid search over 0.5–4 × the image's long side.
fn choose_focal(
    rig: &Rig,
    frames: &[Option<&[[f32; 3]]>],
    keys: &[usize],
    width: u32,
    height: u32,
    settings: FitSettings,
) -> f64 {
    let model = FitModel::new(rig, settings);
    // Every other keyframe: the curve is smooth and this is the clip fit's largest fixed cost.
    let keys: Vec<usize> = keys.iter().step_by(2).copied().collect();
    let keys = &keys[..];
    let long = f64::from(width.max(height));
    let grid: Vec<f64> = (0..10)
        .map(|i| long * 0.5 * 2f64.powf(i as f64 / 3.0))
        .collect();
    let errors: Vec<f64> = grid
        .iter()
        .map(|&f| keyframe_error(&model, &Camera::centred(f, width, height), frames, keys))
        .collect();
    let best = errors.iter().copied().fold(f64::MAX, f64::min);
    // The error barely changes with the focal length of a face-sized object; among the values
    // within 1% of the best, take the middle one.
    let near: Vec<usize> = (0..grid.len())
        .filter(|&i| errors[i] <= best * 1.01)
        .collect();
    grid[near[near.len() / 2]]
}

/// Moves each neutral vertex to best explain its landmarks over the fitted keyframes.
fn refine_identity(
    template: &Template,
    neutral: &[[f32; 3]],
    rig: &Rig,
    camera: &Camera,
    frames: &[Option<&[[f32; 3]]>],
    states: &[(usize, FrameState)],
) -> Vec<[f32; 3]> {
    let mut correction = vec![Vector3::<f64>::zeros(); VERTICES];
    let reg = 0.01;
    // Per keyframe, once: its shape, landmarks, interocular scale and pose.
    let keys: Vec<_> = states
        .iter()
        .map(|(k, s)| {
            let points = frames[*k].expect("key");
            (
                rig.linear_shape(&s.weights.map(|x| x as f32)),
                points,
                interocular(points).max(1.0),
                s.pose.rotation(),
                s.pose.translation(),
            )
        })
        .collect();
    for (i, c) in correction.iter_mut().enumerate() {
        let mut h = Matrix3::<f64>::identity() * reg;
        let mut g = Vector3::<f64>::zeros();
        for (shape, points, scale, r, t) in &keys {
            let scale = *scale;
            let p = Vector3::new(
                f64::from(shape[i][0]),
                f64::from(shape[i][1]),
                f64::from(shape[i][2]),
            );
            let x = r * p + t;
            let target = nalgebra::Vector2::new(f64::from(points[i][0]), f64::from(points[i][1]));
            let e = (camera.project(&x) - target) / scale;
            let j = camera.jacobian(&x) * r.matrix() / scale;
            h += j.transpose() * j;
            g += j.transpose() * e;
        }
        if let Some(ch) = h.cholesky() {
            *c = ch.solve(&-g);
        }
    }
    // Two rounds of neighbour averaging keep the correction smooth.
    for _ in 0..2 {
        let prev = correction.clone();
        for (i, c) in correction.iter_mut().enumerate() {
            let n = &template.neighbours[i];
            if n.is_empty() {
                continue;
            }
            let mean = n.iter().fold(Vector3::zeros(), |a, &j| a + prev[j]) / n.len() as f64;
            *c = prev[i] * 0.5 + mean * 0.5;
        }
    }
    neutral
        .iter()
        .zip(&correction)
        .map(|(p, c)| [p[0] + c.x as f32, p[1] + c.y as f32, p[2] + c.z as f32])
        .collect()
}

/// Fills gaps of up to [`MAX_INTERPOLATED_GAP`] absent frames between two tracked frames by
/// linear interpolation of pose and weights, flagged [`Presence::Interpolated`].
pub fn fill_short_gaps(frames: &mut [FrameFit]) {
    let mut i = 0;
    while i < frames.len() {
        if frames[i].presence != Presence::Absent {
            i += 1;
            continue;
        }
        let start = i;
        while i < frames.len() && frames[i].presence == Presence::Absent {
            i += 1;
        }
        let (gap, end) = (i - start, i);
        if start == 0 || end == frames.len() || gap > MAX_INTERPOLATED_GAP {
            continue;
        }
        let (a, b) = (frames[start - 1].clone(), frames[end].clone());
        let (Some(pa), Some(pb)) = (a.pose, b.pose) else {
            continue;
        };
        for (n, frame) in frames[start..end].iter_mut().enumerate() {
            let s = (n + 1) as f64 / (gap + 1) as f64;
            let lerp = |x: f64, y: f64| x + (y - x) * s;
            frame.presence = Presence::Interpolated;
            frame.pose = Some(Pose {
                rotation_deg: std::array::from_fn(|d| lerp(pa.rotation_deg[d], pb.rotation_deg[d])),
                translation_cm: std::array::from_fn(|d| {
                    lerp(pa.translation_cm[d], pb.translation_cm[d])
                }),
            });
            if let (Some(ea), Some(eb)) = (a.eyes_deg, b.eyes_deg) {
                frame.eyes_deg = Some(std::array::from_fn(|d| {
                    lerp(f64::from(ea[d]), f64::from(eb[d])) as f32
                }));
            }
            if let (Some(ia), Some(ib)) = (a.irises_px, b.irises_px) {
                frame.irises_px = Some(std::array::from_fn(|e| {
                    std::array::from_fn(|d| lerp(f64::from(ia[e][d]), f64::from(ib[e][d])) as f32)
                }));
            }
            frame.weights = a
                .weights
                .iter()
                .zip(&b.weights)
                .map(|(&x, &y)| lerp(f64::from(x), f64::from(y)) as f32)
                .collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracked(x: f32) -> FrameFit {
        FrameFit {
            presence: Presence::Tracked,
            pose: Some(Pose {
                rotation_deg: [f64::from(x); 3],
                translation_cm: [0.0, 0.0, -50.0],
            }),
            weights: vec![x; 52],
            error_px: Some(0.5),
            interocular_px: Some(60.0),
            eyes_deg: Some([x; 4]),
            irises_px: Some([[x; 3]; 2]),
        }
    }

    fn absent() -> FrameFit {
        FrameFit {
            presence: Presence::Absent,
            pose: None,
            weights: Vec::new(),
            error_px: None,
            interocular_px: None,
            eyes_deg: None,
            irises_px: None,
        }
    }

    #[test]
    fn short_gaps_are_interpolated_and_flagged_long_ones_stay_absent() {
        let mut frames = vec![absent(), tracked(0.0), absent(), absent(), tracked(0.3)];
        frames.extend((0..4).map(|_| absent()));
        frames.push(tracked(1.0));
        frames.push(absent());
        fill_short_gaps(&mut frames);
        let p: Vec<Presence> = frames.iter().map(|f| f.presence).collect();
        use Presence::*;
        assert_eq!(
            p,
            [
                Absent,
                Tracked,
                Interpolated,
                Interpolated,
                Tracked,
                Absent,
                Absent,
                Absent,
                Absent,
                Tracked,
                Absent
            ]
        );
        assert!((frames[2].weights[7] - 0.1).abs() < 1e-6);
        assert!((frames[3].weights[7] - 0.2).abs() < 1e-6);
        assert!((frames[3].pose.unwrap().rotation_deg[0] - 0.2).abs() < 1e-6);
        assert!(
            frames[2].error_px.is_none(),
            "interpolated frames have no fit error"
        );
        assert!(frames[6].weights.is_empty() && frames[6].pose.is_none());
    }
}
