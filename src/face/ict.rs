//! ICT-FaceKit's light model (USC Institute for Creative Technologies, MIT licence) and the
//! transfer of its 53 scanned expressions onto MediaPipe's canonical mesh.
//!
//! This is the build step behind `assets/face/ict_rig.bin` (`assets/face/prepare_ict_rig.sh`,
//! `examples/prepare_ict_rig.rs`); the program itself only reads that asset ([`super::rig`]).
//!
//! 1. **Similarity**: ICT's 68 Multi-PIE landmark vertices onto the corresponding MediaPipe
//!    landmarks (weighted Umeyama; the jaw contour counts less, it slides with the view).
//! 2. **Pose**: ICT's neutral has closed lips and wider eyes than the canonical face, so it is
//!    posed with a little `jawOpen` and `eyeBlink` until its lip and lid gaps match the
//!    canonical ones; those shapes' deltas are then scaled by `1 − pose`, so the canonical face
//!    plus the delta lands exactly on ICT's shape at weight 1.
//! 3. **Margins**: the visible lip and lid margins of the posed ICT face, found by slicing its
//!    surface (lowest point of the upper lip/lid, highest of the lower one, as seen from the
//!    front), give every MediaPipe inner-lip and lid-contour vertex its point on ICT's surface.
//! 4. **Non-rigid registration** of the canonical mesh onto ICT's surface: the margins and the
//!    brow, nose and outer-lip landmarks as strong handles, closest points on normal-compatible
//!    triangles for the rest, a bilaplacian smoothness term relaxed over 16 rounds.
//! 5. **Sampling**: every delta at each vertex's point on ICT's surface (barycentric), rotated and
//!    scaled by the similarity; `browInnerUp` and `cheekPuff` = `_L` + `_R`; the eight `eyeLook*` and `tongueOut`
//!    stay empty (gaze comes from the irises, there is no tongue).
//! 6. **Lid closure**: what remains of a lid gap at `eyeBlink` = 1 (the two eyes' outlines differ
//!    in shape) is closed by a biharmonic correction around the lids.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use nalgebra::Vector3;

use super::deform::Deformer;
use super::identity::{Similarity, align};
use super::rig::{ARKIT, NO_GEOMETRY};
use super::teeth::{JAW_SHAPES, Teeth};
use super::topology::{self, Template};

/// Vertices 0 … 9408 are ICT's face (the rest: head, neck, mouth socket, eyes, teeth).
pub const FACE_VERTICES: usize = 9409;

/// ICT's mouth interior: gums and tongue (vertices 14 062 … 17 038), then the teeth
/// (17 039 … 21 450).
pub const MOUTH_VERTICES: std::ops::Range<usize> = 14_062..21_451;

/// The first of ICT's teeth vertices.
pub const FIRST_TOOTH: usize = 17_039;

/// Interior triangles facing back more steeply than this (normal z, frontal view) are left out:
/// the tongue side of the teeth and the back of the gums never show through the lips.
const TEETH_MIN_FACING: f64 = -0.5;

/// MediaPipe landmark for each of the 68 Multi-PIE landmarks (jaw 0–16, brows 17–26, nose
/// 27–35, eyes 36–47, outer lips 48–59, inner lips 60–67).
pub const MULTI_PIE_TO_MEDIAPIPE: [usize; 68] = [
    162, 234, 93, 58, 172, 136, 149, 148, 152, 377, 378, 365, 397, 288, 323, 454, 389, 71, 63, 105,
    66, 107, 336, 296, 334, 293, 301, 168, 197, 5, 4, 75, 97, 2, 326, 305, 33, 160, 158, 133, 153,
    144, 362, 385, 387, 263, 373, 380, 61, 39, 37, 0, 267, 269, 291, 405, 314, 17, 84, 181, 78, 82,
    13, 312, 308, 317, 14, 87,
];

/// ICT-FaceKit's neutral head, its expression deltas and its landmark vertices.
#[derive(Clone, Debug)]
pub struct IctModel {
    /// Neutral vertex positions, cm (+y up, +z toward the viewer, +x the subject's left).
    pub positions: Vec<Vector3<f64>>,
    /// Polygons (mostly quads) as vertex indices.
    pub polygons: Vec<Vec<usize>>,
    /// Expressions by ICT name (`browDown_L`, …), deltas over all vertices (0 where absent).
    pub shapes: BTreeMap<String, Vec<Vector3<f64>>>,
    /// The 68 Multi-PIE landmarks as vertex ids.
    pub landmarks: Vec<usize>,
}

impl IctModel {
    /// Reads the compact extract in `dir` (`neutral.obj.gz`, `expressions.bin.gz`,
    /// `vertex_indices.json`, as in `../shared/face/ict-facekit/`).
    pub fn load(dir: &Path) -> Result<Self, String> {
        let gunzip = |name: &str| -> Result<Vec<u8>, String> {
            let path = dir.join(name);
            let file =
                std::fs::File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            let mut out = Vec::new();
            flate2::read::GzDecoder::new(file)
                .read_to_end(&mut out)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(out)
        };
        let obj = String::from_utf8(gunzip("neutral.obj.gz")?).map_err(|e| e.to_string())?;
        let index_path = dir.join("vertex_indices.json");
        let index = std::fs::read_to_string(&index_path)
            .map_err(|e| format!("{}: {e}", index_path.display()))?;
        Self::parse(&obj, &gunzip("expressions.bin.gz")?, &index)
    }

