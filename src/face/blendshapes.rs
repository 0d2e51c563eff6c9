//! MediaPipe's face-blendshapes network (Google, Apache-2.0): 146 landmarks in pixel coordinates
//! in, 52 sigmoid scores out (`_neutral` plus 51 ARKit names; no tongueOut). moodshift uses it as
//! an independent critic of its own rig and fits, never as the source of its curves.

use std::io::Cursor;
use std::sync::Arc;

use tract_onnx::prelude::*;

/// The converted network (`assets/models/prepare_blendshapes.sh`).
pub const ONNX: &[u8] = include_bytes!("../../assets/models/face_blendshapes.onnx");
/// Recorded sha256 of [`ONNX`] (also in `assets/models/SHA256SUMS`).
pub const ONNX_SHA256: &str = "848c5316048a60c0c66126560f6ab7517ff288de7c3c7b3b12cd64232462f659";

/// Landmark ids the network reads, in its input order (136 mesh points and the 10 iris points).
pub const SUBSET: [usize; 146] = [
    0, 1, 4, 5, 6, 7, 8, 10, 13, 14, 17, 21, 33, 37, 39, 40, 46, 52, 53, 54, 55, 58, 61, 63, 65,
    66, 67, 70, 78, 80, 81, 82, 84, 87, 88, 91, 93, 95, 103, 105, 107, 109, 127, 132, 133, 136,
    144, 145, 146, 148, 149, 150, 152, 153, 154, 155, 157, 158, 159, 160, 161, 162, 163, 168, 172,
    173, 176, 178, 181, 185, 191, 195, 197, 234, 246, 249, 251, 263, 267, 269, 270, 276, 282, 283,
    284, 285, 288, 291, 293, 295, 296, 297, 300, 308, 310, 311, 312, 314, 317, 318, 321, 323, 324,
    332, 334, 336, 338, 356, 361, 362, 365, 373, 374, 375, 377, 378, 379, 380, 381, 382, 384, 385,
    386, 387, 388, 389, 390, 397, 398, 400, 402, 405, 409, 415, 454, 466, 468, 469, 470, 471, 472,
    473, 474, 475, 476, 477,
];

/// Names of the 52 outputs, in order ("Left" = the subject's left).
pub const NAMES: [&str; 52] = [
    "_neutral",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "eyeBlinkLeft",
    "eyeBlinkRight",
    "eyeLookDownLeft",
    "eyeLookDownRight",
    "eyeLookInLeft",
    "eyeLookInRight",
    "eyeLookOutLeft",
    "eyeLookOutRight",
    "eyeLookUpLeft",
    "eyeLookUpRight",
    "eyeSquintLeft",
    "eyeSquintRight",
    "eyeWideLeft",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawOpen",
    "jawRight",
    "mouthClose",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthFunnel",
    "mouthLeft",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthPucker",
    "mouthRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "noseSneerLeft",
    "noseSneerRight",
];

/// The loaded network.
#[derive(Clone)]
pub struct BlendshapeNet {
    plan: Arc<TypedRunnableModel>,
}

impl BlendshapeNet {
    /// Checks the bundled file's hash and loads it.
    pub fn load() -> Result<Self, String> {
        if crate::track::asset_sha256(ONNX) != ONNX_SHA256 {
            return Err("face_blendshapes.onnx is damaged (sha256 mismatch)".into());
        }
        let plan = tract_onnx::onnx()
            .model_for_read(&mut Cursor::new(ONNX))
            .and_then(|m| m.with_input_fact(0, f32::fact([1, 146, 2]).into()))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| format!("loading face_blendshapes.onnx: {e:#}"))?;
        Ok(BlendshapeNet { plan })
    }

    /// Scores for the 146 subset points (pixel x, y, in [`SUBSET`] order).
    pub fn scores(&self, points: &[[f32; 2]; 146]) -> Result<[f32; 52], String> {
        let flat: Vec<f32> = points.iter().flat_map(|p| [p[0], p[1]]).collect();
        let input = Tensor::from_shape(&[1, 146, 2], &flat).map_err(|e| e.to_string())?;
        let out = self
            .plan
            .run(tvec!(input.into()))
            .map_err(|e| e.to_string())?;
        let view = out[0]
            .to_plain_array_view::<f32>()
            .map_err(|e| e.to_string())?;
        let mut scores = [0f32; 52];
        for (s, v) in scores.iter_mut().zip(view.iter()) {
            *s = *v;
        }
        Ok(scores)
    }

    /// Scores for a full set of 478 landmarks (pixel x, y; z is ignored).
    pub fn scores_for_landmarks(&self, landmarks: &[[f32; 3]]) -> Result<[f32; 52], String> {
        if landmarks.len() < 478 {
            return Err(format!(
                "the network needs 478 landmarks, got {}",
                landmarks.len()
            ));
        }
        let points: [[f32; 2]; 146] =
            std::array::from_fn(|k| [landmarks[SUBSET[k]][0], landmarks[SUBSET[k]][1]]);
        self.scores(&points)
    }
}
