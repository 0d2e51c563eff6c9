//! A still image through the whole pipeline: the face tracked and fitted (identity from the one
//! image), lighting estimated from its pixels, any weight vector composited back into the
//! photo, and the result re-tracked and read by MediaPipe's blendshape network — the image round
//! trip of `moodshift rig --image` (docs/RIG.md), which tells whether a shape that moves the mesh
//! also changes what a face reader sees in the picture. The rig's build step uses the same round
//! trip to set each shape's weight scale ([`calibrate_gains`]).

use anyhow::Context;
use image::RgbImage;

use crate::appearance::{EstimateSettings, estimate_lighting, frames::frame_samples};
use crate::composite::{FaceAppearance, FaceCompositor, Relight};
use crate::face::Template;
use crate::face::blendshapes::BlendshapeNet;
use crate::face::check;
use crate::face::rig::{self, ARKIT, Rig, slots};
use crate::face::transfer::transfer;
use crate::fit::{Camera, FitSettings, Pose, fit_clip_with_rig};
use crate::render::{Lighting, render_face};
use crate::track::{FaceTracker, TrackerSettings};

/// The shapes of the image round trip (`moodshift rig --image`): left/right pairs move both
/// sides at once and read as the mean of the two outputs.
pub const ROUND_TRIP_SHAPES: [&str; 12] = [
    "mouthSmile",
    "mouthFrown",
    "mouthUpperUp",
    "mouthStretch",
    "mouthPress",
    "browDown",
    "browInnerUp",
    "browOuterUp",
    "jawOpen",
    "eyeSquint",
    "eyeWide",
    "eyeBlink",
];

/// Tracks the single face of `image` and reads it with the blendshape network: the 52 scores in
/// ARKit order, or none when no face is found.
pub fn read_back(image: &RgbImage, net: &BlendshapeNet) -> anyhow::Result<Option<[f32; 52]>> {
    let mut tracker = FaceTracker::new(TrackerSettings::default())?;
    let Some(face) = tracker.track(image)? else {
        return Ok(None);
    };
    let raw = net
        .scores_for_landmarks(&face.points)
        .map_err(anyhow::Error::msg)?;
    Ok(Some(check::reindex(&raw)))
}

/// A tracked and fitted face in one image, ready to be given other weights.
pub struct StillFace {
    image: RgbImage,
    template: Template,
    /// The subject's neutral (468 vertices, cm), estimated from the image.
    neutral: Vec<[f32; 3]>,
    camera: Camera,
    lighting: Lighting,
    pose: Pose,
    /// The fitted weights (ARKit order).
    pub weights: Vec<f32>,
    /// The tracked irises (`[x, y, radius]` pixels, subject's left and right).
    irises: Option<[[f32; 3]; 2]>,
    /// The network's reading of the untouched image.
    pub scores: [f32; 52],
    /// How the composite relights the face.
    relight: Relight,
}

impl StillFace {
    /// Tracks, fits (with `generic` adapted to the face) and lights the face of `image`.
    pub fn analyse(image: RgbImage, net: &BlendshapeNet, generic: &Rig) -> anyhow::Result<Self> {
        let mut tracker = FaceTracker::new(TrackerSettings::default())?;
        let face = tracker
            .track(&image)?
            .context("no face found in the image")?;
        let scores = check::reindex(
            &net.scores_for_landmarks(&face.points)
                .map_err(anyhow::Error::msg)?,
        );
        let template = Template::bundled();
        let (w, h) = image.dimensions();
        let fit = fit_clip_with_rig(
            &template,
            generic,
            &[Some(&face.points[..])],
            w,
            h,
            FitSettings::default(),
            None,
        )
        .context("the face could not be fitted")?;
        let frame = &fit.frames[0];
        let pose = frame.pose.context("the face could not be fitted")?;
        let rig = transfer(&template, generic, &fit.neutral);
        let passes = render_face(
            &template,
            &rig.shape(&frame.weights),
            &pose,
            &fit.camera,
            w,
            h,
        );
        let lighting = estimate_lighting(
            &frame_samples(&image, &passes, 1),
            &EstimateSettings::default(),
        )
        .context("too few face pixels to estimate the lighting")?;
        Ok(StillFace {
            image,
            template,
            neutral: fit.neutral,
            camera: fit.camera,
            lighting,
            pose,
            weights: frame.weights.clone(),
            irises: frame.irises_px,
            scores,
            relight: Relight::Luminance,
        })
    }