    /// Reads the kit's `generic_neutral_mesh.obj` text, the extract's `expressions.bin` and the
    /// kit's `vertex_indices.json` (all decompressed).
    pub fn parse(obj: &str, expressions: &[u8], index_json: &str) -> Result<Self, String> {
        let mut positions = Vec::new();
        let mut polygons = Vec::new();
        for line in obj.lines() {
            let mut it = line.split_whitespace();
            match it.next() {
                Some("v") => {
                    let c: Vec<f64> = it.take(3).filter_map(|x| x.parse().ok()).collect();
                    if c.len() != 3 {
                        return Err(format!("bad vertex line: {line}"));
                    }
                    positions.push(Vector3::new(c[0], c[1], c[2]));
                }
                Some("f") => {
                    let poly: Option<Vec<usize>> = it
                        .map(|t| t.split('/').next()?.parse::<usize>().ok()?.checked_sub(1))
                        .collect();
                    polygons.push(poly.ok_or_else(|| format!("bad face line: {line}"))?);
                }
                _ => {}
            }
        }
        let n = positions.len();
        if polygons.iter().flatten().any(|&v| v >= n) {
            return Err("a face refers to a missing vertex".into());
        }
        let index: serde_json::Value =
            serde_json::from_str(index_json).map_err(|e| format!("vertex_indices.json: {e}"))?;
        let landmarks: Vec<usize> = index["idx_to_landmark_verts"]
            .as_array()
            .ok_or("vertex_indices.json has no idx_to_landmark_verts")?
            .iter()
            .map(|v| v.as_u64().map(|v| v as usize).filter(|&v| v < n))
            .collect::<Option<_>>()
            .ok_or("bad landmark vertex")?;
        if landmarks.len() != 68 {
            return Err(format!("{} landmarks, expected 68", landmarks.len()));
        }
        let shapes = parse_expressions(expressions, n)?;
        Ok(IctModel {
            positions,
            polygons,
            shapes,
            landmarks,
        })
    }
}

/// `"ICTX"`, version, shape count, vertex count, then per shape: name, ids, deltas.
fn parse_expressions(b: &[u8], n: usize) -> Result<BTreeMap<String, Vec<Vector3<f64>>>, String> {
    let mut pos = 0usize;
    let mut take = |len: usize| -> Result<&[u8], String> {
        let out = b
            .get(pos..pos + len)
            .ok_or("expressions.bin is truncated")?;
        pos += len;
        Ok(out)
    };
    if take(4)? != b"ICTX" {
        return Err("expressions.bin does not start with ICTX".into());
    }
    let u32_at = |s: &[u8]| u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
    let _version = u32_at(take(4)?);
    let count = u32_at(take(4)?) as usize;
    let _vertices = u32_at(take(4)?);
    let mut shapes = BTreeMap::new();
    for _ in 0..count {
        let len = take(1)?[0] as usize;
        let name = String::from_utf8(take(len)?.to_vec()).map_err(|e| e.to_string())?;
        let m = u32_at(take(4)?) as usize;
        let ids: Vec<usize> = take(4 * m)?
            .chunks_exact(4)
            .map(|c| u32_at(c) as usize)
            .collect();
        let d = take(12 * m)?;
        let mut delta = vec![Vector3::zeros(); n];
        for (k, &i) in ids.iter().enumerate() {
            let f = |a: usize| {
                let o = 12 * k + 4 * a;
                f64::from(f32::from_le_bytes([d[o], d[o + 1], d[o + 2], d[o + 3]]))
            };
            *delta
                .get_mut(i)
                .ok_or_else(|| format!("{name}: vertex {i} out of range"))? =
                Vector3::new(f(0), f(1), f(2));
        }
        shapes.insert(name, delta);
    }
    Ok(shapes)
}

/// A point on a triangle of ICT's face: the triangle's vertices and barycentric weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The triangle's three vertex ids.
    pub vertices: [usize; 3],
    /// Barycentric weights (sum 1).
    pub weights: [f64; 3],
}

impl SurfacePoint {
    fn vertex(v: usize) -> Self {
        SurfacePoint {
            vertices: [v, v, v],
            weights: [1.0, 0.0, 0.0],
        }
    }

    /// Interpolates a per-vertex field at the point.
    pub fn at(&self, field: &[Vector3<f64>]) -> Vector3<f64> {
        (0..3).fold(Vector3::zeros(), |a, k| {
            a + field[self.vertices[k]] * self.weights[k]
        })
    }
}

/// ICT's face surface as triangles, with what closest-point queries need.
struct Surface {
    triangles: Vec<[usize; 3]>,
    corners: Vec<[Vector3<f64>; 3]>,
    normals: Vec<Vector3<f64>>,
    centres: Vec<Vector3<f64>>,
    radii: Vec<f64>,
}

impl Surface {
    fn new(triangles: Vec<[usize; 3]>, positions: &[Vector3<f64>]) -> Self {
        let corners: Vec<[Vector3<f64>; 3]> =
            triangles.iter().map(|t| t.map(|v| positions[v])).collect();
        let normals = corners
            .iter()
            .map(|[a, b, c]| (b - a).cross(&(c - a)).normalize())
            .collect();
        let centres: Vec<Vector3<f64>> =
            corners.iter().map(|[a, b, c]| (a + b + c) / 3.0).collect();
        let radii = corners
            .iter()
            .zip(&centres)
            .map(|(c, m)| c.iter().map(|p| (p - m).norm()).fold(0.0, f64::max))
            .collect();
        Surface {
            triangles,
            corners,
            normals,
            centres,
            radii,
        }
    }

