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

pub mod interior;
pub mod mouth;
pub mod opening;
pub mod pyramid;

use image::RgbImage;

use crate::appearance::texture::TextureMap;
use crate::face::Template;
use crate::face::rig::{Rig, index};
use crate::face::topology::{LEFT_EYE_LOWER, LEFT_EYE_UPPER, RIGHT_EYE_LOWER, RIGHT_EYE_UPPER};
use crate::fit::{Camera, Pose};
use crate::media::color::Rect;
use crate::render::{Lighting, Passes, ScreenMesh, pose_mesh, rasterize, rasterize_with_normals};
use interior::{MouthInterior, cavity};
use mouth::{
    INNER_CORNER, MouthBank, MouthDonor, MouthShape, gap_colour, inner_lip_loop, inside,
    lip_colour, mix, outer_lip_loop, polygon_area,
};
use opening::{Incisors, OpeningWarp, SameHead};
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
    relight: Relight,
    mouths: MouthBank,
    interior: MouthInterior,
    /// Per template triangle: whether it may be left out where it turns over (none of its
    /// vertices on an edge of the mesh, [`unfolded_triangles`]).
    foldable: Vec<bool>,
}

/// While the source opens its lips at least this fraction of the target's opening, the mouth
/// interior is the source's own.
const OWN_INTERIOR: f32 = 0.8;

/// At or below this fraction, the interior comes from the clip's mouth bank alone (between the
/// two, the own interior and the bank's cross-fade).
const BANK_INTERIOR: f32 = 0.5;

/// Without a bank donor, the source's own interior is kept while it opens at least twice this
/// fraction of the target's opening, and gives way to the synthesised one down to this fraction.
const SYNTH_INTERIOR: f32 = 0.25;

/// Heights (pixels) of a column of the target's opening below which it is a slit showing the
/// source's own lip line, and from which it is an opening.
const THIN_OPENING: [f32; 2] = [1.0, 3.0];

/// The bank's donor is used alone while it opens at least the second fraction of the target's
/// opening, not at all below the first (the synthesised interior fills the rest).
const DONOR_OPENING: [f32; 2] = [0.4, 0.6];

/// Rise of the mean mouthSmile weight (target over source) from which a widened mouth starts to
/// show side teeth at their size, and from which it shows them fully.
const SIDE_TEETH_SMILE: [f32; 2] = [0.1, 0.3];

/// Width (pixels, between the source's inner-lip corners) below which a widened mouth's teeth
/// are spread over it as before, and from which they keep their size: an upper incisor spans
/// about a sixth of it, and on a smaller mouth (the bundled carphone clip's 14 px) the frame's
/// own 2-pixel row, carried one column to one column along the smile's curve, broke into light
/// and dark specks where the spread smooths it.
const SIDE_TEETH_WIDTH_PX: [f32; 2] = [20.0, 30.0];

/// How much of a mouth whose inner-lip loop is `mouth` (image pixels, its corners at 0 and
/// [`INNER_CORNER`]) is large enough to show its teeth at their own size (0 … 1).
fn teeth_resolved(mouth: &[[f32; 2]]) -> f32 {
    let (a, b) = (mouth[0], mouth[INNER_CORNER]);
    let width = (a[0] - b[0]).hypot(a[1] - b[1]);
    ((width - SIDE_TEETH_WIDTH_PX[0]) / (SIDE_TEETH_WIDTH_PX[1] - SIDE_TEETH_WIDTH_PX[0]))
        .clamp(0.0, 1.0)
}

/// How much of a mouth widened from `source` to `target` weights keeps the frame's own teeth
/// at their size, its outer columns left to the mouth bank or the synthesised teeth (0 … 1):
/// as far as the widening is a smile's — its corners pulled back and up uncover the side teeth
/// (the buccal corridor) — where a stretched mouth (fear's AU 20) keeps its lips over them.
fn side_teeth(source: &[f32], target: &[f32]) -> f32 {
    let smile = |w: &[f32]| {
        ["mouthSmileLeft", "mouthSmileRight"]
            .iter()
            .map(|n| index(n).and_then(|k| w.get(k)).copied().unwrap_or(0.0))
            .sum::<f32>()
            / 2.0
    };
    ((smile(target) - smile(source) - SIDE_TEETH_SMILE[0])
        / (SIDE_TEETH_SMILE[1] - SIDE_TEETH_SMILE[0]))
        .clamp(0.0, 1.0)
}

/// Twice the least area (px²) of a source triangle whose orientation is trusted.
const FOLD_AREA: f32 = 0.05;

