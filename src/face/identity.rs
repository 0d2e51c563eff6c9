//! A subject's neutral face B0 from tracked frames: each frame's landmarks aligned to the
//! canonical mesh by weighted Procrustes on MediaPipe's 33 rigid basis landmarks, the frames with
//! the least expression selected, and their per-vertex median taken.

use nalgebra::{Matrix3, Vector3};

use super::canonical::CanonicalMesh;

/// A similarity transform `x ↦ s·R·x + t`.
#[derive(Clone, Copy, Debug)]
pub struct Similarity {
    /// Scale.
    pub scale: f64,
    /// Rotation.
    pub rotation: Matrix3<f64>,
    /// Translation.
    pub translation: Vector3<f64>,
}

impl Similarity {
    /// Applies the transform.
    pub fn apply(&self, p: Vector3<f64>) -> Vector3<f64> {
        self.rotation * p * self.scale + self.translation
    }
}

/// Tracked landmarks (image pixels, y down, z more negative toward the camera) in a right-handed
/// y-up, z-toward-camera frame like the canonical mesh's.
pub fn model_frame(points: &[[f32; 3]]) -> Vec<Vector3<f64>> {
    points
        .iter()
        .map(|p| Vector3::new(f64::from(p[0]), -f64::from(p[1]), -f64::from(p[2])))
        .collect()
}

/// Weighted Umeyama alignment of `from` onto `to` over the weighted landmark ids.
pub fn align(from: &[Vector3<f64>], to: &[Vector3<f64>], weights: &[(usize, f32)]) -> Similarity {
    let total: f64 = weights
        .iter()
        .map(|w| f64::from(w.1))
        .sum::<f64>()
        .max(1e-12);
    let mean = |pts: &[Vector3<f64>]| {
        weights
            .iter()
            .map(|&(i, w)| pts[i] * f64::from(w))
            .fold(Vector3::zeros(), |a, b| a + b)
            / total
    };
    let (mf, mt) = (mean(from), mean(to));
    let mut cov = Matrix3::zeros();
    let mut var = 0.0;
    for &(i, w) in weights {
        let (a, b) = (from[i] - mf, to[i] - mt);
        cov += b * a.transpose() * f64::from(w);
        var += a.norm_squared() * f64::from(w);
    }
    cov /= total;
    var /= total;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u.expect("U"), svd.v_t.expect("V^T"));
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let rotation = u * d * vt;
    let scale = (svd.singular_values.component_mul(&d.diagonal())).sum() / var.max(1e-12);
    Similarity {
        scale,
        rotation,
        translation: mt - rotation * mf * scale,
    }
}

/// The result of a neutral estimate.
#[derive(Clone, Debug)]
pub struct NeutralEstimate {
    /// The subject's neutral, 468 vertices in cm in the canonical frame.
    pub neutral: Vec<[f32; 3]>,
    /// Frames the median was taken over.
    pub frames_used: usize,
    /// Frames offered.
    pub frames_seen: usize,
}

/// Expression energy of an aligned frame: how far its mouth and lid openings are from the
/// canonical neutral's, in cm.
fn expression_energy(p: &[Vector3<f64>], canonical: &[Vector3<f64>]) -> f64 {
    [(13, 14), (0, 17), (61, 291), (159, 145), (386, 374)]
        .iter()
        .map(|&(a, b)| ((p[a] - p[b]).norm() - (canonical[a] - canonical[b]).norm()).abs())
        .sum()
}

/// Estimates the neutral from tracked frames (each 468 or 478 landmarks in image pixels), using the
/// quarter of the frames with the least expression (at least one).
pub fn estimate_neutral(
    frames: &[&[[f32; 3]]],
    canonical: &CanonicalMesh,
) -> Option<NeutralEstimate> {
    if frames.is_empty() {
        return None;
    }
    let target: Vec<Vector3<f64>> = canonical
        .positions
        .iter()
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    let mut aligned: Vec<(f64, Vec<Vector3<f64>>)> = frames
        .iter()
        .filter(|f| f.len() >= 468)
        .map(|f| {
            let pts = model_frame(&f[..468]);
            let sim = align(&pts, &target, &canonical.procrustes_basis);
            let moved: Vec<Vector3<f64>> = pts.iter().map(|p| sim.apply(*p)).collect();
            (expression_energy(&moved, &target), moved)
        })
        .collect();
    if aligned.is_empty() {
        return None;
    }
    aligned.sort_by(|a, b| a.0.total_cmp(&b.0));
    let used = aligned.len().div_ceil(4);
    let mut neutral = vec![[0f32; 3]; 468];
    let mut column = Vec::with_capacity(used);
    for (v, out) in neutral.iter_mut().enumerate() {
        for axis in 0..3 {
            column.clear();
            column.extend(aligned[..used].iter().map(|(_, p)| p[v][axis]));
            column.sort_by(f64::total_cmp);
            out[axis] = column[column.len() / 2] as f32;
        }
    }
    Some(NeutralEstimate {
        neutral,
        frames_used: used,
        frames_seen: aligned.len(),
    })
}