    /// The closest point to `p` on a triangle whose normal is within `min_cos` of `normal`.
    fn closest(
        &self,
        p: Vector3<f64>,
        normal: Vector3<f64>,
        min_cos: f64,
    ) -> Option<(f64, SurfacePoint)> {
        let mut best: Option<(f64, SurfacePoint)> = None;
        for t in 0..self.triangles.len() {
            let bound = (self.centres[t] - p).norm() - self.radii[t];
            if best.is_some_and(|(d, _)| bound >= d) || self.normals[t].dot(&normal) < min_cos {
                continue;
            }
            let [a, b, c] = self.corners[t];
            let w = closest_on_triangle(p, a, b, c);
            let q = a * w[0] + b * w[1] + c * w[2];
            let d = (q - p).norm();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((
                    d,
                    SurfacePoint {
                        vertices: self.triangles[t],
                        weights: w,
                    },
                ));
            }
        }
        best
    }
}

/// Barycentric weights of the point of triangle `abc` closest to `p` (Ericson, *Real-Time
/// Collision Detection*, 5.1.5).
fn closest_on_triangle(
    p: Vector3<f64>,
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
) -> [f64; 3] {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let den = 1.0 / (va + vb + vc);
    let (v, w) = (vb * den, vc * den);
    [1.0 - v - w, v, w]
}

/// The point of a lip or lid margin at `x`: where the plane through `x` cuts the triangles of
/// `region`'s front-facing triangles, the lowest cut (`upper`) or the highest one — the edge a
/// frontal camera sees.
fn margin_at(
    positions: &[Vector3<f64>],
    region: &[[usize; 3]],
    x: f64,
    upper: bool,
) -> Option<SurfacePoint> {
    let mut best: Option<(f64, SurfacePoint)> = None;
    for t in region {
        // Only what a frontal camera can see: near the corners the lower lip's inside curls up
        // to meet the upper lip, higher than the visible margin but facing away.
        let [p0, p1, p2] = t.map(|v| positions[v]);
        if (p1 - p0).cross(&(p2 - p0)).z <= 0.0 {
            continue;
        }
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            let (xa, xb) = (positions[t[a]].x - x, positions[t[b]].x - x);
            if xa == xb || xa * xb > 0.0 {
                continue;
            }
            let u = xa / (xa - xb);
            let mut weights = [0.0; 3];
            weights[a] = 1.0 - u;
            weights[b] = u;
            let point = SurfacePoint {
                vertices: *t,
                weights,
            };
            let y = point.at(positions).y;
            let key = if upper { -y } else { y };
            if best.is_none_or(|(k, _)| key > k) {
                best = Some((key, point));
            }
        }
    }
    best.map(|b| b.1)
}

/// Which ICT face triangles make up the upper and lower lips and lids.
struct Regions {
    upper_lip: Vec<[usize; 3]>,
    lower_lip: Vec<[usize; 3]>,
    /// Per eye (subject's right, left): upper lid, lower lid.
    lids: [[Vec<[usize; 3]>; 2]; 2],
}

/// ICT's eye corners (outer, inner) as Multi-PIE landmark numbers, per eye (right, left).
const EYE_CORNERS: [(usize, usize); 2] = [(36, 39), (45, 42)];
/// ICT's inner-lip corners (subject's right, left), Multi-PIE numbers.
const LIP_CORNERS: (usize, usize) = (60, 64);

impl Regions {
    /// Lips: face triangles near the mouth, split by how far `jawOpen` moves them; lids: face
    /// triangles within the eye's extent, split by the line through its corners.
    fn new(
        ict: &IctModel,
        aligned: &[Vector3<f64>],
        jaw: &[Vector3<f64>],
        tris: &[[usize; 3]],
    ) -> Self {
        let jaw_max = jaw[..FACE_VERTICES]
            .iter()
            .map(|d| d.norm())
            .fold(0.0, f64::max);
        let near_mouth =
            |p: &Vector3<f64>| p.x.abs() < 3.0 && p.y < -2.8 && p.y > -6.5 && p.z > 3.5;
        let lip = |lower: bool| -> Vec<[usize; 3]> {
            tris.iter()
                .copied()
                .filter(|t| {
                    t.iter().all(|&v| {
                        near_mouth(&aligned[v]) && (jaw[v].norm() >= 0.25 * jaw_max) == lower
                    })
                })
                .collect()
        };
        let lids = EYE_CORNERS.map(|(outer, inner)| {
            let (a, b) = (aligned[ict.landmarks[outer]], aligned[ict.landmarks[inner]]);
            let line = move |x: f64| a.y + (x - a.x) * (b.y - a.y) / (b.x - a.x);
            let (lo, hi) = (a.x.min(b.x) - 0.3, a.x.max(b.x) + 0.3);
            let inside = move |p: &Vector3<f64>| {
                p.x > lo && p.x < hi && (p.y - line(p.x)).abs() < 1.2 && p.z > 2.5
            };
            [true, false].map(|upper| {
                tris.iter()
                    .copied()
                    .filter(|t| {
                        t.iter().all(|&v| {
                            let p = aligned[v];
                            inside(&p) && (p.y > line(p.x)) == upper
                        })
                    })
                    .collect()
            })
        });
        Regions {
            upper_lip: lip(false),
            lower_lip: lip(true),
            lids,
        }
    }
}