    /// The face composited with per-channel relighting, as the bundled rig was measured.
    pub fn relit_per_channel(self) -> Self {
        StillFace {
            relight: Relight::PerChannel,
            ..self
        }
    }

    /// The untouched image.
    pub fn image(&self) -> &RgbImage {
        &self.image
    }

    /// The image with the face given `target` weights (the fitted ones are the source), the
    /// subject's rig adapted from `generic`.
    pub fn compose(&self, generic: &Rig, target: &[f32]) -> RgbImage {
        let rig = transfer(&self.template, generic, &self.neutral);
        let compositor = FaceCompositor::new(
            self.template.clone(),
            rig,
            self.camera,
            self.lighting,
            FaceAppearance::Warp,
        )
        .with_relight(self.relight);
        let mut out = self.image.clone();
        compositor.compose(
            &mut out,
            &self.pose,
            &self.weights,
            target,
            self.irises.as_ref(),
        );
        out
    }

    /// The image positions of the mesh's vertices with `weights` (the subject's rig adapted
    /// from `generic`), under the fitted pose.
    pub fn project(&self, generic: &Rig, weights: &[f32]) -> Vec<[f32; 3]> {
        let rig = transfer(&self.template, generic, &self.neutral);
        FaceCompositor::new(
            self.template.clone(),
            rig,
            self.camera,
            self.lighting,
            FaceAppearance::Warp,
        )
        .project(&self.pose, weights)
    }

    /// The fitted weights with `slots` at 1.
    pub fn with_slots(&self, slots: &[usize]) -> Vec<f32> {
        let mut target = self.weights.clone();
        for &k in slots {
            target[k] = 1.0;
        }
        target
    }
}

/// One row of the image round trip.
#[derive(Clone, Debug)]
pub struct RoundTrip {
    /// The shape (a name of [`ROUND_TRIP_SHAPES`]).
    pub shape: &'static str,
    /// The network's score of it on the untouched image.
    pub before: f32,
    /// Its score on the composited image, re-tracked (none when the tracker lost the face).
    pub after: Option<f32>,
    /// The composited image.
    pub image: RgbImage,
}

fn mean_of(scores: &[f32; 52], slots: &[usize]) -> f32 {
    slots.iter().map(|&k| scores[k]).sum::<f32>() / slots.len().max(1) as f32
}

/// Composites each shape of [`ROUND_TRIP_SHAPES`] at weight 1 over the fitted weights, re-tracks
/// the result and reads it with the network.
pub fn round_trip(
    face: &StillFace,
    generic: &Rig,
    net: &BlendshapeNet,
) -> anyhow::Result<Vec<RoundTrip>> {
    let mut rows = Vec::new();
    for shape in ROUND_TRIP_SHAPES {
        let ks = slots(shape);
        let image = face.compose(generic, &face.with_slots(&ks));
        let after = read_back(&image, net)?.map(|s| mean_of(&s, &ks));
        rows.push(RoundTrip {
            shape,
            before: mean_of(&face.scores, &ks),
            after,
            image,
        });
    }
    Ok(rows)
}

/// The rise of a shape's own reading (mean over its slots) that [`calibrate_gains`] aims for,
/// or what is left below 0.95 when the face already shows it.
pub const ROUND_TRIP_TARGET: f32 = 0.5;

