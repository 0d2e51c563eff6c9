//! The inner-brow lowering that ICT-FaceKit's brow scan lacks. FACS AU 4 (brow lowerer,
//! corrugator and depressor supercilii) pulls the inner ends of the brows down and toward each
//! other; ICT's `browDown` scan moves the middle and outer brow most (0.92 cm at vertex 334) and
//! the inner end least (0.38 cm at 285), which reads as worried, not angry (docs/RIG.md). This
//! adds to each side's `browDown` a smooth field centred on that side's inner brow head: down
//! and medial, fading with distance, above the upper lid only (the lid margin keeps its place)
//! and gentler at the midline (the skin between the brows is pulled, not folded).

use super::rig;

/// Downward motion at the inner brow head at weight 1, before the weight-scale calibration, cm.
pub const INNER_DROP_CM: f32 = 0.3;
/// Medial motion at the inner brow head at weight 1, before the calibration, cm.
pub const INNER_PULL_CM: f32 = 0.15;
/// Radius (Gaussian σ) of the field around the inner brow head, cm.
const RADIUS_CM: f32 = 1.4;
/// Height above the upper lid's middle vertex over which the field fades in, cm.
const LID_FADE_CM: f32 = 0.8;

/// Vertices of each side's inner brow head, its upper lid's middle vertex and its `browDown`
/// shape (the subject's left, then right).
const SIDES: [(&str, [usize; 2], usize); 2] = [
    ("browDownLeft", [285, 336], 386),
    ("browDownRight", [55, 107], 159),
];

/// Vertices on the midline between the eyes (nose root, glabella).
const MIDLINE: [usize; 2] = [6, 168];

fn smoothstep(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Adds the inner-brow lowering to the `browDown` shapes of `deltas` (52 × 468, ARKit order) of
/// the face `neutral` (468 vertices, cm, canonical axes: x across, y up).
pub fn add_inner_brow_lowering(neutral: &[[f32; 3]], deltas: &mut [Vec<[f32; 3]>]) {
    let mid = MIDLINE.iter().map(|&i| neutral[i][0]).sum::<f32>() / MIDLINE.len() as f32;
    for (name, head, lid) in SIDES {
        let k = rig::index(name).expect("ARKit name");
        let centre: [f32; 3] =
            std::array::from_fn(|a| (neutral[head[0]][a] + neutral[head[1]][a]) / 2.0);
        let side = (centre[0] - mid).signum();
        let lid_y = neutral[lid][1];
        for (p, d) in neutral.iter().zip(deltas[k].iter_mut()) {
            let across = (p[0] - mid) * side;
            // Each side owns its half; the midline is shared half and half.
            let own = smoothstep(across + 0.5);
            let r2: f32 = (0..3).map(|a| (p[a] - centre[a]).powi(2)).sum();
            let w = (-r2 / (2.0 * RADIUS_CM * RADIUS_CM)).exp()
                * smoothstep((p[1] - lid_y) / LID_FADE_CM)
                * own;
            d[1] -= INNER_DROP_CM * w * (0.3 + 0.7 * smoothstep(across / 1.2));
            d[0] -= INNER_PULL_CM * w * side * smoothstep(across);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::face::CanonicalMesh;

    #[test]
    fn the_inner_brow_drops_and_draws_in_while_the_lids_and_outer_brow_keep_their_place() {
        let neutral = CanonicalMesh::bundled().positions;
        let mut deltas = vec![vec![[0.0f32; 3]; neutral.len()]; rig::ARKIT.len()];
        add_inner_brow_lowering(&neutral, &mut deltas);
        let left = &deltas[rig::index("browDownLeft").unwrap()];
        let right = &deltas[rig::index("browDownRight").unwrap()];
        // Inner heads: down by most of the drop, toward the midline.
        assert!(left[285][1] < -0.6 * INNER_DROP_CM, "{:?}", left[285]);
        assert!(right[55][1] < -0.6 * INNER_DROP_CM, "{:?}", right[55]);
        let mid = (neutral[6][0] + neutral[168][0]) / 2.0;
        assert!(left[285][0] * (neutral[285][0] - mid) < 0.0);
        assert!(right[55][0] * (neutral[55][0] - mid) < 0.0);
        // Outer brow ends (300, 70) move less than a third as much; the lid margins not at all.
        assert!(left[300][1].abs() < left[285][1].abs() / 3.0);
        assert!(right[70][1].abs() < right[55][1].abs() / 3.0);
        for i in [159, 145, 386, 374, 33, 133, 263, 362] {
            assert!(
                left[i][1].abs() < 1e-3 && right[i][1].abs() < 1e-3,
                "lid vertex {i}"
            );
        }
        // One side's field leaves the other side's brow alone.
        assert!(left[55][1].abs() < 1e-3 && right[285][1].abs() < 1e-3);
        // The midline moves by the same amount under either side, and less than the heads.
        let (l, r) = (left[9][1], right[9][1]);
        assert!((l - r).abs() < 0.02 && l > left[285][1], "{l} {r}");
    }
}