/// How well the transfer went, for docs/RIG.md.
#[derive(Clone, Debug)]
pub struct TransferReport {
    /// Scale of the similarity (ICT cm → canonical cm).
    pub scale: f64,
    /// `jawOpen` and `eyeBlink` (right, left) weights ICT was posed with to match the canonical
    /// face's lip and lid gaps.
    pub pose: [(String, f64); 3],
    /// Per Multi-PIE landmark: its MediaPipe vertex, the distance after the similarity and after
    /// the non-rigid registration (cm).
    pub landmarks: Vec<(usize, f64, f64)>,
    /// Mean and largest distance of the 468 canonical vertices to the aligned ICT surface after
    /// the similarity alone (cm).
    pub rigid_distance: (f64, f64),
    /// Mean and largest distance of the 468 registered vertices to ICT's surface (cm).
    pub registered_distance: (f64, f64),
    /// Largest lid gap (cm) left at `eyeBlink` = 1 before and after the closure correction.
    pub blink_gap: (f64, f64),
    /// Shapes whose delta was smoothed where a triangle would turn over, with the number of
    /// vertices changed.
    pub repaired: Vec<(String, usize)>,
    /// Mean and largest difference (cm) between how the inner-lip contour moves at `jawOpen` = 1
    /// and how ICT's own visible lip margins move.
    pub jaw_contour: (f64, f64),
}

/// The transferred rig: per ARKit name (in [`ARKIT`] order) 468 deltas in cm.
#[derive(Clone, Debug)]
pub struct Transfer {
    /// 52 × 468 deltas.
    pub deltas: Vec<Vec<[f32; 3]>>,
    /// ICT's teeth rows behind the canonical lips.
    pub teeth: Teeth,
    /// Measurements of the registration.
    pub report: TransferReport,
}

/// ICT's name of an ARKit shape (`mouthSmileLeft` → `mouthSmile_L`).
fn ict_name(arkit: &str) -> String {
    if let Some(base) = arkit.strip_suffix("Left") {
        format!("{base}_L")
    } else if let Some(base) = arkit.strip_suffix("Right") {
        format!("{base}_R")
    } else {
        arkit.to_string()
    }
}