/// Twice the signed area of triangle `t` in the image positions `xy` (px²).
fn signed_area(xy: &[[f32; 2]], t: &[u32; 3]) -> f32 {
    let (a, b, c) = (xy[t[0] as usize], xy[t[1] as usize], xy[t[2] as usize]);
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// The triangles to draw: all but the `foldable` ones that turn over from the source to the
/// target image. One that turns over has folded under its neighbours (the strip of skin below
/// the nose, where a raised upper lip pushes it up into the nostrils' shadow), and drawn it
/// would lay the source's nostril shadow mirrored over the fold, a hard dark line; left out,
/// the neighbours covering it show, as the surface does. A triangle on an edge of the mesh (the
/// lids, the lips' opening, the face's outline) has no neighbour beyond that edge to cover it,
/// and stays.
fn unfolded_triangles(
    triangles: &[[u32; 3]],
    foldable: &[bool],
    src: &[[f32; 2]],
    dst: &[[f32; 2]],
) -> Vec<[u32; 3]> {
    triangles
        .iter()
        .zip(foldable)
        .filter(|&(t, &foldable)| {
            let before = signed_area(src, t);
            !foldable || before.abs() <= FOLD_AREA || before * signed_area(dst, t) >= 0.0
        })
        .map(|(t, _)| *t)
        .collect()
}

/// Mean of `depth` over the vertices `ids`.
fn lips_depth(depth: &[f32], ids: &[usize]) -> f32 {
    ids.iter().map(|&i| depth[i]).sum::<f32>() / ids.len().max(1) as f32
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
        let interior = MouthInterior::new(&template.mesh.positions, &rig.neutral[..468]);
        let edge: std::collections::BTreeSet<usize> =
            template.boundary_loops().into_iter().flatten().collect();
        let foldable = template
            .triangles
            .iter()
            .map(|t| !t.iter().any(|&v| edge.contains(&(v as usize))))
            .collect();
        FaceCompositor {
            template,
            rig,
            camera,
            lighting,
            appearance,
            relight: Relight::Luminance,
            mouths: MouthBank::default(),
            interior,
            foldable,
        }
    }

    /// The compositor relighting moved pixels as `relight` says.
    pub fn with_relight(mut self, relight: Relight) -> Self {
        self.relight = relight;
        self
    }

    /// The compositor with a clip's mouth bank: where the target opens the lips beyond the
    /// source, the interior comes from the bank's donors.
    pub fn with_mouths(mut self, mouths: MouthBank) -> Self {
        self.mouths = mouths;
        self
    }

    /// The clip's mouth bank.
    pub fn mouths(&self) -> &MouthBank {
        &self.mouths
    }

    /// The mouth shape of `weights` under `pose`.
    pub fn mouth_shape(&self, pose: &Pose, weights: &[f32]) -> MouthShape {
        MouthShape::of(&self.rig, weights, pose)
    }

    /// A mouth donor: frame `index` (decoded as `image`) with its tracked `weights` and `pose`.
    pub fn donor(
        &self,
        index: usize,
        image: &RgbImage,
        pose: &Pose,
        weights: &[f32],
    ) -> MouthDonor {
        let shape = self.rig.shape(weights);
        let posed = pose_mesh(&self.template, &shape, pose, &self.camera);
        MouthDonor::new(
            index,
            image,
            MouthShape::of_vertices(&shape, pose),
            &posed.xy,
            self.interior.incisor_edge(pose, &self.camera),
        )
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
    /// `pose`, its irises at `irises` when tracked: `[x, y, radius]` pixels, subject's left and
    /// right) by the face with `target` weights. Returns what changed, or none when the face is
    /// not in the picture.
    pub fn compose(
        &self,
        frame: &mut RgbImage,
        pose: &Pose,
        source: &[f32],
        target: &[f32],
        irises: Option<&[[f32; 3]; 2]>,
    ) -> Option<Composite> {
        let (fw, fh) = frame.dimensions();
        let src = pose_mesh(&self.template, &self.rig.shape(source), pose, &self.camera);
        let target_shape = self.rig.shape(target);
        let dst = pose_mesh(&self.template, &target_shape, pose, &self.camera);
        let uvs: &[[f32; 2]] = match &self.appearance {
            FaceAppearance::Warp => &src.xy,
            FaceAppearance::Albedo(_) => &self.template.mesh.uvs,
        };
        let unfolded =
            unfolded_triangles(&self.template.triangles, &self.foldable, &src.xy, &dst.xy);
        let triangles = &unfolded[..];
        let mesh = |normals| ScreenMesh {
            xy: &dst.xy,
            depth: &dst.depth,
            normals,
            uvs,
            triangles,
        };
        // With the warp, also the source normal of each target pixel's surface point, for
        // relighting it.
        let (passes, old_normals) = match self.appearance {
            FaceAppearance::Warp => {
                let (p, old) =
                    rasterize_with_normals(&mesh(&dst.normals[..]), &src.normals, fw, fh);
                (p, Some(old))
            }
            FaceAppearance::Albedo(_) => (rasterize(&mesh(&dst.normals[..]), fw, fh), None),
        };
        if passes.width == 0 || passes.height == 0 {
            return None;
        }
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
        let ratios = match (&self.appearance, &old_normals, self.relight) {
            (FaceAppearance::Warp, Some(old), Relight::Luminance) => {
                Some(relight_ratios(&passes, old, &self.lighting))
            }
            _ => None,
        };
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
                    match self.relight {
                        Relight::Luminance => {
                            let r = ratios.as_ref().map_or(1.0, |r| r[i]);
                            c.map(|v| v * r)
                        }
                        Relight::PerChannel => {
                            let (now, before) = (
                                self.lighting.shading(passes.normal[i]),
                                self.lighting.shading(old[i]),
                            );
                            std::array::from_fn(|k| {
                                c[k] * (now[k] / before[k].max(1e-3)).clamp(0.5, 2.0)
                            })
                        }
                    }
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
        // The mouth layer: the source's own interior, warped column by column into the target's
        // inner-lip contour (`opening`); where the target opens beyond the source, the interior retrieved from the clip's mouth bank, or, when
        // the bank has no donor open enough, the synthesised one (teeth in a dark cavity).
        let area_dst = polygon_area(&mouth_dst);
        if area_dst > 2.0 {
            let incisors = self.interior.incisor_edge(pose, &self.camera);
            let own_warp = OpeningWarp::new(
                &mouth_dst,
                &mouth_src,
                INNER_CORNER,
                Some(Incisors {
                    donor: incisors,
                    target: incisors,
                }),
                Some(SameHead {
                    scale: 1.0,
                    widened: side_teeth(source, target) * teeth_resolved(&mouth_src),
                }),
            );
            let (lo, hi) = bounds(&mouth_dst);
            // How much of the target's opening the source's opens, per column (0 where its
            // lips meet), and the least of it.
            let column_ratio =
                |q: [f32; 2]| own_warp.as_ref().map_or(Some(0.0), |w| w.column_ratio(q));
            let least = (lo[0].floor() as i64..=hi[0].ceil() as i64)
                .filter_map(|x| {
                    let x = x as f32 + 0.5;
                    let (top, bottom) = column_span(&mouth_dst, x)?;
                    column_ratio([x, 0.5 * (top + bottom)])
                })
                .fold(f32::MAX, f32::min);
            let target_mouth = MouthShape::of_vertices(&target_shape, pose);
            let retrieval = (least < OWN_INTERIOR)
                .then(|| self.mouths.retrieve(&target_mouth))
                .flatten();
            // How far the bank can be trusted: fully while its best donor opens at least
            // DONOR_OPENING[1] of the target's opening, not below DONOR_OPENING[0].
            let trust = retrieval.as_ref().map_or(0.0, |r| {
                let opening = self.mouths.donors()[r.donors[0].0].shape.area()
                    / target_mouth.area().max(1e-6);
                ((opening - DONOR_OPENING[0]) / (DONOR_OPENING[1] - DONOR_OPENING[0]))
                    .clamp(0.0, 1.0)
            });
            let outer: Vec<[f32; 2]> = outer_lip_loop().iter().map(|&i| src.xy[i]).collect();
            let lips = lip_colour(frame, &outer, &mouth_src);
            // The shares of the three interiors where the source's column opens `ratio` of the
            // target's: the source's own while it opens enough of it (against a bank donor it
            // gives way early, [BANK_INTERIOR, OWN_INTERIOR]; against the synthesised one it is
            // kept stretched much further, [SYNTH_INTERIOR, 2 SYNTH_INTERIOR]: a photo's real
            // teeth beat rendered ones).
            let shares = |ratio: f32| {
                let ramp = |lo: f32, hi: f32| ((ratio - lo) / (hi - lo)).clamp(0.0, 1.0);
                let (own_vs_bank, own_vs_synth) = (
                    ramp(BANK_INTERIOR, OWN_INTERIOR),
                    ramp(SYNTH_INTERIOR, 2.0 * SYNTH_INTERIOR),
                );
                (
                    trust * own_vs_bank + (1.0 - trust) * own_vs_synth,
                    trust * (1.0 - own_vs_bank),
                    (1.0 - trust) * (1.0 - own_vs_synth),
                )
            };
            // The synthesised teeth fill the columns no interior opens enough, and the band a
            // lip raised above the upper incisors' edge uncovers.
            let raised =
                column_span(&mouth_dst, incisors[0]).is_some_and(|(top, _)| top < incisors[1]);
            let lo_x = lo[0].floor().max(rect.x0 as f32) as usize;
            let hi_x = hi[0].ceil().min(rect.x1 as f32 - 1.0) as usize;
            let lo_y = lo[1].floor().max(rect.y0 as f32) as usize;
            let hi_y = hi[1].ceil().min(rect.y1 as f32 - 1.0) as usize;
            let teeth = (raised || shares(least).2 > 0.0).then(|| {
                let lip_depth = lips_depth(&dst.depth, &inner_lip_loop());
                let window = [lo_x, lo_y, hi_x, hi_y].map(|v| v as u32);
                self.interior
                    .render(target, pose, &self.camera, (fw, fh), window, lip_depth)
            });
            let donor_warps = retrieval
                .as_ref()
                .filter(|_| trust > 0.0)
                .map(|r| self.mouths.warps(r, &mouth_dst, incisors));
            for x in lo_x..=hi_x {
                let column = column_span(&mouth_dst, x as f32 + 0.5);
                // A slit of a column (under THIN_OPENING pixels tall) shows what the source
                // shows there, its lips meeting, not another interior squeezed into a line —
                // nor the cavity or the bare teeth of a wider opening, which in a slit one or
                // two pixels tall fall on single pixels: a dotted white or dark line.
                let open = column.map_or(1.0, |(top, bottom)| {
                    ((bottom - top - THIN_OPENING[0]) / (THIN_OPENING[1] - THIN_OPENING[0]))
                        .clamp(0.0, 1.0)
                });
                for y in lo_y..=hi_y {
                    let q = [x as f32 + 0.5, y as f32 + 0.5];
                    if !inside(q, &mouth_dst) {
                        continue;
                    }
                    let (own_share, bank_share, synth_share) =
                        shares(column_ratio(q).unwrap_or(0.0));
                    let own = 1.0 - open * (1.0 - own_share);
                    let (bank, synthesised) = (open * bank_share, open * synth_share);
                    let down =
                        column.map_or(0.5, |(top, bottom)| (q[1] - top) / (bottom - top).max(1e-3));
                    let mut c = [0.0f32; 3];
                    let synth = teeth.as_ref().map_or_else(
                        || cavity(down, lips),
                        |t| t.colour(x as u32, y as u32, down, lips, &self.lighting),
                    );
                    if own > 0.0 {
                        let s = match own_warp.as_ref().and_then(|w| w.map(q)) {
                            Some(m) => mix(
                                mix(
                                    bilinear(frame, m.at[0], m.at[1]),
                                    gap_colour(|p| bilinear(frame, p[0], p[1]), &m, lips),
                                    m.cavity * open,
                                ),
                                synth,
                                m.teeth * open,
                            ),
                            None => cavity(down, lips),
                        };
                        c = s.map(|v| v * own);
                    }
                    if let (Some(r), Some(warps)) = (&retrieval, &donor_warps) {
                        let s = self.mouths.sample(r, warps, q, lips, synth);
                        for k in 0..3 {
                            c[k] += bank * s[k];
                        }
                    }
                    if teeth.is_some() {
                        for k in 0..3 {
                            c[k] += synthesised * synth[k];
                        }
                    }
                    let j = (y - rect.y0) * rw + (x - rect.x0);
                    front.data[j * 3..j * 3 + 3].copy_from_slice(&c);
                    mask.data[j] = 1.0;
                }
            }
        }
        // The eye layers: the eyeball stays where it is (same pose, same gaze), so inside the
        // target's lid opening each pixel shows the source's eye at the same place; where the
        // target opens wider than the source, the uncovered eyeball is drawn (the tracked iris,
        // the white beside it), never taken from the source's lid.
        for (e, left) in [true, false].into_iter().enumerate() {
            let ring = eye_loop(left);
            let eye_dst: Vec<[f32; 2]> = ring.iter().map(|&i| dst.xy[i]).collect();
            let eye_src: Vec<[f32; 2]> = ring.iter().map(|&i| src.xy[i]).collect();
            let blink = index(if left {
                "eyeBlinkLeft"
            } else {
                "eyeBlinkRight"
            });
            let eye = EyeOpening {
                dst: &eye_dst,
                src: &eye_src,
                iris: irises.map(|i| i[e]),
                closing: blink.is_some_and(|k| source.get(k).is_some_and(|&w| w >= CLOSING_EYE)),
            };
            eye_layer(frame, &eye, &rect, &mut front, &mut mask);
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

/// One eye's lid contour as a closed loop of vertex ids (upper lid outer → inner corner, lower
/// lid back); `left` is the subject's left eye.
fn eye_loop(left: bool) -> Vec<usize> {
    if left {
        mouth::closed_loop(&LEFT_EYE_UPPER, &LEFT_EYE_LOWER)
    } else {
        mouth::closed_loop(&RIGHT_EYE_UPPER, &RIGHT_EYE_LOWER)
    }
}

/// How the face layer relights a source pixel moved to a new normal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Relight {
    /// By the ratio of the SH shading's luminance ([`relit`]): what the product does.
    Luminance,
    /// By the ratio of each channel's SH shading, within [0.5, 2]: how the bundled rig's weight
    /// scales were measured (`export::still::prepare_rig`, 2026-12-18), kept so that the
    /// committed rig stays reproducible until it is measured again.
    PerChannel,
}

/// Rec. 601 luminance of an RGB colour.
fn luminance(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// The ratio of the SH shading's luminance at each face pixel's new normal and at its old
/// (`old`: the source normals of `passes`' pixels), within [0.5, 2], by which its source colour
/// is relit: the light's change brightens or darkens the skin and keeps its hue (per-channel
/// ratios of the clip's SH bands turned stretched skin grey — on d20 → surprised the upper lids
/// under the raised brows went silvery, G/R 0.79, B/R 0.72 of the relit skin, against 0.71 /
/// 0.64 relit by luminance). Each ratio is held within [`RELIGHT_SPREAD`] of the mean of the
/// ratios within [`RELIGHT_REACH`] pixels around it (weighted by coverage): the light changes
/// slowly over skin, where a crease of the mesh turns its normals from one row of pixels to the
/// next (d20 → angry: under the lowered brow, the row of lid skin above the lashes was relit at
/// twice its brightness, a white streak). The mean itself is not used: averaged 5 × 5, the
/// shading's change softened around the mouth and W009's happy → neutral read P(happy) 0.34
/// instead of 0.26.
fn relight_ratios(passes: &Passes, old: &[[f32; 3]], lighting: &Lighting) -> Vec<f32> {
    let (w, h) = (passes.width as usize, passes.height as usize);
    let (mut weighted, mut weight) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
    for i in 0..w * h {
        let a = passes.coverage[i];
        if a <= 0.0 {
            continue;
        }
        let now = luminance(lighting.shading(passes.normal[i]));
        let before = luminance(lighting.shading(old[i])).max(1e-3);
        weighted[i] = a * (now / before).clamp(0.5, 2.0);
        weight[i] = a;
    }
    let (mean, n) = (
        box_sum(&weighted, w, h, RELIGHT_REACH),
        box_sum(&weight, w, h, RELIGHT_REACH),
    );
    (0..w * h)
        .map(|i| {
            if weight[i] <= 0.0 {
                return 1.0;
            }
            let (r, m) = (weighted[i] / weight[i], mean[i] / n[i]);
            r.clamp(m / (1.0 + RELIGHT_SPREAD), m * (1.0 + RELIGHT_SPREAD))
        })
        .collect()
}

/// How far (fraction) a pixel's relighting ratio may stand above or below the mean of the
/// ratios around it.
const RELIGHT_SPREAD: f32 = 0.15;

/// Pixels on each side of the window whose mean ratio bounds a pixel's.
const RELIGHT_REACH: usize = 2;

/// The sum of `v` (a `w` × `h` plane) over the square of `reach` pixels on each side of each
/// pixel, clipped to the plane.
fn box_sum(v: &[f32], w: usize, h: usize, reach: usize) -> Vec<f32> {
    let mut rows = vec![0.0f32; w * h];
    for y in 0..h {
        let row = &v[y * w..(y + 1) * w];
        let mut sum: f32 = row[..reach.min(w)].iter().sum();
        for x in 0..w {
            if x + reach < w {
                sum += row[x + reach];
            }
            if x > reach {
                sum -= row[x - reach - 1];
            }
            rows[y * w + x] = sum;
        }
    }
    let mut out = vec![0.0f32; w * h];
    let mut sum: Vec<f32> = vec![0.0; w];
    for y in 0..reach.min(h) {
        for x in 0..w {
            sum[x] += rows[y * w + x];
        }
    }
    for y in 0..h {
        if y + reach < h {
            for x in 0..w {
                sum[x] += rows[(y + reach) * w + x];
            }
        }
        if y > reach {
            for x in 0..w {
                sum[x] -= rows[(y - reach - 1) * w + x];
            }
        }
        out[y * w..(y + 1) * w].copy_from_slice(&sum);
    }
    out
}

/// The lid margin's band (lashes and the wet line) as a fraction of the source opening's height
/// in its column: upper and lower lid.
const LID_BAND: [f32; 2] = [0.3, 0.15];

/// The vertical span (top, bottom) of polygon `p` on the line x = `x`, if it crosses it.
pub(crate) fn column_span(p: &[[f32; 2]], x: f32) -> Option<(f32, f32)> {
    let mut span: Option<(f32, f32)> = None;
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        if (a[0] <= x) == (b[0] <= x) {
            continue;
        }
        let y = a[1] + (x - a[0]) * (b[1] - a[1]) / (b[0] - a[0]);
        span = Some(span.map_or((y, y), |(t, u)| (t.min(y), u.max(y))));
    }
    span
}

/// Iris radius over the eye fissure's width (corner to corner), for eyes tracked without irises:
/// MediaPipe's iris landmarks give 0.214 on the bundled astronaut and on W009.
const IRIS_OVER_WIDTH: f32 = 0.21;

/// The distance (pixels) from the source's visible eyeball over which the drawn iris fades in
/// from the nearest visible row.
const SEAM_PX: f32 = 2.0;

/// Columns on each side over which a widened eye's stretched white is averaged.
const WHITE_SPREAD_PX: i32 = 1;

/// The source eyeBlink from which an eye is closing (as in `transform::keep_blinks`): its
/// opening shows lashes rather than an eyeball to extend (the fit's lids lag a fast blink).
const CLOSING_EYE: f32 = 0.3;

/// A pixel of the eye opening: centre, colour, luminance.
type Px = ([f32; 2], [f32; 3], f32);

/// The iris of an open eye as a disk, found as the dark part of the lid opening and fitted with
/// the anatomical radius (the lids usually hide its top and often its bottom), with the mean
/// colour of the iris and of the white beside it.
struct Iris {
    centre: [f32; 2],
    radius: f32,
    colour: [f32; 3],
    white: [f32; 3],
}

impl Iris {
    /// The iris in the opening `src` (a closed lid loop whose first and ninth points are the
    /// corners) of `frame`, `tracked` when the tracker placed it (`[x, y, radius]`): the
    /// pixels between the lid bands darker than halfway between their darkest and brightest
    /// inside the disk give its colour, the brighter ones outside it the white. Untracked, the
    /// disk is found from the dark pixels: their centre's x, a radius of [`IRIS_OVER_WIDTH`] of
    /// the corners' distance, and the height whose circle best matches the dark rows' widths.
    /// None when the opening shows no clear iris and white.
    fn find(frame: &RgbImage, src: &[[f32; 2]], tracked: Option<[f32; 3]>) -> Option<Iris> {
        let (lo, hi) = bounds(src);
        let (fw, fh) = (frame.width() as f32, frame.height() as f32);
        let mut pixels = Vec::new();
        for y in lo[1].max(0.0) as u32..hi[1].min(fh) as u32 {
            for x in lo[0].max(0.0) as u32..hi[0].min(fw) as u32 {
                let q = [x as f32 + 0.5, y as f32 + 0.5];
                // Between the lid bands only: the lashes are dark too.
                let Some((s0, s1)) = column_span(src, q[0]) else {
                    continue;
                };
                let h = s1 - s0;
                if q[1] > s0 + LID_BAND[0] * h && q[1] < s1 - LID_BAND[1] * h {
                    let c = frame.get_pixel(x, y).0.map(f32::from);
                    pixels.push((q, c, luminance(c)));
                }
            }
        }
        let (min, max) = pixels
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.2), b.max(p.2)));
        if pixels.len() < 8 || max - min < 40.0 {
            return None;
        }
        let cut = 0.5 * (min + max);
        let (centre, radius) = match tracked {
            Some([x, y, r]) if r > 0.5 => ([x, y], r),
            _ => Self::disk_of_dark(&pixels, cut, src)?,
        };
        let inside = |q: [f32; 2]| {
            (q[0] - centre[0]).powi(2) + (q[1] - centre[1]).powi(2) <= radius * radius
        };
        let mean = |keep: &dyn Fn(&Px) -> bool| -> Option<[f32; 3]> {
            let set: Vec<&Px> = pixels.iter().filter(|p| keep(p)).collect();
            let n = set.len() as f32;
            (!set.is_empty())
                .then(|| std::array::from_fn(|k| set.iter().map(|p| p.1[k]).sum::<f32>() / n))
        };
        let colour = mean(&|p| p.2 < cut && inside(p.0))?;
        // The white: the brighter half of the light pixels outside the iris (the rest is the
        // lids' shade on it).
        let mut light: Vec<f32> = pixels
            .iter()
            .filter(|p| p.2 >= cut && !inside(p.0))
            .map(|p| p.2)
            .collect();
        light.sort_by(f32::total_cmp);
        let bright = *light.get(light.len() / 2)?;
        let white = mean(&|p| p.2 >= bright && !inside(p.0))?;
        Some(Iris {
            centre,
            radius,
            colour,
            white,
        })
    }

    /// The iris disk (centre, radius) of an untracked eye from its dark `pixels` (luminance
    /// below `cut`) in the opening `src`.
    fn disk_of_dark(pixels: &[Px], cut: f32, src: &[[f32; 2]]) -> Option<([f32; 2], f32)> {
        let dark: Vec<&Px> = pixels.iter().filter(|p| p.2 < cut).collect();
        if dark.is_empty() {
            return None;
        }
        let cx = dark.iter().map(|p| p.0[0]).sum::<f32>() / dark.len() as f32;
        // Each row's run of dark pixels through the one nearest the centre's x (the lashes in
        // the corners are dark too).
        let mut rows: std::collections::BTreeMap<i32, Vec<f32>> = Default::default();
        for p in &dark {
            rows.entry(p.0[1] as i32).or_default().push(p.0[0]);
        }
        let half_widths: Vec<(f32, f32)> = rows
            .iter_mut()
            .filter_map(|(&y, xs)| {
                xs.sort_by(f32::total_cmp);
                let near = xs
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (a.1 - cx).abs().total_cmp(&(b.1 - cx).abs()))?
                    .0;
                if (xs[near] - cx).abs() > 1.5 {
                    return None;
                }
                let (mut i, mut j) = (near, near);
                while i > 0 && xs[i] - xs[i - 1] <= 1.5 {
                    i -= 1;
                }
                while j + 1 < xs.len() && xs[j + 1] - xs[j] <= 1.5 {
                    j += 1;
                }
                Some((y as f32 + 0.5, 0.5 * (xs[j] - xs[i] + 1.0)))
            })
            .collect();
        let (a, b) = (src[0], src[src.len() / 2]);
        let width = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let radius = IRIS_OVER_WIDTH * width;
        let (top, bottom) = (half_widths.first()?.0, half_widths.last()?.0);
        // The centre's height: a circle of this radius is √(r² − (y − c)²) wide at row y.
        let misfit = |c: f32| -> f32 {
            half_widths
                .iter()
                .map(|&(y, h)| {
                    let want = (radius * radius - (y - c).powi(2)).max(0.0).sqrt();
                    (want - h).powi(2)
                })
                .sum()
        };
        let steps = 64;
        let (from, to) = (bottom - radius, top + radius);
        let cy = (0..=steps)
            .map(|k| from + (to - from) * k as f32 / steps as f32)
            .min_by(|&p, &q| misfit(p).total_cmp(&misfit(q)))?;
        Some(([cx, cy], radius))
    }

    fn covers(&self, x: f32, y: f32) -> bool {
        (x - self.centre[0]).powi(2) + (y - self.centre[1]).powi(2) <= self.radius.powi(2)
    }

    /// The colour of the eyeball at `q` between a widened eye's lids, the source's visible rows
    /// of column `sx` being `shown` (top, bottom). Inside the iris disk: the source's own iris
    /// where it shows there; beyond it the iris mirrored from its visible part about its centre
    /// (its limbal ring and texture, no lighter than its mean: lighter is the lower lid's blur
    /// or a catchlight, which then showed twice), its mean colour where the mirror falls outside
    /// what shows, faded in over [`SEAM_PX`] from the nearest visible row. Outside the disk the
    /// white at `stretched` (the source row the target's opening maps `q` to when stretched onto
    /// the source's: the shade under each lid moves with the lid, and the white's shading
    /// toward the corners is kept), beside the iris where that row is iris, or the white's mean
    /// colour where that falls outside the source's opening `src`. (Stretching only the rows
    /// the lid uncovered drew the white's shade twice, a light streak across the eye under a
    /// dark one.)
    fn widened(
        &self,
        frame: &RgbImage,
        src: &[[f32; 2]],
        q: [f32; 2],
        sx: f32,
        shown: (f32, f32),
        stretched: f32,
    ) -> [f32; 3] {
        if !self.covers(q[0], q[1]) {
            if !self.covers(sx, stretched) {
                return self.stretched_white(frame, src, sx, stretched);
            }
            // The stretched row is iris here: the white just beside the iris on that row.
            let dy = stretched - self.centre[1];
            let half = (self.radius * self.radius - dy * dy).max(0.0).sqrt() + 1.0;
            let beside = if sx < self.centre[0] {
                self.centre[0] - half
            } else {
                self.centre[0] + half
            };
            return match column_span(src, beside) {
                Some((s0, s1)) if (s0..=s1).contains(&stretched) => {
                    bilinear(frame, beside, stretched)
                }
                _ => self.white,
            };
        }
        if (shown.0..=shown.1).contains(&q[1]) {
            return bilinear(frame, sx, q[1]);
        }
        let mirrored = 2.0 * self.centre[1] - q[1];
        let iris = if (shown.0..=shown.1).contains(&mirrored) && self.covers(sx, mirrored) {
            self.no_lighter(bilinear(frame, sx, mirrored))
        } else {
            self.colour
        };
        let nearest = q[1].clamp(shown.0, shown.1);
        let t = ((q[1] - nearest).abs() / SEAM_PX).min(1.0);
        mouth::mix(self.no_lighter(bilinear(frame, sx, nearest)), iris, t)
    }

    /// The white at source row `y` of column `sx`, averaged over the columns within
    /// [`WHITE_SPREAD_PX`] whose row `y` is white (inside the opening `src`, outside the iris):
    /// stretched onto a taller opening, the white's column-to-column texture (a lash's shadow,
    /// the limbus's blur) would otherwise become vertical bars.
    fn stretched_white(&self, frame: &RgbImage, src: &[[f32; 2]], sx: f32, y: f32) -> [f32; 3] {
        let mut sum = [0.0f32; 3];
        let mut n = 0.0f32;
        for k in -WHITE_SPREAD_PX..=WHITE_SPREAD_PX {
            let x = sx + k as f32;
            let white = !self.covers(x, y)
                && column_span(src, x).is_some_and(|(s0, s1)| (s0..=s1).contains(&y));
            if white {
                let c = bilinear(frame, x, y);
                for (acc, v) in sum.iter_mut().zip(c) {
                    *acc += v;
                }
                n += 1.0;
            }
        }
        if n == 0.0 {
            bilinear(frame, sx, y)
        } else {
            sum.map(|v| v / n)
        }
    }

    /// `c` darkened to at most the iris's mean luminance.
    fn no_lighter(&self, c: [f32; 3]) -> [f32; 3] {
        let (l, cap) = (luminance(c), luminance(self.colour));
        if l > cap { c.map(|v| v * cap / l) } else { c }
    }
}

