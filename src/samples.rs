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