/// Transfers ICT's expressions onto the canonical mesh of `template` (see the module docs).
pub fn transfer(ict: &IctModel, template: &Template) -> Result<Transfer, String> {
    let canonical: Vec<Vector3<f64>> = template
        .mesh
        .positions
        .iter()
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    // 1. Similarity on the 68 landmarks.
    let from: Vec<Vector3<f64>> = ict.landmarks.iter().map(|&v| ict.positions[v]).collect();
    let to: Vec<Vector3<f64>> = MULTI_PIE_TO_MEDIAPIPE
        .iter()
        .map(|&v| canonical[v])
        .collect();
    let weights: Vec<(usize, f32)> = (0..68)
        .map(|i| (i, if i < 17 { 0.2 } else { 1.0 }))
        .collect();
    let sim: Similarity = align(&from, &to, &weights);
    let aligned: Vec<Vector3<f64>> = ict.positions.iter().map(|&p| sim.apply(p)).collect();
    let shape = |name: &str| -> Result<Vec<Vector3<f64>>, String> {
        let d = ict
            .shapes
            .get(name)
            .ok_or_else(|| format!("ICT-FaceKit has no shape {name}"))?;
        Ok(d.iter().map(|v| sim.rotation * v * sim.scale).collect())
    };
    let triangles: Vec<[usize; 3]> = ict
        .polygons
        .iter()
        .filter(|p| p.len() >= 3 && p.iter().all(|&v| v < FACE_VERTICES))
        .flat_map(|p| (1..p.len() - 1).map(move |k| [p[0], p[k], p[k + 1]]))
        .collect();
    let jaw = shape("jawOpen")?;
    let blink = [shape("eyeBlink_R")?, shape("eyeBlink_L")?];
    let regions = Regions::new(ict, &aligned, &jaw, &triangles);

    // 2. Pose ICT's lips and lids to the canonical gaps.
    let posed = |pj: f64, pe: [f64; 2]| -> Vec<Vector3<f64>> {
        (0..aligned.len())
            .map(|v| aligned[v] + jaw[v] * pj + blink[0][v] * pe[0] + blink[1][v] * pe[1])
            .collect()
    };
    let lip_corner_x = |p: &[Vector3<f64>]| {
        (
            p[ict.landmarks[LIP_CORNERS.0]].x,
            p[ict.landmarks[LIP_CORNERS.1]].x,
        )
    };
    let gap_at = |p: &[Vector3<f64>], up: &[[usize; 3]], low: &[[usize; 3]], x: f64| -> f64 {
        match (margin_at(p, up, x, true), margin_at(p, low, x, false)) {
            (Some(u), Some(l)) => u.at(p).y - l.at(p).y,
            _ => 0.0,
        }
    };
    let mp_gap = |u: usize, l: usize| canonical[u].y - canonical[l].y;
    let lip_gap = |pj: f64| {
        let p = posed(pj, [0.0; 2]);
        let (a, b) = lip_corner_x(&p);
        gap_at(&p, &regions.upper_lip, &regions.lower_lip, (a + b) / 2.0)
    };
    let pj = bisect(|w| lip_gap(w) - mp_gap(13, 14), 0.0, 0.6);
    let mut pe = [0.0; 2];
    for (eye, (top, bottom)) in [(159, 145), (386, 374)].into_iter().enumerate() {
        let eye_gap = |w: f64| {
            let mut e = [0.0; 2];
            e[eye] = w;
            let p = posed(0.0, e);
            let (outer, inner) = EYE_CORNERS[eye];
            let x = (p[ict.landmarks[outer]].x + p[ict.landmarks[inner]].x) / 2.0;
            gap_at(&p, &regions.lids[eye][0], &regions.lids[eye][1], x)
        };
        pe[eye] = bisect(|w| mp_gap(top, bottom) - eye_gap(w), 0.0, 0.9);
    }
    let ict_pose = posed(pj, pe);

    // 3. Margin correspondences and landmark handles.
    let mut handles: BTreeMap<usize, (SurfacePoint, f64)> = BTreeMap::new();
    let mut contour =
        |upper: &[usize], lower: &[usize], corners: (usize, usize), regions: [&[[usize; 3]]; 2]| {
            let (c0, c1) = (ict.landmarks[corners.0], ict.landmarks[corners.1]);
            let (x0, x1) = (canonical[upper[0]].x, canonical[upper[upper.len() - 1]].x);
            let (i0, i1) = (ict_pose[c0].x, ict_pose[c1].x);
            for (list, region, is_upper) in [(upper, regions[0], true), (lower, regions[1], false)]
            {
                for &v in &list[1..list.len() - 1] {
                    let t = (canonical[v].x - x0) / (x1 - x0);
                    if let Some(p) = margin_at(&ict_pose, region, i0 + t * (i1 - i0), is_upper) {
                        handles.insert(v, (p, 50.0));
                    }
                }
            }
            handles.insert(upper[0], (SurfacePoint::vertex(c0), 50.0));
            handles.insert(upper[upper.len() - 1], (SurfacePoint::vertex(c1), 50.0));
        };
    contour(
        &topology::INNER_LIP_UPPER,
        &topology::INNER_LIP_LOWER,
        LIP_CORNERS,
        [&regions.upper_lip, &regions.lower_lip],
    );
    contour(
        &topology::RIGHT_EYE_UPPER,
        &topology::RIGHT_EYE_LOWER,
        EYE_CORNERS[0],
        [&regions.lids[0][0], &regions.lids[0][1]],
    );
    contour(
        &topology::LEFT_EYE_UPPER,
        &topology::LEFT_EYE_LOWER,
        EYE_CORNERS[1],
        [&regions.lids[1][0], &regions.lids[1][1]],
    );
    for i in (17..36).chain(48..60) {
        handles
            .entry(MULTI_PIE_TO_MEDIAPIPE[i])
            .or_insert((SurfacePoint::vertex(ict.landmarks[i]), 10.0));
    }

    // 4. Non-rigid registration of the canonical mesh onto the posed ICT surface. Lip vertices
    // look for their closest point on their own lip only: near the corners the two lips touch,
    // and a vertex of one that lands on the other tears the corner when the jaw opens.
    let surface = Surface::new(triangles, &ict_pose);
    let lip_surfaces = [
        Surface::new(regions.upper_lip.clone(), &ict_pose),
        Surface::new(regions.lower_lip.clone(), &ict_pose),
    ];
    let lip_of = lip_sides();
    let closest = |i: usize, p: Vector3<f64>, n: Vector3<f64>, min_cos: f64| match lip_of.get(&i) {
        Some(&side) => lip_surfaces[side]
            .closest(p, n, min_cos)
            .or_else(|| surface.closest(p, n, min_cos)),
        None => surface.closest(p, n, min_cos),
    };
    let deformer = Deformer::new(template, &template.mesh.positions);
    let mut registered = canonical.clone();
    let rounds = 16;
    for round in 0..rounds {
        let stiffness = 3.0 * (0.01f64 / 3.0).powf(round as f64 / (rounds - 1) as f64);
        let normals = vertex_normals(template, &registered);
        let targets: Vec<Option<(Vector3<f64>, f64)>> = (0..canonical.len())
            .map(|i| match handles.get(&i) {
                Some((p, w)) => Some((p.at(&ict_pose), *w)),
                None => closest(i, registered[i], normals[i], 0.3)
                    .filter(|(d, _)| *d < 1.5)
                    .map(|(_, p)| (p.at(&ict_pose), 1.0)),
            })
            .collect();
        let moved = deformer.soft_fit(&targets, stiffness);
        registered = canonical.iter().zip(&moved).map(|(p, d)| p + d).collect();
    }

    // 5. Each vertex's point on ICT's surface, and the deltas sampled there.
    let normals = vertex_normals(template, &registered);
    let mut distances = Vec::with_capacity(canonical.len());
    let points: Vec<SurfacePoint> = (0..canonical.len())
        .map(|i| {
            let near = closest(i, registered[i], normals[i], 0.3)
                .or_else(|| closest(i, registered[i], normals[i], -2.0))
                .expect("the face surface has triangles");
            distances.push(near.0);
            handles.get(&i).map_or(near.1, |h| h.0)
        })
        .collect();
    let rigid: Vec<f64> = canonical
        .iter()
        .map(|&p| {
            surface
                .closest(p, Vector3::zeros(), -2.0)
                .map_or(0.0, |c| c.0)
        })
        .collect();
    let pose_of = |name: &str| match name {
        "jawOpen" => pj,
        "eyeBlinkRight" => pe[0],
        "eyeBlinkLeft" => pe[1],
        _ => 0.0,
    };
    let mut deltas: Vec<Vec<Vector3<f64>>> = Vec::with_capacity(52);
    for name in ARKIT {
        let field: Option<Vec<Vector3<f64>>> = if NO_GEOMETRY.contains(&name) {
            None
        } else if ict.shapes.contains_key(name) {
            // jawLeft, mouthLeft, …: the same name in both.
            Some(shape(name)?)
        } else if ict.shapes.contains_key(&ict_name(name)) {
            Some(shape(&ict_name(name))?)
        } else {
            // ARKit's symmetric browInnerUp and cheekPuff are ICT's two halves together.
            let (l, r) = (shape(&format!("{name}_L"))?, shape(&format!("{name}_R"))?);
            Some(l.iter().zip(&r).map(|(a, b)| a + b).collect())
        };
        let scale = 1.0 - pose_of(name);
        // eyeWide opens the lid to ICT's wide eye; the canonical lid starts lower (posed
        // with eyeBlink), so its delta also undoes that pose.
        let undo_pose = match name {
            "eyeWideRight" => Some((&blink[0], pe[0])),
            "eyeWideLeft" => Some((&blink[1], pe[1])),
            _ => None,
        };
        deltas.push(match field {
            None => vec![Vector3::zeros(); canonical.len()],
            Some(f) => points
                .iter()
                .map(|p| {
                    let pose = undo_pose.map_or(Vector3::zeros(), |(b, w)| p.at(b) * w);
                    p.at(&f) * scale - pose
                })
                .collect(),
        });
    }

    let jaw_k = super::rig::index("jawOpen").expect("ARKit name");
    // 6. Where the canonical mesh's triangles are thinner than ICT's detail (the lip corners,
    // the nostril base), sampling can turn a triangle over; smooth the delta there.
    // mouthClose is checked on top of jawOpen, the pose it corrects.
    let mut repaired = Vec::new();
    for k in 0..deltas.len() {
        let base = if ARKIT[k] == "mouthClose" {
            deltas[jaw_k].clone()
        } else {
            vec![Vector3::zeros(); canonical.len()]
        };
        let changed = repair_folds(template, &canonical, &base, &mut deltas[k]);
        if changed > 0 {
            repaired.push((ARKIT[k].to_string(), changed));
        }
    }

    // 7. Close the lids at eyeBlink = 1.
    let blink_gap = |d: &[Vector3<f64>], upper: &[usize], lower: &[usize]| -> f64 {
        upper
            .iter()
            .zip(lower)
            .map(|(&u, &l)| ((canonical[u] + d[u]) - (canonical[l] + d[l])).norm())
            .fold(0.0, f64::max)
    };
    let mut gap_before: f64 = 0.0;
    let mut gap_after: f64 = 0.0;
    for (name, upper, lower) in [
        (
            "eyeBlinkRight",
            topology::RIGHT_EYE_UPPER,
            topology::RIGHT_EYE_LOWER,
        ),
        (
            "eyeBlinkLeft",
            topology::LEFT_EYE_UPPER,
            topology::LEFT_EYE_LOWER,
        ),
    ] {
        let k = super::rig::index(name).expect("ARKit name");
        gap_before = gap_before.max(blink_gap(&deltas[k], &upper, &lower));
        let d = &deltas[k];
        let mut fix = BTreeMap::new();
        for (&u, &l) in upper.iter().zip(&lower).filter(|(u, l)| u != l) {
            let r = (canonical[u] + d[u]) - (canonical[l] + d[l]);
            let share = d[u].norm() / (d[u].norm() + d[l].norm()).max(1e-9);
            fix.insert(u, -r * share);
            fix.insert(l, r * (1.0 - share));
        }
        let corners = [upper[0], upper[upper.len() - 1]];
        let correction = deformer.biharmonic(&fix, &corners, 1.5);
        for (a, c) in deltas[k].iter_mut().zip(&correction) {
            *a += c;
        }
        gap_after = gap_after.max(blink_gap(&deltas[k], &upper, &lower));
    }

    // How the inner-lip contour follows ICT's margins at jawOpen = 1.
    let open: Vec<Vector3<f64>> = (0..aligned.len())
        .map(|v| ict_pose[v] + jaw[v] * (1.0 - pj))
        .collect();
    let mut contour_errors = Vec::new();
    let (x0, x1) = (canonical[78].x, canonical[308].x);
    for (list, region, upper) in [
        (&topology::INNER_LIP_UPPER, &regions.upper_lip, true),
        (&topology::INNER_LIP_LOWER, &regions.lower_lip, false),
    ] {
        for &v in &list[1..list.len() - 1] {
            let t = (canonical[v].x - x0) / (x1 - x0);
            let at = |p: &[Vector3<f64>]| {
                let (a, b) = lip_corner_x(p);
                margin_at(p, region, a + t * (b - a), upper).map(|m| m.at(p))
            };
            if let (Some(a), Some(b)) = (at(&ict_pose), at(&open)) {
                contour_errors.push(((b - a) - deltas[jaw_k][v]).norm());
            }
        }
    }

    let stats = |v: &[f64]| {
        (
            v.iter().sum::<f64>() / v.len().max(1) as f64,
            v.iter().copied().fold(0.0, f64::max),
        )
    };
    let landmarks = (0..68)
        .map(|i| {
            let mp = MULTI_PIE_TO_MEDIAPIPE[i];
            let target = aligned[ict.landmarks[i]];
            (
                mp,
                (canonical[mp] - target).norm(),
                (registered[mp] - ict_pose[ict.landmarks[i]]).norm(),
            )
        })
        .collect();
    // The teeth, moved with the lips from ICT's mouth onto the canonical one (the registration's
    // mean displacement over the lip vertices).
    let lip_vertices: Vec<usize> = topology::OUTER_LIP_UPPER
        .iter()
        .chain(&topology::OUTER_LIP_LOWER)
        .chain(&topology::INNER_LIP_UPPER)
        .chain(&topology::INNER_LIP_LOWER)
        .copied()
        .collect();
    let shift = lip_vertices
        .iter()
        .map(|&i| canonical[i] - registered[i])
        .sum::<Vector3<f64>>()
        / lip_vertices.len() as f64;
    let jaw_deltas: Vec<Vec<Vector3<f64>>> = JAW_SHAPES
        .iter()
        .map(|&name| {
            let scale = if name == "jawOpen" { 1.0 - pj } else { 1.0 };
            shape(name).map(|d| d.iter().map(|v| v * scale).collect())
        })
        .collect::<Result<_, _>>()?;
    let teeth = teeth_rows(ict, &aligned, &jaw, pj, shift, &jaw_deltas);
    Ok(Transfer {
        teeth,
        deltas: deltas
            .iter()
            .map(|d| {
                d.iter()
                    .map(|v| [v.x as f32, v.y as f32, v.z as f32])
                    .collect()
            })
            .collect(),
        report: TransferReport {
            scale: sim.scale,
            pose: [
                ("jawOpen".into(), pj),
                ("eyeBlinkRight".into(), pe[0]),
                ("eyeBlinkLeft".into(), pe[1]),
            ],
            landmarks,
            rigid_distance: stats(&rigid),
            registered_distance: stats(&distances),
            blink_gap: (gap_before, gap_after),
            repaired,
            jaw_contour: stats(&contour_errors),
        },
    })
}

