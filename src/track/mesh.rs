//! Face-mesh post-processing: refinement of the attention model's lips, eyes and irises, and the
//! projection of crop coordinates back into the image.

use super::Roi;

/// Mesh input size.
pub const INPUT: usize = 192;

/// Mesh indices overwritten by the attention model's 80 lip points.
pub const LIPS: [usize; 80] = [
    61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291, 185, 40, 39, 37, 0, 267, 269, 270, 409, 78,
    95, 88, 178, 87, 14, 317, 402, 318, 324, 308, 191, 80, 81, 82, 13, 312, 311, 310, 415, 76, 77,
    90, 180, 85, 16, 315, 404, 320, 307, 306, 184, 74, 73, 72, 11, 302, 303, 304, 408, 62, 96, 89,
    179, 86, 15, 316, 403, 319, 325, 292, 183, 42, 41, 38, 12, 268, 271, 272, 407,
];

/// Mesh indices overwritten by the image-left eye tensor (the subject's right eye).
pub const LEFT_EYE: [usize; 71] = [
    33, 7, 163, 144, 145, 153, 154, 155, 133, 246, 161, 160, 159, 158, 157, 173, 130, 25, 110, 24,
    23, 22, 26, 112, 243, 247, 30, 29, 27, 28, 56, 190, 226, 31, 228, 229, 230, 231, 232, 233, 244,
    113, 225, 224, 223, 222, 221, 189, 35, 124, 46, 53, 52, 65, 143, 111, 117, 118, 119, 120, 121,
    128, 245, 156, 70, 63, 105, 66, 107, 55, 193,
];

/// Mesh indices overwritten by the image-right eye tensor (the subject's left eye).
pub const RIGHT_EYE: [usize; 71] = [
    263, 249, 390, 373, 374, 380, 381, 382, 362, 466, 388, 387, 386, 385, 384, 398, 359, 255, 339,
    254, 253, 252, 256, 341, 463, 467, 260, 259, 257, 258, 286, 414, 446, 261, 448, 449, 450, 451,
    452, 453, 464, 342, 445, 444, 443, 442, 441, 413, 265, 353, 276, 283, 282, 295, 372, 340, 346,
    347, 348, 349, 350, 357, 465, 383, 300, 293, 334, 296, 336, 285, 417,
];

/// Raw outputs of a mesh model for one crop, in 192-px crop coordinates.
pub struct MeshOutput {
    /// 468 × (x, y, z).
    pub mesh: Vec<[f32; 3]>,
    /// Attention model only: lips 80, left eye 71, right eye 71, left iris 5, right iris 5 (x, y).
    pub refinements: Option<Refinements>,
    /// Face presence logit.
    pub presence_logit: f32,
}

/// The attention model's extra outputs.
pub struct Refinements {
    /// 80 lip points.
    pub lips: Vec<[f32; 2]>,
    /// 71 image-left eye points.
    pub left_eye: Vec<[f32; 2]>,
    /// 71 image-right eye points.
    pub right_eye: Vec<[f32; 2]>,
    /// 5 image-left iris points.
    pub left_iris: Vec<[f32; 2]>,
    /// 5 image-right iris points.
    pub right_iris: Vec<[f32; 2]>,
}

/// Combines the mesh and refinements (478 points when refined, else 468), still in crop pixels.
pub fn refine(out: &MeshOutput) -> Vec<[f32; 3]> {
    let mut points = out.mesh.clone();
    let Some(r) = &out.refinements else {
        return points;
    };
    for (table, pts) in [
        (&LIPS[..], &r.lips),
        (&LEFT_EYE[..], &r.left_eye),
        (&RIGHT_EYE[..], &r.right_eye),
    ] {
        for (&i, p) in table.iter().zip(pts.iter()) {
            points[i][0] = p[0];
            points[i][1] = p[1];
        }
    }
    // Iris depth: the mean depth of the first 16 points of that eye's contour.
    for (table, iris) in [
        (&LEFT_EYE[..16], &r.left_iris),
        (&RIGHT_EYE[..16], &r.right_iris),
    ] {
        let z = table.iter().map(|&i| points[i][2]).sum::<f32>() / 16.0;
        for p in iris.iter() {
            points.push([p[0], p[1], z]);
        }
    }
    points
}

/// Maps crop points (192-px units) into image pixels through the crop's ROI; z is scaled like x.
pub fn project(points: &[[f32; 3]], roi: &Roi) -> Vec<[f32; 3]> {
    let (sin, cos) = roi.rotation.sin_cos();
    let s = INPUT as f32;
    points
        .iter()
        .map(|p| {
            let (x, y) = (p[0] / s - 0.5, p[1] / s - 0.5);
            let rx = cos * x - sin * y;
            let ry = sin * x + cos * y;
            [
                rx * roi.width + roi.cx,
                ry * roi.height + roi.cy,
                p[2] / s * roi.width,
            ]
        })
        .collect()
}
