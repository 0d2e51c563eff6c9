//! Paths of the media bundled in `samples/`.

use std::path::PathBuf;

/// The `samples/` folder of the source tree (where `cargo run` and the tests find it).
pub fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples")
}

/// The demo clip: the astronaut photo with gentle head motion and an audio track.
pub fn demo_clip() -> PathBuf {
    dir().join("astronaut_motion.mp4")
}

/// The public-domain astronaut photo (Eileen Collins, NASA).
pub fn astronaut() -> PathBuf {
    dir().join("astronaut.png")
}

/// The "carphone" test sequence: a person talking in a car, 176×144.
pub fn carphone() -> PathBuf {
    dir().join("carphone_pristine.mp4")
}

/// The example project of the carphone sequence, tracked (`projects/carphone.ron`).
pub fn carphone_project() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron")
}

/// Saves a copy of the carphone example project into `dir` (as `carphone.ron`, its video path
/// made absolute so that the copy still finds the sample) and returns its path: a tracked
/// project for tests and examples to edit freely.
pub fn copy_carphone_project(
    dir: &std::path::Path,
) -> Result<PathBuf, crate::project::ProjectError> {
    let original = carphone_project();
    let mut p = crate::project::Project::load(&original)?;
    p.source.path = p
        .source_path(&original)
        .canonicalize()
        .unwrap_or(p.source.path);
    let path = dir.join("carphone.ron");
    p.save(&path)?;
    Ok(path)
}