/// ICT's teeth, gums and tongue (`aligned`: its vertices after the similarity) posed with the
/// lower jaw at the opening `pj` of the canonical neutral, moved by `shift`; back-facing
/// triangles dropped, vertices renumbered; `jaw_deltas` (per [`JAW_SHAPES`], over all ICT
/// vertices) kept for them.
fn teeth_rows(
    ict: &IctModel,
    aligned: &[Vector3<f64>],
    jaw: &[Vector3<f64>],
    pj: f64,
    shift: Vector3<f64>,
    jaw_deltas: &[Vec<Vector3<f64>>],
) -> Teeth {
    let at = |v: usize| aligned[v] + jaw[v] * pj + shift;
    let mut triangles: Vec<[usize; 3]> = Vec::new();
    for p in &ict.polygons {
        if p.len() < 3 || !p.iter().all(|v| MOUTH_VERTICES.contains(v)) {
            continue;
        }
        for k in 1..p.len() - 1 {
            let t = [p[0], p[k], p[k + 1]];
            let n = (at(t[1]) - at(t[0])).cross(&(at(t[2]) - at(t[0])));
            if n.norm() > 0.0 && n.z / n.norm() >= TEETH_MIN_FACING {
                triangles.push(t);
            }
        }
    }
    let mut id = BTreeMap::new();
    for &v in triangles.iter().flatten() {
        let next = id.len() as u32;
        id.entry(v).or_insert(next);
    }
    let mut order: Vec<(usize, u32)> = id.iter().map(|(&v, &i)| (v, i)).collect();
    order.sort_by_key(|&(_, i)| i);
    let f = |p: Vector3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    Teeth {
        positions: order.iter().map(|&(v, _)| f(at(v))).collect(),
        enamel: order.iter().map(|&(v, _)| v >= FIRST_TOOTH).collect(),
        triangles: triangles.iter().map(|t| t.map(|v| id[&v])).collect(),
        jaw: jaw_deltas
            .iter()
            .map(|d| order.iter().map(|&(v, _)| f(d[v])).collect())
            .collect(),
    }
}

