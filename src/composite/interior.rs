//! A synthesised mouth interior for clips that never show their own (Face2Face's fallback):
//! ICT-FaceKit's teeth rows ([`Teeth`]) behind the subject's lips, the upper row with the head
//! and the lower row with the target's jaw, lit by the clip's SH lighting, in a dark cavity that
//! lightens toward the tongue and lies in the upper lip's shadow.

use crate::face::teeth::Teeth;
use crate::fit::{Camera, Pose};
use crate::render::{Lighting, Passes, ScreenMesh, pose_points, rasterize_window, vertex_normals};

/// Enamel's colour (0 … 1) under the frame's light; the light's level is the lit skin's
/// luminance over [`SKIN_LUMA`] (the lighting carries the skin's albedo, and darker skin does
/// not mean darker teeth), at most 1.
const ENAMEL: [f32; 3] = [0.86, 0.83, 0.75];

/// Gum and tongue colour relative to the lips' (wet tissue, a little darker).
const GUM: f32 = 0.85;

/// A typical lit skin's luminance (0 … 1): where the frame's is this or more, the light is full.
const SKIN_LUMA: f32 = 0.45;

/// Teeth this far (cm) behind the lips start to darken, by [`DEPTH_FALLOFF`] per cm.
const FRONT_CM: f32 = 0.6;
const DEPTH_FALLOFF: f32 = 0.45;

/// The cavity's colour as a fraction of the lips' at the top of the opening and at its bottom
/// (the tongue).
const CAVITY: [f32; 2] = [0.12, 0.4];

/// The teeth of one subject, ready to render into frames.
#[derive(Clone, Debug)]
pub struct MouthInterior {
    teeth: Teeth,
}

/// One frame's rendered teeth.
pub struct TeethLayer {
    passes: Passes,
    /// Mean camera depth of the target's inner lips.
    lip_depth: f32,
}

impl MouthInterior {
    /// The bundled teeth placed behind the lips of a subject whose neutral is `subject`
    /// (`canonical`: the canonical face's neutral; 468 vertices each).
    pub fn new(canonical: &[[f32; 3]], subject: &[[f32; 3]]) -> Self {
        MouthInterior {
            teeth: Teeth::bundled().fitted(canonical, subject),
        }
    }

    /// Where the upper incisors' edge shows in the image under `pose` (the upper row is rigid
    /// with the head, so it does not depend on the weights).
    pub fn incisor_edge(&self, pose: &Pose, camera: &Camera) -> [f32; 2] {
        pose_points(&[self.teeth.upper_edge()], pose, camera).1[0]
    }

    /// The teeth for jaw `weights` under `pose`, rasterised into a `width` × `height` frame
    /// within `window` (x0, y0, x1, y1, inclusive: the pixels the layer will be asked for);
    /// `lip_depth`: the target inner lips' mean camera depth.
    pub fn render(
        &self,
        weights: &[f32],
        pose: &Pose,
        camera: &Camera,
        (width, height): (u32, u32),
        window: [u32; 4],
        lip_depth: f32,
    ) -> TeethLayer {
        let (cam, xy, depth) = pose_points(&self.teeth.shape(weights), pose, camera);
        let normals: Vec<[f32; 3]> = vertex_normals(&cam, &self.teeth.triangles)
            .iter()
            .map(|n| [n.x as f32, n.y as f32, n.z as f32])
            .collect();
        // The texture coordinate carries the material: u = 1 on enamel, 0 on gum and tongue.
        let uvs: Vec<[f32; 2]> = self
            .teeth
            .enamel
            .iter()
            .map(|&e| [if e { 1.0 } else { 0.0 }, 0.0])
            .collect();
        let mesh = ScreenMesh {
            xy: &xy,
            depth: &depth,
            normals: &normals,
            uvs: &uvs,
            triangles: &self.teeth.triangles,
        };
        let passes = rasterize_window(&mesh, width, height, window);
        TeethLayer { passes, lip_depth }
    }
}

impl TeethLayer {
    /// The interior's colour at pixel (`x`, `y`), `t` of the way down the opening's column
    /// (0 at the upper lip, 1 at the lower), given the lips' colour and the clip's lighting.
    pub fn colour(&self, x: u32, y: u32, t: f32, lips: [f32; 3], lighting: &Lighting) -> [f32; 3] {
        let t = t.clamp(0.0, 1.0);
        let shadow = lip_shadow(t);
        let cavity = cavity(t, lips);
        let Some(i) = self.passes.index(x, y) else {
            return cavity;
        };
        let a = self.passes.coverage[i];
        if a <= 0.0 {
            return cavity;
        }
        // Lit from the side the camera sees.
        let n = self.passes.normal[i];
        let n = if n[2] < 0.0 { n.map(|c| -c) } else { n };
        let s = lighting.shading(n);
        let luma = (0.299 * s[0] + 0.587 * s[1] + 0.114 * s[2]).max(0.0);
        let light = (luma / SKIN_LUMA).min(1.0);
        // Teeth deeper in the mouth sink into the cavity's shade.
        let behind = (self.passes.depth[i] - self.lip_depth - FRONT_CM).max(0.0);
        let lit = (1.0 - DEPTH_FALLOFF * behind).clamp(0.0, 1.0);
        let enamel = self.passes.uv[i][0].clamp(0.0, 1.0);
        let tooth: [f32; 3] = std::array::from_fn(|k| {
            let e = ENAMEL[k] * light * 255.0;
            (enamel * e + (1.0 - enamel) * GUM * lips[k]) * shadow
        });
        std::array::from_fn(|k| {
            let t = lit * tooth[k] + (1.0 - lit) * cavity[k];
            a * t + (1.0 - a) * cavity[k]
        })
    }
}

