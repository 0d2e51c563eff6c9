//! Exports from a project: blendshape curves for animation tools, the edited video and the
//! interactive preview of one edited frame.

pub mod curves;
pub mod preview;
pub mod readback;
pub mod still;
pub mod strength;
pub mod video;
