//! moodshift: post-production facial expression editing for video.
//!
//! The pipeline runs one way through these stages; each is a module:
//! media → track → fit → project → mapping → transform → render/composite → export.
//! The media and tracking stages exist so far (see `docs/ARCHITECTURE.md`).

pub mod appearance;
pub mod bench;
pub mod composite;
pub mod export;
pub mod face;
pub mod fit;
pub mod mapping;
pub mod media;
pub mod project;
pub mod render;
pub mod samples;
pub mod track;
pub mod transform;