/// The upper lip's shade on the top of the opening, `t` of the way down (0 … 1).
fn lip_shadow(t: f32) -> f32 {
    0.7 + 0.3 * smoothstep(0.0, 0.25, t)
}

/// The empty mouth cavity's colour `t` of the way down the opening (0 at the upper lip, 1 at
/// the lower), given the lips' colour: dark under the upper lip, lighter toward the tongue.
pub fn cavity(t: f32, lips: [f32; 3]) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    let shade = (CAVITY[0] + (CAVITY[1] - CAVITY[0]) * t * t) * lip_shadow(t);
    lips.map(|c| c * shade)
}

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::face::Template;
    use crate::face::rig::{self, Rig};
    use crate::render::pose_mesh;

    #[test]
    fn a_raised_upper_lip_shows_the_teeth_over_the_tongue() {
        let template = Template::bundled();
        let face = &template.mesh.positions;
        let interior = MouthInterior::new(face, face);
        let camera = Camera::centred(700.0, 512, 512);
        let pose = Pose {
            rotation_deg: [0.0; 3],
            translation_cm: [0.0, 0.0, -30.0],
        };
        // An open smile: the upper lip raised, the jaw a little open.
        let mut w = [0.0f32; 52];
        for (name, v) in [
            ("mouthUpperUpLeft", 1.0),
            ("mouthUpperUpRight", 1.0),
            ("jawOpen", 0.4),
        ] {
            w[rig::index(name).unwrap()] = v;
        }
        let target = pose_mesh(
            &template,
            &Rig::canonical(&template).shape(&w),
            &pose,
            &camera,
        );
        let (upper, lower) = (target.xy[13], target.xy[14]);
        let layer = interior.render(
            &w,
            &pose,
            &camera,
            (512, 512),
            [0, 0, 511, 511],
            target.depth[13],
        );
        // Beside the gap between the central incisors, from the upper lip down: gum, the upper
        // incisor's crown (0.7 … 1.4 cm, at 23.3 px/cm here), then the tongue and cavity down
        // to the lower lip.
        let x = upper[0] as u32 + 3;
        let material = |y: f32| {
            let i = layer.passes.index(x, y as u32).unwrap();
            (layer.passes.coverage[i] == 1.0).then_some(layer.passes.uv[i][0] > 0.5)
        };
        let ys: Vec<f32> = (0..(lower[1] - upper[1]) as usize)
            .map(|k| upper[1] + k as f32)
            .collect();
        let top = *ys
            .iter()
            .find(|&&y| material(y) == Some(true))
            .expect("a crown");
        let edge = ys
            .iter()
            .copied()
            .filter(|&y| y > top)
            .find(|&y| material(y) != Some(true))
            .expect("its edge")
            - 1.0;
        assert!((16.0..33.0).contains(&(edge - top)), "crown {top} … {edge}");
        assert!(
            ys.iter()
                .filter(|&&y| y < top)
                .all(|&y| material(y) == Some(false)),
            "gum above"
        );
        // Below the crown at least 5 px without teeth (the lower row sits behind the lower lip).
        assert!((1..=5).all(|k| material(edge + k as f32) != Some(true)));
        let lighting = Lighting::ambient(0.8);
        let lips = [180.0, 90.0, 90.0];
        let colour = |y: f32, t: f32| layer.colour(x, y as u32, t, lips, &lighting);
        let (tooth, tongue) = (colour(0.5 * (top + edge), 0.3), colour(edge + 6.0, 0.7));
        assert!(tooth.iter().all(|&c| c > 150.0), "{tooth:?}");
        assert!(
            tongue[0] > tongue[1] + 20.0 && tongue[0] < 0.6 * tooth[0],
            "{tongue:?}"
        );
        // Where the lip rises above the crown, the gum: pink, darker than the teeth.
        if top >= upper[1] + 3.0 {
            let gum = colour(top - 1.0, 0.05);
            assert!(gum[0] > gum[1] + 30.0 && gum[0] < tooth[0], "{gum:?}");
        }
    }
}