/// Sets the weight scale of the shapes `groups` (each a shape, or a left/right pair that shares
/// one gain) the way a viewer's face reader sees them: the smallest gain in `[1,
/// ict::MAX_GAIN]` (steps of 0.1) at which the shape composited at weight 1 into every face
/// re-tracks with its own reading risen by [`ROUND_TRIP_TARGET`] (or to 0.95), more than any
/// other output, and no triangle turns past the transfer's fold limit; short of the target, the
/// gain with the largest such rise; unchanged when the network never reads it as itself.
/// Returns the gains applied.
pub fn calibrate_gains(
    faces: &[StillFace],
    template: &Template,
    deltas: &mut [Vec<[f32; 3]>],
    net: &BlendshapeNet,
    groups: &[Vec<usize>],
) -> anyhow::Result<Vec<(String, f32)>> {
    let mut gains = Vec::new();
    for group in groups {
        let mut best: Option<(f32, f32)> = None;
        for step in 0..=((crate::face::ict::MAX_GAIN - 1.0) * 10.0).round() as usize {
            let g = 1.0 + step as f32 / 10.0;
            let mut trial = deltas.to_vec();
            for &k in group {
                for v in trial[k].iter_mut().flatten() {
                    *v *= g;
                }
            }
            let generic = Rig::from_deltas(template, &trial);
            let all = group.iter().fold([0f32; 52], |mut w, &k| {
                w[k] = 1.0;
                w
            });
            if generic.worst_normal_cosine(&generic.linear_shape(&all)) < 0.2 {
                break;
            }
            let (mut progress, mut counted, mut recognised) = (0.0, 0, true);
            for face in faces {
                let before = mean_of(&face.scores, group);
                let room = ROUND_TRIP_TARGET.min(0.95 - before);
                if room <= 0.05 {
                    continue;
                }
                let image = face.compose(&generic, &face.with_slots(group));
                let Some(after) = read_back(&image, net)? else {
                    recognised = false;
                    continue;
                };
                let own = mean_of(&after, group) - before;
                let other = (0..52)
                    .filter(|k| !group.contains(k))
                    .map(|k| after[k] - face.scores[k])
                    .fold(f32::MIN, f32::max);
                recognised &= own > other;
                progress += (own / room).min(1.0);
                counted += 1;
            }
            if counted == 0 || !recognised {
                continue;
            }
            let progress = progress / counted as f32;
            if best.is_none_or(|(_, p)| progress > p) {
                best = Some((g, progress));
            }
            if progress >= 1.0 {
                break;
            }
        }
        let gain = best.map_or(1.0, |b| b.0);
        for &k in group {
            for v in deltas[k].iter_mut().flatten() {
                *v *= gain;
            }
            gains.push((ARKIT[k].to_string(), gain));
        }
    }
    Ok(gains)
}

/// The bundled rig made from ICT-FaceKit (what `assets/face/prepare_ict_rig.sh` runs): the
/// transfer, the eyes' weight scale on the canonical face (the network reads lids in photos
/// weakly even on posed faces, so a photo's read-back cannot set it), every other shape's in the two bundled photos — the
/// astronaut and frame 15 of the carphone clip (closed mouth, eyes to the camera); mouthClose, a
/// corrective of jawOpen, keeps its scale.
pub struct PreparedRig {
    /// 52 × 468 deltas, cm.
    pub deltas: Vec<Vec<[f32; 3]>>,
    /// The transfer's measurements.
    pub report: crate::face::ict::TransferReport,
    /// The weight-scale gain of every calibrated shape.
    pub gains: Vec<(String, f32)>,
}

/// Builds the bundled rig from ICT-FaceKit's model (see [`PreparedRig`]).
pub fn prepare_rig(model: &crate::face::ict::IctModel) -> anyhow::Result<PreparedRig> {
    use crate::face::ict;
    let template = Template::bundled();
    let mut transfer = ict::transfer(model, &template).map_err(anyhow::Error::msg)?;
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let (eyes, rest): (Vec<Vec<usize>>, Vec<Vec<usize>>) = rig::mirror_groups()
        .into_iter()
        .filter(|g| ARKIT[g[0]] != "mouthClose")
        .partition(|g| ARKIT[g[0]].starts_with("eye"));
    let mut gains = ict::calibrate_gains(&template, &mut transfer.deltas, &net, &eyes)
        .map_err(anyhow::Error::msg)?;
    let generic = Rig::from_deltas(&template, &transfer.deltas);
    let astronaut = image::open(crate::samples::astronaut())?.to_rgb8();
    let carphone = crate::media::decode::FrameReader::open(&crate::samples::carphone())?
        .frame(15)?
        .image;
    let faces = [astronaut, carphone]
        .into_iter()
        .map(|image| StillFace::analyse(image, &net, &generic).map(StillFace::relit_per_channel))
        .collect::<anyhow::Result<Vec<_>>>()?;
    gains.extend(calibrate_gains(
        &faces,
        &template,
        &mut transfer.deltas,
        &net,
        &rest,
    )?);
    Ok(PreparedRig {
        deltas: transfer.deltas,
        report: transfer.report,
        gains,
    })
}