/// Smallest normal cosine (against the neutral) a transferred shape may leave on any triangle.
const MIN_NORMAL_COS: f64 = 0.2;

/// Smooths `delta` (added to `base` and the neutral) on the vertices of every template triangle
/// that turns more than `acos(MIN_NORMAL_COS)` from its neutral orientation, growing the smoothed
/// area ring by ring until none does. Returns how many vertices changed.
fn repair_folds(
    template: &Template,
    neutral: &[Vector3<f64>],
    base: &[Vector3<f64>],
    delta: &mut [Vector3<f64>],
) -> usize {
    let normal = |p: &dyn Fn(usize) -> Vector3<f64>, t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| p(v as usize));
        (b - a).cross(&(c - a)).normalize()
    };
    let mut area = std::collections::BTreeSet::new();
    for _ in 0..400 {
        let moved = |v: usize| neutral[v] + base[v] + delta[v];
        let rest = |v: usize| neutral[v];
        let bad: Vec<&[u32; 3]> = template
            .triangles
            .iter()
            .filter(|t| normal(&moved, t).dot(&normal(&rest, t)) < MIN_NORMAL_COS)
            .collect();
        if bad.is_empty() {
            break;
        }
        if !area.is_empty() {
            let ring: Vec<usize> = area
                .iter()
                .flat_map(|&v: &usize| template.neighbours[v].iter().copied())
                .collect();
            area.extend(ring);
        }
        area.extend(bad.iter().flat_map(|t| t.iter().map(|&v| v as usize)));
        let smoothed: Vec<(usize, Vector3<f64>)> = area
            .iter()
            .map(|&v| {
                let n = &template.neighbours[v];
                let mean =
                    n.iter().fold(Vector3::zeros(), |a, &u| a + delta[u]) / n.len().max(1) as f64;
                (v, (delta[v] + mean) / 2.0)
            })
            .collect();
        for (v, d) in smoothed {
            delta[v] = d;
        }
    }
    area.len()
}

