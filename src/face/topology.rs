//! Named vertex sets of the canonical mesh and the template with mouth and eye openings cut.
//!
//! All indices are MediaPipe landmark ids. Left/right are the subject's (+x = left).

use std::collections::{BTreeSet, HashMap};

use super::canonical::CanonicalMesh;

/// Upper inner lip contour, corner to corner.
pub const INNER_LIP_UPPER: [usize; 11] = [78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308];
/// Lower inner lip contour, corner to corner.
pub const INNER_LIP_LOWER: [usize; 11] = [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308];
/// Upper outer lip contour, corner to corner.
pub const OUTER_LIP_UPPER: [usize; 11] = [61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291];
/// Lower outer lip contour, corner to corner.
pub const OUTER_LIP_LOWER: [usize; 11] = [61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291];
/// The upper lip's two middle rings (next to the outer and to the inner contour), corner to corner.
pub const MIDDLE_LIP_UPPER: [[usize; 11]; 2] = [
    [76, 184, 74, 73, 72, 11, 302, 303, 304, 408, 306],
    [62, 183, 42, 41, 38, 12, 268, 271, 272, 407, 292],
];
/// The lower lip's two middle rings, corner to corner.
pub const MIDDLE_LIP_LOWER: [[usize; 11]; 2] = [
    [76, 77, 90, 180, 85, 16, 315, 404, 320, 307, 306],
    [62, 96, 89, 179, 86, 15, 316, 403, 319, 325, 292],
];
/// Where the inner and the next lip ring meet at each mouth corner (subject's right: 78, 62;
/// left: 308, 292): the triangles around them are slivers of about 3 mm² inside the mouth's
/// contour that two mouth shapes can turn over without anything visible tearing.
pub const COMMISSURE: [usize; 4] = [78, 62, 308, 292];
/// The paper's four key lip vertices (Eq. 6): middle of the upper lip outer and inner, middle of
/// the lower lip inner and outer.
pub const LIP_KEY_VERTICES: [usize; 4] = [0, 13, 14, 17];
/// Mouth corners (subject's right, left).
pub const MOUTH_CORNERS: [usize; 2] = [61, 291];

/// Subject's right eye, upper lid contour (outer corner 33 to inner corner 133).
pub const RIGHT_EYE_UPPER: [usize; 9] = [33, 246, 161, 160, 159, 158, 157, 173, 133];
/// Subject's right eye, lower lid contour.
pub const RIGHT_EYE_LOWER: [usize; 9] = [33, 7, 163, 144, 145, 153, 154, 155, 133];
/// Subject's left eye, upper lid contour (outer corner 263 to inner corner 362).
pub const LEFT_EYE_UPPER: [usize; 9] = [263, 466, 388, 387, 386, 385, 384, 398, 362];
/// Subject's left eye, lower lid contour.
pub const LEFT_EYE_LOWER: [usize; 9] = [263, 249, 390, 373, 374, 380, 381, 382, 362];

/// Subject's right brow, upper edge (outer to inner).
pub const RIGHT_BROW_UPPER: [usize; 5] = [70, 63, 105, 66, 107];
/// Subject's right brow, lower edge (outer to inner).
pub const RIGHT_BROW_LOWER: [usize; 5] = [46, 53, 52, 65, 55];
/// Subject's left brow, upper edge (outer to inner).
pub const LEFT_BROW_UPPER: [usize; 5] = [300, 293, 334, 296, 336];
/// Subject's left brow, lower edge (outer to inner).
pub const LEFT_BROW_LOWER: [usize; 5] = [276, 283, 282, 295, 285];

/// Face contour (the mesh's outer boundary), clockwise from the forehead top 10.
pub const FACE_OVAL: [usize; 36] = [
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377, 152,
    148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
];
/// Jaw line: the lower face contour from the right cheek (234) over the chin (152) to the left (454).
pub const JAW_LINE: [usize; 21] = [
    234, 93, 132, 58, 172, 136, 150, 149, 176, 148, 152, 377, 400, 378, 379, 365, 397, 288, 361,
    323, 454,
];
/// Nose tip.
pub const NOSE_TIP: usize = 1;
/// Chin.
pub const CHIN: usize = 152;

/// The nose base (subnasale and the nostrils' lower rims): rigid with the upper teeth.
pub const NOSE_BASE: [usize; 3] = [2, 97, 326];

