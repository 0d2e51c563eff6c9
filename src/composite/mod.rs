//! Composition (paper §5.2): the face re-rendered with the target weights under the tracked
//! pose, camera and lighting; the source frame's mouth interior warped into the new inner-lip
//! contour; the eyes and everything outside the face kept from the source; the layers blended
//! with Laplacian pyramids.
//!
//! The face's appearance is either the frame itself carried onto the new geometry (`Warp`, the
//! default: each target pixel takes the source pixel of the same surface point, relit by the
//! ratio of the SH shading at the new and the old normal — the per-frame dynamic texture without
//! a round trip through texture space) or the clip's static albedo under the SH lighting
//! (`Albedo`, the paper's model).

pub mod pyramid;

use image::RgbImage;

use crate::appearance::texture::TextureMap;
use crate::face::Template;
use crate::face::rig::Rig;
use crate::face::topology::{INNER_LIP_LOWER, INNER_LIP_UPPER};
use crate::fit::{Camera, Pose};
use crate::media::color::Rect;
use crate::render::{Lighting, Passes, ScreenMesh, pose_mesh, rasterize};
use pyramid::{Plane, blend};

/// Where the re-rendered face's colours come from.
#[derive(Clone, Debug)]
pub enum FaceAppearance {
    /// The source frame's own pixels moved onto the target geometry and relit.
    Warp,
    /// The clip's static albedo texture under the SH lighting (the paper).
    Albedo(TextureMap),
}

/// Levels of the blending pyramids.
pub const LEVELS: usize = 4;

/// How far (pixels) the blend can reach beyond the face mask: the pyramid's coarsest filter
/// support. Pixels farther than this from the mask are copied from the source untouched.
pub const REACH: usize = 2 << LEVELS;

/// What a composite changed.
#[derive(Clone, Debug, PartialEq)]
pub struct Composite {
    /// The rectangle of the frame that was written.
    pub rect: Rect,
    /// Inside `rect`, row-major: whether the pixel is in the blend region (the face mask grown
    /// by [`REACH`]); the others hold their source values bit for bit.
    pub region: Vec<bool>,
}

/// Re-renders and blends one subject's face into frames.
pub struct FaceCompositor {
    template: Template,
    rig: Rig,
    camera: Camera,
    lighting: Lighting,
    appearance: FaceAppearance,
}

