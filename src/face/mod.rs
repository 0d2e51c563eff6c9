//! The face model: MediaPipe's canonical face mesh (468 vertices, vertex id = landmark id) and its
//! named vertex sets, and the ARKit-named delta-blendshape rig on it (ICT-FaceKit's scanned
//! expressions, transferred by [`ict`]).

pub mod blendshapes;
pub mod canonical;
pub mod check;
pub mod deform;
pub mod ict;
pub mod identity;
pub mod rig;
pub mod sheet;
pub mod teeth;
pub mod topology;
pub mod transfer;

pub use canonical::CanonicalMesh;
pub use topology::Template;