/// The outer eye corners (subject's right, left).
pub const OUTER_EYE_CORNERS: (usize, usize) = (33, 263);

fn union(parts: &[&[usize]]) -> BTreeSet<usize> {
    parts.iter().flat_map(|p| p.iter().copied()).collect()
}

/// The inner-lip ring (20 vertices).
pub fn inner_lip_ring() -> BTreeSet<usize> {
    union(&[&INNER_LIP_UPPER, &INNER_LIP_LOWER])
}

/// One eye's lid contour (16 vertices): `left` is the subject's left eye.
pub fn eye_ring(left: bool) -> BTreeSet<usize> {
    if left {
        union(&[&LEFT_EYE_UPPER, &LEFT_EYE_LOWER])
    } else {
        union(&[&RIGHT_EYE_UPPER, &RIGHT_EYE_LOWER])
    }
}

/// The mesh with the mouth and eye openings cut, and its adjacency.
#[derive(Clone, Debug)]
pub struct Template {
    /// The canonical mesh the template comes from.
    pub mesh: CanonicalMesh,
    /// Triangles with the 46 that span the inner lips and the eyes removed (852).
    pub triangles: Vec<[u32; 3]>,
    /// Neighbouring vertices of each vertex (over the cut triangles).
    pub neighbours: Vec<BTreeSet<usize>>,
}

impl Template {
    /// Cuts the openings of a canonical mesh.
    pub fn new(mesh: CanonicalMesh) -> Self {
        let rings = [inner_lip_ring(), eye_ring(false), eye_ring(true)];
        let triangles: Vec<[u32; 3]> = mesh
            .triangles
            .iter()
            .copied()
            .filter(|t| {
                !rings
                    .iter()
                    .any(|r| t.iter().all(|&v| r.contains(&(v as usize))))
            })
            .collect();
        let mut neighbours = vec![BTreeSet::new(); mesh.positions.len()];
        for t in &triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                neighbours[a].insert(b);
                neighbours[b].insert(a);
            }
        }
        Template {
            mesh,
            triangles,
            neighbours,
        }
    }

    /// The triangles the rig's fold guard watches: all but the commissure slivers
    /// ([`COMMISSURE`]).
    pub fn guarded_triangles(&self) -> Vec<[u32; 3]> {
        self.triangles
            .iter()
            .copied()
            .filter(|t| !t.iter().any(|&v| COMMISSURE.contains(&(v as usize))))
            .collect()
    }

    /// The bundled canonical mesh, cut.
    pub fn bundled() -> Self {
        Self::new(CanonicalMesh::bundled())
    }

    /// Closed boundary loops (vertex cycles along edges used by one triangle only).
    pub fn boundary_loops(&self) -> Vec<Vec<usize>> {
        let mut count: HashMap<(usize, usize), usize> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let mut next: HashMap<usize, Vec<usize>> = HashMap::new();
        for (&(a, b), &n) in &count {
            if n == 1 {
                next.entry(a).or_default().push(b);
                next.entry(b).or_default().push(a);
            }
        }
        let mut seen = BTreeSet::new();
        let mut loops = Vec::new();
        let mut starts: Vec<usize> = next.keys().copied().collect();
        starts.sort_unstable();
        for start in starts {
            if seen.contains(&start) {
                continue;
            }
            let mut cycle = vec![start];
            seen.insert(start);
            let mut current = start;
            while let Some(&n) = next[&current].iter().find(|n| !seen.contains(n)) {
                seen.insert(n);
                cycle.push(n);
                current = n;
            }
            loops.push(cycle);
        }
        loops
    }

    /// Vertices within `rings` edge steps of a set (the set included).
    pub fn grow(&self, seed: &BTreeSet<usize>, rings: usize) -> BTreeSet<usize> {
        let mut region = seed.clone();
        for _ in 0..rings {
            let frontier: Vec<usize> = region
                .iter()
                .flat_map(|&v| self.neighbours[v].iter().copied())
                .collect();
            region.extend(frontier);
        }
        region
    }

    /// The region around one eye: its lid contour and two rings of neighbours.
    pub fn eye_region(&self, left: bool) -> BTreeSet<usize> {
        self.grow(&eye_ring(left), 2)
    }
}