/// Bilinear sample of `image` at pixel-centre coordinates (x, y), edges clamped.
fn bilinear(image: &RgbImage, x: f32, y: f32) -> [f32; 3] {
    let (w, h) = (image.width() as f32, image.height() as f32);
    let x = (x - 0.5).clamp(0.0, w - 1.0);
    let y = (y - 0.5).clamp(0.0, h - 1.0);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let (x1, y1) = (
        (x0 + 1).min(image.width() - 1),
        (y0 + 1).min(image.height() - 1),
    );
    let p = |x: u32, y: u32| image.get_pixel(x, y).0.map(f32::from);
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    std::array::from_fn(|k| {
        (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
    })
}

/// The inner-lip contour as one closed loop of vertex ids (upper lip left → right, lower lip
/// right → left).
fn inner_lip_loop() -> Vec<usize> {
    let mut ids: Vec<usize> = INNER_LIP_UPPER.to_vec();
    ids.extend(
        INNER_LIP_LOWER
            .iter()
            .rev()
            .skip(1)
            .take(INNER_LIP_LOWER.len() - 2),
    );
    ids
}

/// The lower and upper corners of the points' bounding box.
fn bounds(p: &[[f32; 2]]) -> ([f32; 2], [f32; 2]) {
    p.iter().fold(
        ([f32::MAX, f32::MAX], [f32::MIN, f32::MIN]),
        |(lo, hi), q| {
            (
                [lo[0].min(q[0]), lo[1].min(q[1])],
                [hi[0].max(q[0]), hi[1].max(q[1])],
            )
        },
    )
}

fn polygon_area(p: &[[f32; 2]]) -> f32 {
    let mut a = 0.0;
    for i in 0..p.len() {
        let (u, v) = (p[i], p[(i + 1) % p.len()]);
        a += u[0] * v[1] - v[0] * u[1];
    }
    0.5 * a.abs()
}

/// Barycentric coordinates of `q` in triangle (a, b, c), or none when degenerate.
fn barycentric(q: [f32; 2], a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> Option<[f32; 3]> {
    let det = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
    if det.abs() < 1e-9 {
        return None;
    }
    let l1 = ((b[1] - c[1]) * (q[0] - c[0]) + (c[0] - b[0]) * (q[1] - c[1])) / det;
    let l2 = ((c[1] - a[1]) * (q[0] - c[0]) + (a[0] - c[0]) * (q[1] - c[1])) / det;
    Some([l1, l2, 1.0 - l1 - l2])
}

impl FaceCompositor {
    /// A compositor for one tracked subject: the rig adapted to its identity, the camera, the
    /// clip's lighting and the appearance model.
    pub fn new(
        template: Template,
        rig: Rig,
        camera: Camera,
        lighting: Lighting,
        appearance: FaceAppearance,
    ) -> Self {
        FaceCompositor {
            template,
            rig,
            camera,
            lighting,
            appearance,
        }
    }

    /// The image positions of the 468 mesh vertices with `weights` under `pose` (z: depth).
    pub fn project(&self, pose: &Pose, weights: &[f32]) -> Vec<[f32; 3]> {
        let p = pose_mesh(&self.template, &self.rig.shape(weights), pose, &self.camera);
        p.xy.iter()
            .zip(&p.depth)
            .map(|(q, &d)| [q[0], q[1], d])
            .collect()
    }

    /// Replaces the face in `frame` (the source frame, tracked with `source` weights under
    /// `pose`) by the face with `target` weights. Returns what changed, or none when the face
    /// is not in the picture.
    pub fn compose(
        &self,
        frame: &mut RgbImage,
        pose: &Pose,
        source: &[f32],
        target: &[f32],
    ) -> Option<Composite> {
        let (fw, fh) = frame.dimensions();
        let src = pose_mesh(&self.template, &self.rig.shape(source), pose, &self.camera);
        let dst = pose_mesh(&self.template, &self.rig.shape(target), pose, &self.camera);
        let uvs: &[[f32; 2]] = match &self.appearance {
            FaceAppearance::Warp => &src.xy,
            FaceAppearance::Albedo(_) => &self.template.mesh.uvs,
        };
        let triangles = &self.template.triangles;
        let mesh = |normals| ScreenMesh {
            xy: &dst.xy,
            depth: &dst.depth,
            normals,
            uvs,
            triangles,
        };
        let passes = rasterize(&mesh(&dst.normals[..]), fw, fh);
        if passes.width == 0 || passes.height == 0 {
            return None;
        }
        // The source normal of each target pixel's surface point, for relighting the warp.
        let old_normals: Option<Passes> = matches!(self.appearance, FaceAppearance::Warp)
            .then(|| rasterize(&mesh(&src.normals[..]), fw, fh));
        let lips = inner_lip_loop();
        let mouth_dst: Vec<[f32; 2]> = lips.iter().map(|&i| dst.xy[i]).collect();
        let mouth_src: Vec<[f32; 2]> = lips.iter().map(|&i| src.xy[i]).collect();
        let rect = Rect {
            x0: (passes.x0 as usize).saturating_sub(REACH),
            y0: (passes.y0 as usize).saturating_sub(REACH),
            x1: ((passes.x0 + passes.width) as usize + REACH).min(fw as usize),
            y1: ((passes.y0 + passes.height) as usize + REACH).min(fh as usize),
        };
        let (rw, rh) = (rect.x1 - rect.x0, rect.y1 - rect.y0);
        let mut back = Plane::new(rw, rh, 3);
        for y in 0..rh {
            for x in 0..rw {
                let p = frame
                    .get_pixel((rect.x0 + x) as u32, (rect.y0 + y) as u32)
                    .0;
                let j = (y * rw + x) * 3;
                for (d, v) in back.data[j..j + 3].iter_mut().zip(p) {
                    *d = f32::from(v);
                }
            }
        }
        let mut front = back.clone();
        let mut mask = Plane::new(rw, rh, 1);
        // The face layer.
        for i in 0..passes.coverage.len() {
            let a = passes.coverage[i];
            if a <= 0.0 {
                continue;
            }
            let (x, y) = passes.frame_xy(i);
            let j = (y as usize - rect.y0) * rw + (x as usize - rect.x0);
            let colour = match (&self.appearance, &old_normals) {
                (FaceAppearance::Warp, Some(old)) => {
                    let c = bilinear(frame, passes.uv[i][0], passes.uv[i][1]);
                    let (now, before) = (
                        self.lighting.shading(passes.normal[i]),
                        self.lighting.shading(old.normal[i]),
                    );
                    std::array::from_fn(|k| c[k] * (now[k] / before[k].max(1e-3)).clamp(0.5, 2.0))
                }
                (FaceAppearance::Albedo(texture), _) => {
                    let s = self
                        .lighting
                        .shade(texture.sample(passes.uv[i]), passes.normal[i]);
                    s.map(|v| v.clamp(0.0, 1.0) * 255.0)
                }
                (FaceAppearance::Warp, None) => unreachable!("warp has its normals"),
            };
            front.data[j * 3..j * 3 + 3].copy_from_slice(&colour);
            mask.data[j] = a;
        }
        // The mouth layer: the source's mouth interior, warped triangle by triangle (a fan
        // around the contour's centroid) into the target's inner-lip contour.
        if polygon_area(&mouth_dst) > 2.0 && polygon_area(&mouth_src) > 0.5 {
            let centre = |p: &[[f32; 2]]| {
                let n = p.len() as f32;
                [
                    p.iter().map(|q| q[0]).sum::<f32>() / n,
                    p.iter().map(|q| q[1]).sum::<f32>() / n,
                ]
            };
            let (cd, cs) = (centre(&mouth_dst), centre(&mouth_src));
            let (lo, hi) = bounds(&mouth_dst);
            let lo_x = lo[0].floor().max(rect.x0 as f32) as usize;
            let hi_x = hi[0].ceil().min(rect.x1 as f32 - 1.0) as usize;
            let lo_y = lo[1].floor().max(rect.y0 as f32) as usize;
            let hi_y = hi[1].ceil().min(rect.y1 as f32 - 1.0) as usize;
            let n = mouth_dst.len();
            for y in lo_y..=hi_y {
                for x in lo_x..=hi_x {
                    let q = [x as f32 + 0.5, y as f32 + 0.5];
                    for t in 0..n {
                        let (a, b) = (mouth_dst[t], mouth_dst[(t + 1) % n]);
                        let Some(l) = barycentric(q, cd, a, b) else {
                            continue;
                        };
                        if l.iter().any(|&v| v < -1e-4) {
                            continue;
                        }
                        let (sa, sb) = (mouth_src[t], mouth_src[(t + 1) % n]);
                        let sx = l[0] * cs[0] + l[1] * sa[0] + l[2] * sb[0];
                        let sy = l[0] * cs[1] + l[1] * sa[1] + l[2] * sb[1];
                        let c = bilinear(frame, sx, sy);
                        let j = (y - rect.y0) * rw + (x - rect.x0);
                        front.data[j * 3..j * 3 + 3].copy_from_slice(&c);
                        mask.data[j] = 1.0;
                        break;
                    }
                }
            }
        }
        let blended = blend(&front, &back, &mask, LEVELS);
        let region = grow(&mask, REACH);
        for y in 0..rh {
            for x in 0..rw {
                let j = y * rw + x;
                if !region[j] {
                    continue;
                }
                let px = frame.get_pixel_mut((rect.x0 + x) as u32, (rect.y0 + y) as u32);
                for k in 0..3 {
                    px.0[k] = blended.data[j * 3 + k].round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        Some(Composite { rect, region })
    }
}

/// The pixels within `reach` (Chebyshev distance) of a non-zero mask pixel.
fn grow(mask: &Plane, reach: usize) -> Vec<bool> {
    let (w, h) = (mask.width, mask.height);
    // Separable box dilation: rows, then columns.
    let mut rows = vec![false; w * h];
    for y in 0..h {
        let mut last: Option<usize> = None;
        let mut next = vec![usize::MAX; w];
        for x in (0..w).rev() {
            if mask.data[y * w + x] > 0.0 {
                last = Some(x);
            }
            next[x] = last.unwrap_or(usize::MAX);
        }
        let mut prev: Option<usize> = None;
        for x in 0..w {
            if mask.data[y * w + x] > 0.0 {
                prev = Some(x);
            }
            let near_prev = prev.is_some_and(|p| x - p <= reach);
            let near_next = next[x] != usize::MAX && next[x] - x <= reach;
            rows[y * w + x] = near_prev || near_next;
        }
    }
    let mut out = vec![false; w * h];
    for x in 0..w {
        for y in 0..h {
            let lo = y.saturating_sub(reach);
            let hi = (y + reach).min(h - 1);
            out[y * w + x] = (lo..=hi).any(|yy| rows[yy * w + x]);
        }
    }
    out
}
