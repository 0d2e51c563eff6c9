//! Calibrated shapes: biharmonic deformations whose handle displacements were tuned against
//! MediaPipe's blendshape network by `examples/calibrate_shapes.rs` and stored in
//! `assets/face/calibrated_shapes.json`. A `…Right` shape without an entry of its own is the
//! mirror of its `…Left` entry.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::deform::Deformer;

/// The bundled calibration table (made by our code; see the module docs).
pub const JSON: &str = include_str!("../../assets/face/calibrated_shapes.json");

/// One handle: a vertex and its displacement at weight 1.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Handle {
    /// Mesh vertex id.
    pub vertex: usize,
    /// Displacement, cm (x right of the subject's left, y up, z toward the camera).
    pub move_cm: [f64; 3],
}

/// A calibrated shape: handles, vertices held still, and the support radius (cm).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Calibrated {
    /// Vertices that never move.
    pub anchors: Vec<usize>,
    /// Vertices farther than this from every handle stay too, cm.
    pub radius: f64,
    /// The handles.
    pub handles: Vec<Handle>,
}

/// The bundled table, by ARKit name.
pub fn table() -> Result<BTreeMap<String, Calibrated>, String> {
    serde_json::from_str(JSON).map_err(|e| format!("calibrated_shapes.json: {e}"))
}

/// Mirror of a vertex across the midline (nearest vertex to (−x, y, z)).
pub fn mirror(d: &Deformer, i: usize) -> usize {
    let p = d.positions[i];
    let target = Vector3::new(-p.x, p.y, p.z);
    (0..d.positions.len())
        .min_by(|&a, &b| {
            (d.positions[a] - target)
                .norm()
                .total_cmp(&(d.positions[b] - target).norm())
        })
        .expect("mesh has vertices")
}

/// The displacement of every vertex for `name`, if the table calibrates it (directly or as the
/// mirror of its left twin).
pub fn build(
    table: &BTreeMap<String, Calibrated>,
    name: &str,
    d: &Deformer,
) -> Option<Vec<Vector3<f64>>> {
    let (entry, mirrored) = match table.get(name) {
        Some(e) => (e, false),
        None if name.ends_with("Right") => (table.get(&name.replace("Right", "Left"))?, true),
        None => return None,
    };
    let handles: BTreeMap<usize, Vector3<f64>> = entry
        .handles
        .iter()
        .map(|h| {
            let [x, y, z] = h.move_cm;
            if mirrored {
                (mirror(d, h.vertex), Vector3::new(-x, y, z))
            } else {
                (h.vertex, Vector3::new(x, y, z))
            }
        })
        .collect();
    let anchors: Vec<usize> = if mirrored {
        entry.anchors.iter().map(|&a| mirror(d, a)).collect()
    } else {
        entry.anchors.clone()
    };
    Some(d.biharmonic(&handles, &anchors, entry.radius))
}
