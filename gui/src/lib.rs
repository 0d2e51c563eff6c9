//! `moodshift-gui`: the desktop editor over a moodshift project — viewer, timeline, segment
//! inspector, curves panel and exports. All processing comes from the `moodshift` library.

pub mod curves;
pub mod document;
pub mod editor;
pub mod jobs;
pub mod recent;
pub mod timeline;
pub mod viewer;
pub mod worker;

pub use editor::Editor;
