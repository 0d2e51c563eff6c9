//! The bundled MediaPipe models (converted to ONNX by `assets/models/prepare_models.sh`), embedded
//! in the binary, hash-checked and run with tract.

use std::io::Cursor;
use std::sync::Arc;

use sha2::{Digest, Sha256};
use tract_onnx::prelude::*;

use super::mesh::{MeshOutput, Refinements};
use super::{MeshModel, TrackError, ops};

type Plan = Arc<TypedRunnableModel>;

/// One embedded model file: name, bytes and the sha256 recorded in `assets/models/SHA256SUMS`.
pub struct Asset {
    /// File name in `assets/models/`.
    pub name: &'static str,
    /// The file's bytes.
    pub bytes: &'static [u8],
    /// Its recorded sha256 (hex).
    pub sha256: &'static str,
}

/// The three model files.
pub const ASSETS: [Asset; 3] = [
    Asset {
        name: "face_detection_short_range.onnx",
        bytes: include_bytes!("../../assets/models/face_detection_short_range.onnx"),
        sha256: "b7aea13b3100b36432e6501f4ed910b2343d8986c5c12ece9ecbbc55cdda6344",
    },
    Asset {
        name: "face_landmark.onnx",
        bytes: include_bytes!("../../assets/models/face_landmark.onnx"),
        sha256: "d039a881203e5bf4c30c734ac564331859dfa05ceadd6677c45e8a0c446cc7a9",
    },
    Asset {
        name: "face_landmark_with_attention.onnx",
        bytes: include_bytes!("../../assets/models/face_landmark_with_attention.onnx"),
        sha256: "3af1ab6353314ac97b8ed82e68672033e0b158d906b50cb26585c9d237628458",
    },
];

/// Hex sha256 of some bytes.
pub fn asset_sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Which network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    /// The face detector.
    Detector,
    /// A face-mesh network.
    Mesh(MeshModel),
}

/// The loaded, optimised networks a tracker needs.
pub struct Models {
    detector: Plan,
    mesh: Plan,
}

fn load(asset: &Asset, side: usize) -> Result<Plan, TrackError> {
    if asset_sha256(asset.bytes) != asset.sha256 {
        return Err(TrackError::Asset(asset.name));
    }
    let err = |e: TractError| TrackError::Inference(format!("{}: {e:#}", asset.name));
    let mut onnx = tract_onnx::onnx();
    ops::register(&mut onnx);
    let model = onnx
        .model_for_read(&mut Cursor::new(asset.bytes))
        .map_err(err)?
        .with_input_fact(0, f32::fact([1, side, side, 3]).into())
        .map_err(err)?
        .into_optimized()
        .map_err(err)?
        .into_runnable()
        .map_err(err)?;
    Ok(model)
}

impl Models {
    /// Loads the detector and one mesh network.
    pub fn load(mesh: MeshModel) -> Result<Self, TrackError> {
        let (asset, _) = match mesh {
            MeshModel::Mesh468 => (&ASSETS[1], 468),
            MeshModel::Mesh478 => (&ASSETS[2], 478),
        };
        Ok(Models {
            detector: load(&ASSETS[0], super::detect::INPUT)?,
            mesh: load(asset, super::mesh::INPUT)?,
        })
    }

    /// Runs a network on one NHWC image tensor and returns every output, flattened.
    pub fn run(
        &self,
        model: Model,
        input: Vec<f32>,
        shape: [usize; 4],
    ) -> Result<Vec<Vec<f32>>, TrackError> {
        let plan = match model {
            Model::Detector => &self.detector,
            Model::Mesh(_) => &self.mesh,
        };
        let err = |e: TractError| TrackError::Inference(format!("{e:#}"));
        let tensor = Tensor::from_shape(&shape, &input).map_err(err)?;
        let outputs = plan.run(tvec!(tensor.into())).map_err(err)?;
        outputs
            .iter()
            .map(|t| {
                t.to_plain_array_view::<f32>()
                    .map(|v| v.iter().copied().collect())
                    .map_err(err)
            })
            .collect()
    }
}

fn pairs<const D: usize>(flat: &[f32]) -> Vec<[f32; D]> {
    flat.chunks_exact(D)
        .map(|c| std::array::from_fn(|i| c[i]))
        .collect()
}

/// Interprets a mesh network's outputs (in the graph's output order).
pub fn mesh_output(model: MeshModel, out: &[Vec<f32>]) -> MeshOutput {
    match model {
        MeshModel::Mesh468 => MeshOutput {
            mesh: pairs::<3>(&out[0]),
            refinements: None,
            presence_logit: out[1][0],
        },
        MeshModel::Mesh478 => MeshOutput {
            mesh: pairs::<3>(&out[0]),
            refinements: Some(Refinements {
                lips: pairs::<2>(&out[1]),
                left_eye: pairs::<2>(&out[2]),
                right_eye: pairs::<2>(&out[3]),
                left_iris: pairs::<2>(&out[4]),
                right_iris: pairs::<2>(&out[5]),
            }),
            presence_logit: out[6][0],
        },
    }
}
