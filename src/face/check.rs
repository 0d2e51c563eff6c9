//! Checking the rig with MediaPipe's blendshape network: each shape rendered as landmarks of a
//! frontal view and scored.

use super::blendshapes::{self, BlendshapeNet};
use super::rig::{ARKIT, Rig};

/// Shapes MediaPipe's blendshape network never reports on real faces (its largest score on the
/// research clips at hand stays at or below 0.01; docs/RIG.md).
pub const NETWORK_SILENT: [&str; 6] = [
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "jawForward",
    "noseSneerLeft",
    "noseSneerRight",
];

/// Focal length (px), face distance (cm) and image size (px) of the frontal check camera.
const FOCAL: f32 = 700.0;
const DISTANCE: f32 = 30.0;
const IMAGE: f32 = 512.0;

/// Projects rig points (cm, y up, z toward the camera) into pixels of a frontal camera.
pub fn frontal_pixels(points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let depth = DISTANCE - p[2];
            [
                IMAGE / 2.0 + FOCAL * p[0] / depth,
                IMAGE / 2.0 - FOCAL * p[1] / depth,
                -p[2],
            ]
        })
        .collect()
}

/// The network's 52 outputs for a rig weight vector, re-indexed to [`ARKIT`] (tongueOut, which the
/// network lacks, reads 0).
pub fn scores(net: &BlendshapeNet, rig: &Rig, weights: &[f32]) -> Result<[f32; 52], String> {
    let raw = net.scores_for_landmarks(&frontal_pixels(&rig.shape(weights)))?;
    Ok(reindex(&raw))
}

/// The network's outputs re-indexed to [`ARKIT`] (tongueOut reads 0).
pub fn reindex(raw: &[f32; 52]) -> [f32; 52] {
    std::array::from_fn(|k| {
        blendshapes::NAMES
            .iter()
            .position(|n| *n == ARKIT[k])
            .map_or(0.0, |i| raw[i])
    })
}

/// One weight vector with shape `k` at `w`, all others 0.
pub fn single(k: usize, w: f32) -> [f32; 52] {
    let mut v = [0f32; 52];
    v[k] = w;
    v
}

/// One row of the rig check: a shape at weight 1 against the neutral.
#[derive(Clone, Debug)]
pub struct ShapeResponse {
    /// Blendshape index in [`ARKIT`].
    pub shape: usize,
    /// Rise of every network output over the neutral's (re-indexed to [`ARKIT`]).
    pub rise: [f32; 52],
    /// The shape's own score at weights 0, 0.25, 0.5, 0.75 and 1.
    pub own_curve: [f32; 5],
    /// Largest displacement, cm.
    pub magnitude: f32,
}

impl ShapeResponse {
    /// The output with the largest rise.
    pub fn top(&self) -> usize {
        (0..52)
            .max_by(|&a, &b| self.rise[a].total_cmp(&self.rise[b]))
            .unwrap_or(0)
    }

    /// Whether the shape reads as itself: its own rise is the largest.
    pub fn recognised(&self) -> bool {
        self.top() == self.shape
    }

    /// Whether its own score never falls as the weight rises.
    pub fn monotonic(&self) -> bool {
        self.own_curve.windows(2).all(|w| w[1] >= w[0] - 1e-4)
    }
}

/// The weights a shape is checked at: shape `k` at `w`, and for `mouthClose` — a corrective that
/// closes the lips of an opened jaw, as in ARKit — `jawOpen` at `w` too.
pub fn check_weights(k: usize, w: f32) -> [f32; 52] {
    let mut v = single(k, w);
    if ARKIT[k] == "mouthClose"
        && let Some(jaw) = super::rig::index("jawOpen")
    {
        v[jaw] = w;
    }
    v
}

/// Scores every geometric shape of the rig: its own score at weights 0 … 1 and every output's
/// rise at weight 1 over what the same weights without the shape read (the neutral, or the
/// opened jaw for `mouthClose`).
pub fn response_table(net: &BlendshapeNet, rig: &Rig) -> Result<Vec<ShapeResponse>, String> {
    let neutral = scores(net, rig, &[0.0; 52])?;
    let mut rows = Vec::new();
    for k in 0..52 {
        if super::rig::NO_GEOMETRY.contains(&ARKIT[k]) {
            continue;
        }
        let mut without = check_weights(k, 1.0);
        without[k] = 0.0;
        let base = if without.iter().any(|&w| w > 0.0) {
            scores(net, rig, &without)?
        } else {
            neutral
        };
        let at_one = scores(net, rig, &check_weights(k, 1.0))?;
        let mut own_curve = [neutral[k]; 5];
        for (i, w) in [0.25f32, 0.5, 0.75].iter().enumerate() {
            own_curve[i + 1] = scores(net, rig, &check_weights(k, *w))?[k];
        }
        own_curve[4] = at_one[k];
        rows.push(ShapeResponse {
            shape: k,
            rise: std::array::from_fn(|i| at_one[i] - base[i]),
            own_curve,
            magnitude: rig.magnitude(k),
        });
    }
    Ok(rows)
}
