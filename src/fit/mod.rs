//! 3-D facial performance reconstruction (paper §3): per clip the camera's focal length and the
//! subject's identity, per frame the head pose and the 52 expression weights, fitted to the
//! tracked landmarks.

pub mod camera;
pub mod clip;
pub mod frame;
pub mod gaze;
pub mod pose;

pub use camera::Camera;
pub use clip::{
    ClipFit, FrameFit, NEUTRAL_SMILE, Presence, fit_clip, fit_clip_with_identity,
    fit_clip_with_rig, unsmiling_neutral,
};
pub use frame::{FitModel, FitSettings, FrameState};
pub use pose::Pose;
