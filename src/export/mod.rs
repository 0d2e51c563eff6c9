//! Exports from a project: blendshape curves for animation tools and the edited video.

pub mod curves;
pub mod video;