/// The canonical lip vertices by lip (0 upper, 1 lower), corners left out: the outer, middle
/// and inner rings.
fn lip_sides() -> BTreeMap<usize, usize> {
    let upper = [topology::OUTER_LIP_UPPER, topology::INNER_LIP_UPPER]
        .into_iter()
        .chain(topology::MIDDLE_LIP_UPPER);
    let lower = [topology::OUTER_LIP_LOWER, topology::INNER_LIP_LOWER]
        .into_iter()
        .chain(topology::MIDDLE_LIP_LOWER);
    let mut sides = BTreeMap::new();
    for (side, rings) in [(0, upper.collect::<Vec<_>>()), (1, lower.collect())] {
        for ring in rings {
            for &v in &ring[1..ring.len() - 1] {
                sides.insert(v, side);
            }
        }
    }
    sides
}

/// Root of a monotone function on `[lo, hi]` by bisection (the end nearer a sign change when
/// there is none).
fn bisect(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let flo = f(lo);
    if flo * f(hi) > 0.0 {
        return if flo.abs() < f(hi).abs() { lo } else { hi };
    }
    for _ in 0..40 {
        let mid = (lo + hi) / 2.0;
        if f(mid) * flo > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo + hi) / 2.0
}

/// Area-weighted vertex normals over the canonical mesh's full triangle set.
fn vertex_normals(template: &Template, p: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let mut n = vec![Vector3::zeros(); p.len()];
    for t in &template.mesh.triangles {
        let [a, b, c] = t.map(|v| v as usize);
        let face = (p[b] - p[a]).cross(&(p[c] - p[a]));
        for v in [a, b, c] {
            n[v] += face;
        }
    }
    n.iter().map(|v| v.normalize()).collect()
}

/// Largest gain [`calibrate_gains`] gives a shape.
pub const MAX_GAIN: f32 = 2.5;
/// The network's own score at weight 1 that [`calibrate_gains`] aims for.
pub const TARGET_SCORE: f32 = 0.85;

/// Weight scale in MediaPipe's (ARKit) convention, judged on the canonical face: each group of
/// `groups` (a shape, or a left/right pair sharing one gain) is scaled by the smallest gain in
/// `[1, MAX_GAIN]` (steps of 0.1) at which MediaPipe's blendshape network reads every shape of
/// it as itself at [`TARGET_SCORE`] or more at weight 1 in the frontal check, no triangle turning
/// past `acos(MIN_NORMAL_COS)`; short of the target, the gain with the highest such reading;
/// 1 when the network never reads it as itself. ICT's scans keep their spatial pattern; only how
/// far weight 1 goes follows the network's scale. Returns the gains applied.
pub fn calibrate_gains(
    template: &Template,
    deltas: &mut [Vec<[f32; 3]>],
    net: &super::blendshapes::BlendshapeNet,
    groups: &[Vec<usize>],
) -> Result<Vec<(String, f32)>, String> {
    use super::check;
    use super::rig::Rig;
    let base_rig = Rig::from_deltas(template, deltas);
    let base = check::scores(net, &base_rig, &[0.0; 52])?;
    let mut gains = Vec::new();
    for group in groups {
        // Mean own score of the group at a gain, whether every shape of it reads as itself,
        // and whether every one keeps its triangles.
        let judge = |g: f32| -> Result<(f32, bool, bool), String> {
            let mut trial = deltas.to_vec();
            for &j in group {
                for v in trial[j].iter_mut().flatten() {
                    *v *= g;
                }
            }
            let rig = Rig::from_deltas(template, &trial);
            let (mut own, mut recognised, mut kept) = (0.0, true, true);
            for &j in group {
                let w = check::single(j, 1.0);
                let s = check::scores(net, &rig, &w)?;
                let top = (0..52)
                    .max_by(|&a, &b| (s[a] - base[a]).total_cmp(&(s[b] - base[b])))
                    .unwrap_or(j);
                own += s[j] / group.len() as f32;
                recognised &= top == j;
                kept &= f64::from(rig.worst_normal_cosine(&rig.linear_shape(&w))) >= MIN_NORMAL_COS;
            }
            Ok((own, recognised, kept))
        };
        let mut best: Option<(f32, f32)> = None;
        for step in 0..=((MAX_GAIN - 1.0) * 10.0).round() as usize {
            let g = 1.0 + step as f32 / 10.0;
            let (own, recognised, kept) = judge(g)?;
            if !kept {
                break;
            }
            if recognised && best.is_none_or(|(_, b)| own > b) {
                best = Some((g, own));
            }
            if recognised && own >= TARGET_SCORE {
                break;
            }
        }
        let best = best.unwrap_or((1.0, 0.0));
        for &j in group {
            if best.0 != 1.0 {
                for v in deltas[j].iter_mut().flatten() {
                    *v *= best.0;
                }
            }
            gains.push((ARKIT[j].to_string(), best.0));
        }
    }
    Ok(gains)
}