/// One eye's lid openings (closed lid loops, image pixels) and its tracked iris.
struct EyeOpening<'a> {
    /// The target's opening.
    dst: &'a [[f32; 2]],
    /// The source's opening.
    src: &'a [[f32; 2]],
    /// The source frame's tracked iris `[x, y, radius]`, when tracked.
    iris: Option<[f32; 3]>,
    /// Whether the source's lids are closing (a blink): nothing of the eyeball is extended.
    closing: bool,
}

/// Writes one eye's layer, column by column: the target opening `dst` shows the source frame's
/// eye from the source opening `src`. Each lid's margin band ([`LID_BAND`]: lashes, wet line)
/// follows its lid; between the bands the eyeball stays where it is (same pose, same gaze),
/// and where the target opens beyond the source the uncovered eyeball is drawn
/// ([`Iris::widened`]), never taken from the source's lid; a closing eye (or one without a
/// clear iris) extends the inner edge of the source's bands instead. A closed source eye (no
/// eyeball to show) writes nothing.
fn eye_layer(frame: &RgbImage, eye: &EyeOpening, rect: &Rect, front: &mut Plane, mask: &mut Plane) {
    let (dst, src) = (eye.dst, eye.src);
    if polygon_area(src) < 4.0 || polygon_area(dst) < 1.0 {
        return;
    }
    let (src_lo, src_hi) = bounds(src);
    let iris = (!eye.closing)
        .then(|| Iris::find(frame, src, eye.iris))
        .flatten();
    let rw = rect.x1 - rect.x0;
    let (lo, hi) = bounds(dst);
    let x0 = lo[0].floor().max(rect.x0 as f32) as usize;
    let x1 = (hi[0].ceil() as usize).min(rect.x1.saturating_sub(1));
    let y0 = lo[1].floor().max(rect.y0 as f32) as usize;
    let y1 = (hi[1].ceil() as usize).min(rect.y1.saturating_sub(1));
    for x in x0..=x1 {
        let qx = x as f32 + 0.5;
        let Some((d0, d1)) = column_span(dst, qx) else {
            continue;
        };
        // Beyond the source's corners the nearest column of the source opening stands in.
        let sx = qx.clamp(src_lo[0] + 0.5, src_hi[0] - 0.5);
        let Some((s0, s1)) = column_span(src, sx) else {
            continue;
        };
        let height = s1 - s0;
        let (mut up, mut down) = (LID_BAND[0] * height, LID_BAND[1] * height);
        let room = (d1 - d0) / (up + down).max(1e-3);
        if room < 1.0 {
            // A narrower target opening than the two bands: both bands shrink alike.
            up *= room;
            down *= room;
        }
        let (inner0, inner1) = (s0 + LID_BAND[0] * height, s1 - LID_BAND[1] * height);
        // The eyeball between the target's bands, and whether it is taller than the source's.
        let (t0, t1) = (d0 + up, d1 - down);
        let widened = t1 - t0 > inner1 - inner0;
        for y in y0..=y1 {
            let qy = y as f32 + 0.5;
            if qy < d0 || qy > d1 {
                continue;
            }
            let c = if qy < d0 + up {
                bilinear(
                    frame,
                    sx,
                    s0 + (qy - d0) * LID_BAND[0] * height / up.max(1e-3),
                )
            } else if qy > d1 - down {
                bilinear(
                    frame,
                    sx,
                    s1 - (d1 - qy) * LID_BAND[1] * height / down.max(1e-3),
                )
            } else if let Some(i) = iris.as_ref().filter(|_| widened) {
                // A widened eye: the iris stays where it is, the white's shading (the lids'
                // shade under each lid) is stretched between the new lids.
                let t = ((qy - t0) / (t1 - t0).max(1e-3)).clamp(0.0, 1.0);
                let stretched = inner0 + t * (inner1 - inner0);
                i.widened(frame, src, [qx, qy], sx, (inner0, inner1), stretched)
            } else if (inner0..=inner1).contains(&qy) {
                bilinear(frame, sx, qy)
            } else {
                // A row the target shifts beyond the source's eyeball: its nearest row.
                bilinear(frame, sx, qy.clamp(inner0, inner1))
            };
            let j = (y - rect.y0) * rw + (x - rect.x0);
            front.data[j * 3..j * 3 + 3].copy_from_slice(&c);
            mask.data[j] = 1.0;
        }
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
    // Columns: a running count per column of the marked rows within `reach` of row y.
    let mut out = vec![false; w * h];
    let mut count = vec![0usize; w];
    for y in 0..h.min(reach) {
        for x in 0..w {
            count[x] += usize::from(rows[y * w + x]);
        }
    }
    for y in 0..h {
        if y + reach < h {
            for x in 0..w {
                count[x] += usize::from(rows[(y + reach) * w + x]);
            }
        }
        if y > reach {
            for x in 0..w {
                count[x] -= usize::from(rows[(y - reach - 1) * w + x]);
            }
        }
        for x in 0..w {
            out[y * w + x] = count[x] > 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_triangle_that_turns_over_is_left_out_unless_on_the_edge_and_the_others_kept() {
        // A strip of three triangles; in the target the middle vertex pair is pushed past the
        // top pair (a fold), turning the middle triangle over; the last one keeps its order.
        let src = [
            [0.0, 0.0],
            [10.0, 0.0],
            [0.0, 4.0],
            [10.0, 4.0],
            [0.0, 8.0],
            [10.0, 8.0],
        ];
        let mut dst = src;
        dst[2] = [0.0, -1.0];
        let triangles = [[0, 1, 2], [1, 3, 2], [2, 3, 4]];
        assert!(signed_area(&src, &triangles[0]) * signed_area(&dst, &triangles[0]) < 0.0);
        let all = [true; 3];
        assert_eq!(
            unfolded_triangles(&triangles, &all, &src, &dst),
            vec![[1, 3, 2], [2, 3, 4]]
        );
        // Unmoved, nothing is left out; a source triangle too thin to have an orientation is
        // kept whatever the target does, and so is one on the mesh's edge.
        assert_eq!(
            unfolded_triangles(&triangles, &all, &src, &src),
            triangles.to_vec()
        );
        let mut thin = src;
        thin[2] = [0.001, 0.001];
        assert_eq!(
            unfolded_triangles(&triangles[..1], &all, &thin, &dst),
            vec![[0, 1, 2]]
        );
        assert_eq!(
            unfolded_triangles(&triangles, &[false, true, true], &src, &dst),
            triangles.to_vec()
        );
    }

    /// A closed lid loop (corners at indices 0 and 8) of an eye centred at (`cx`, `cy`), `w` wide,
    /// its upper lid `up` and its lower lid `down` pixels from the centre line.
    fn lids(cx: f32, cy: f32, w: f32, up: f32, down: f32) -> Vec<[f32; 2]> {
        let upper = (0..9).map(|i| {
            let a = std::f32::consts::PI * i as f32 / 8.0;
            [cx - 0.5 * w * a.cos(), cy - up * a.sin()]
        });
        let lower = (1..8).rev().map(|i| {
            let a = std::f32::consts::PI * i as f32 / 8.0;
            [cx - 0.5 * w * a.cos(), cy + down * a.sin()]
        });
        upper.chain(lower).collect()
    }

    /// The eye layer of an 80 × 40 `frame` whose eye opens `src` and the target `dst`, its
    /// iris `[x, y, radius]`: the front plane and the mask.
    fn eye_layer_of(
        frame: &RgbImage,
        src: &[[f32; 2]],
        dst: &[[f32; 2]],
        iris: [f32; 3],
    ) -> (Plane, Plane) {
        let rect = Rect {
            x0: 0,
            y0: 0,
            x1: 80,
            y1: 40,
        };
        let mut front = Plane::new(80, 40, 3);
        let mut mask = Plane::new(80, 40, 1);
        let eye = EyeOpening {
            dst,
            src,
            iris: Some(iris),
            closing: false,
        };
        eye_layer(frame, &eye, &rect, &mut front, &mut mask);
        (front, mask)
    }

    /// Luminance of pixel (`x`, `y`) of an 80-pixel-wide colour plane.
    fn luma_at(front: &Plane, x: usize, y: usize) -> f32 {
        let j = (y * 80 + x) * 3;
        luminance([front.data[j], front.data[j + 1], front.data[j + 2]])
    }

    #[test]
    fn a_widened_eye_draws_its_white_once_and_its_iris_no_lighter_than_itself() {
        // A narrow dim eye like d20's: skin around, a dark iris taller than the opening, the
        // white beside it shaded under the upper lid and lighter toward the lower lid, whose
        // blurred margin is light.
        let (cx, cy, r) = (40.0, 20.0, 6.0);
        let frame = RgbImage::from_fn(80, 40, |x, y| {
            let (x, y) = (x as f32 + 0.5, y as f32 + 0.5);
            let v = if (x - cx).powi(2) + (y - cy).powi(2) <= r * r {
                if y > cy + 3.0 { 70.0 } else { 35.0 }
            } else if (y - cy).abs() < 5.0 {
                60.0 + 12.0 * (y - cy + 5.0)
            } else {
                150.0
            };
            image::Rgb([v as u8, (0.6 * v) as u8, (0.55 * v) as u8])
        });
        let src = lids(cx, cy, 36.0, 4.5, 4.5);
        // The target raises the upper lid by 3 px.
        let dst = lids(cx, cy, 36.0, 7.5, 4.5);
        let (front, mask) = eye_layer_of(&frame, &src, &dst, [cx, cy, r]);
        let luma = |x: usize, y: usize| luma_at(&front, x, y);
        // Beside the iris the white lightens steadily from the upper lid's band down: its shade
        // under the lid is drawn once (stretching only the uncovered rows drew it twice, a
        // light streak under the raised lashes).
        for x in [28, 30, 50, 52] {
            let (top, bottom) = column_span(&dst, x as f32 + 0.5).unwrap();
            let height = column_span(&src, x as f32 + 0.5)
                .map(|(a, b)| b - a)
                .unwrap();
            let rows: Vec<usize> = (0..40)
                .filter(|&y| {
                    let q = y as f32 + 0.5;
                    q > top + LID_BAND[0] * height && q < bottom - LID_BAND[1] * height
                })
                .collect();
            assert!(rows.len() >= 4, "column {x}: {rows:?}");
            for w in rows.windows(2) {
                assert!(
                    luma(x, w[1]) >= luma(x, w[0]) - 1.0,
                    "column {x}: row {} {} then row {} {}",
                    w[0],
                    luma(x, w[0]),
                    w[1],
                    luma(x, w[1])
                );
            }
        }
        // Above the visible iris the drawn iris is no lighter than the iris's mean: its
        // visible bottom blurs into the lower lid, and mirroring it drew a light line.
        let iris_mean = 35.0 * (0.299 + 0.587 * 0.6 + 0.114 * 0.55);
        for y in 13..16 {
            assert!(luma(40, y) <= iris_mean + 2.0, "row {y}: {}", luma(40, y));
        }
        assert!(mask.data[13 * 80 + 40] > 0.0);
    }

    #[test]
    fn a_widened_eyes_white_keeps_no_bars_of_its_columns_texture() {
        // A bright eye like the astronaut's: its white's columns alternate light and grey (a
        // lash's shadow, the limbus's blur) and the target opens it half as tall again.
        let (cx, cy, r) = (40.0, 20.0, 4.0);
        let frame = RgbImage::from_fn(80, 40, |x, y| {
            let (xf, yf) = (x as f32 + 0.5, y as f32 + 0.5);
            let v = if (xf - cx).powi(2) + (yf - cy).powi(2) <= r * r {
                60.0
            } else if (yf - cy).abs() < 5.0 {
                if x % 2 == 0 { 230.0 } else { 170.0 }
            } else {
                190.0
            };
            image::Rgb([v as u8, (0.9 * v) as u8, (0.85 * v) as u8])
        });
        let src = lids(cx, cy, 36.0, 4.5, 4.5);
        let dst = lids(cx, cy, 36.0, 9.0, 4.5);
        let (front, _) = eye_layer_of(&frame, &src, &dst, [cx, cy, r]);
        let luma = |x: usize, y: usize| luma_at(&front, x, y);
        // Along the row through the iris's top, in the white beside it: the source's columns
        // differ by 60 levels (55 in luminance, as they stay when the columns are stretched
        // alone), the stretched white's neighbours by a third of that.
        let y = 15;
        let steps: Vec<f32> = (27..33)
            .chain(47..53)
            .map(|x| (luma(x + 1, y) - luma(x, y)).abs())
            .collect();
        let worst = steps.iter().copied().fold(0.0, f32::max);
        assert!(worst < 25.0, "column-to-column steps {steps:?}");
        assert!(
            luma(25, y) > 150.0,
            "the white stays white: {}",
            luma(25, y)
        );
    }

    #[test]
    fn relighting_follows_the_lights_change_and_smooths_a_creases_row() {
        // A light from above (+y): a normal turned up is lit 1.5 times as much.
        let mut coefficients = [[0.0f32; 9]; 3];
        for c in &mut coefficients {
            c[0] = 1.0 / 0.282_095;
            c[1] = 1.0 / 0.488_603;
        }
        let light = Lighting { coefficients };
        let (level, up) = ([0.0, 0.0, 1.0], [0.0, 0.5f32.sqrt(), 0.5f32.sqrt()]);
        let raw = luminance(light.shading(up)) / luminance(light.shading(level));
        assert!(raw > 1.5, "{raw}");
        let passes = |normal: &dyn Fn(usize) -> [f32; 3]| Passes {
            frame_size: (12, 12),
            x0: 0,
            y0: 0,
            width: 12,
            height: 12,
            coverage: vec![1.0; 144],
            depth: vec![1.0; 144],
            normal: (0..144).map(normal).collect(),
            uv: vec![[0.0; 2]; 144],
        };
        let old = vec![level; 144];
        // The whole surface turned up: every pixel brightens by the light's ratio, to the edge.
        let all = relight_ratios(&passes(&|_| up), &old, &light);
        assert!(all.iter().all(|&r| (r - raw).abs() < 1e-4), "{all:?}");
        // One row turned up (a crease): held within 15 % of the mean around it (a fifth of it
        // the row's own), it brightens a little instead of a streak.
        let row = relight_ratios(
            &passes(&|i| if i / 12 == 6 { up } else { level }),
            &old,
            &light,
        );
        let expected = (20.0 + 5.0 * raw) / 25.0 * (1.0 + RELIGHT_SPREAD);
        assert!(expected < 0.8 * raw);
        assert!(
            (row[6 * 12 + 6] - expected).abs() < 1e-4,
            "{}",
            row[6 * 12 + 6]
        );
        assert!((row[12 + 6] - 1.0).abs() < 1e-6);
        // The ratio stays within [0.5, 2].
        let mut steep_light = coefficients;
        for c in &mut steep_light {
            c[1] = 20.0;
        }
        let steep = relight_ratios(
            &passes(&|_| up),
            &old,
            &Lighting {
                coefficients: steep_light,
            },
        );
        assert!(steep.iter().all(|&r| (r - 2.0).abs() < 1e-4));
    }
}
