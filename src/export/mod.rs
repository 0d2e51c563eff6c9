//! Exports from a project: blendshape curves for animation tools (and, in later stages, the
//! edited video and render passes).

pub mod curves;
