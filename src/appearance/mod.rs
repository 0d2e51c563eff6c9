//! Lighting and albedo from video frames by analysis-by-synthesis (paper §3, Eq. 2): the face is
//! Lambertian with albedo ρ(u, v) lit by second-order spherical harmonics.
//!
//! Samples are face pixels (fully covered by the rendered mesh) with their colour, texture
//! coordinate and camera-frame normal. Skin albedo varies little compared to shading, so the
//! lighting is solved first with one albedo per channel (a linear least-squares problem in the
//! nine coefficients per channel), with the worst-fitting samples — hair, brows, lips, occluders,
//! specular spots — trimmed and the fit repeated; then each texel's albedo is the least-squares
//! ratio of its samples' colours to their shading. Lighting carries the channel's mean albedo
//! (the product is all a camera sees); albedo is stored relative to it.

pub mod clip;
pub mod frames;
pub mod texture;

use nalgebra::{SMatrix, SVector};

use crate::render::shading::{Lighting, sh_basis};

/// One face pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// The video's RGB (as decoded, gamma-encoded) scaled to 0 … 1; the lighting model is
    /// fitted in that space, which is what re-rendering has to reproduce.
    pub colour: [f32; 3],
    /// Unit normal, camera frame.
    pub normal: [f32; 3],
    /// Texture coordinate.
    pub uv: [f32; 2],
}

/// Estimation settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateSettings {
    /// Rounds of "fit, trim the worst residuals, fit again".
    pub trim_rounds: usize,
    /// Fraction of the samples kept after each trim.
    pub keep: f32,
    /// Rounds alternating per-texel albedo and lighting after the constant-albedo start.
    pub alternations: usize,
    /// Texels per side of the coarse albedo used while estimating the lighting.
    pub coarse_texels: usize,
}

impl Default for EstimateSettings {
    fn default() -> Self {
        EstimateSettings {
            trim_rounds: 3,
            keep: 0.8,
            alternations: 10,
            coarse_texels: 32,
        }
    }
}

/// Lighting of channel `c` by least squares, each sample's albedo given by `albedo`.
fn solve_channel(samples: &[&Sample], c: usize, albedo: &dyn Fn(&Sample) -> f32) -> [f32; 9] {
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    let mut b = SVector::<f64, 9>::zeros();
    for s in samples {
        let y = SVector::<f64, 9>::from(sh_basis(s.normal).map(f64::from)) * f64::from(albedo(s));
        a += y * y.transpose();
        b += y * f64::from(s.colour[c]);
    }
    for k in 0..9 {
        a[(k, k)] += 1e-6;
    }
    a.cholesky()
        .map(|ch| ch.solve(&b))
        .map(|x| std::array::from_fn(|k| x[k] as f32))
        .unwrap_or([0.0; 9])
}

/// The lighting (with each channel's mean albedo folded in) that best explains the samples,
/// robust to outliers by trimming.
pub fn estimate_lighting(samples: &[Sample], settings: &EstimateSettings) -> Option<Lighting> {
    if samples.len() < 9 {
        return None;
    }
    let mut kept: Vec<&Sample> = samples.iter().collect();
    let mut lighting = Lighting::ambient(0.5);
    for round in 0..=settings.trim_rounds {
        lighting = Lighting {
            coefficients: std::array::from_fn(|c| solve_channel(&kept, c, &|_| 1.0)),
        };
        if round == settings.trim_rounds {
            break;
        }
        let mut scored: Vec<(f32, &Sample)> = kept
            .iter()
            .map(|s| {
                let p = lighting.shading(s.normal);
                let e = (0..3).map(|c| (p[c] - s.colour[c]).abs()).sum::<f32>();
                (e, *s)
            })
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = ((scored.len() as f32 * settings.keep) as usize).max(9);
        kept = scored.into_iter().take(n).map(|(_, s)| s).collect();
    }
    // Albedo varies a little with position and that variation can mimic light; where a texel is
    // seen under several normals (head motion), alternating a coarse per-texel albedo with the
    // lighting separates the two.
    let side = settings.coarse_texels.max(1);
    let texel = |s: &Sample| {
        let tx = ((s.uv[0].clamp(0.0, 0.999_999)) * side as f32) as usize;
        let ty = ((s.uv[1].clamp(0.0, 0.999_999)) * side as f32) as usize;
        ty * side + tx
    };
    for _ in 0..settings.alternations {
        let mut num = vec![[0.0f64; 3]; side * side];
        let mut den = vec![[0.0f64; 3]; side * side];
        for s in &kept {
            let sh = lighting.shading(s.normal);
            let t = texel(s);
            for c in 0..3 {
                num[t][c] += f64::from(s.colour[c] * sh[c]);
                den[t][c] += f64::from(sh[c] * sh[c]);
            }
        }
        let mut rho: Vec<[f32; 3]> = num
            .iter()
            .zip(&den)
            .map(|(n, d)| {
                std::array::from_fn(|c| {
                    if d[c] > 0.0 {
                        (n[c] / d[c]) as f32
                    } else {
                        1.0
                    }
                })
            })
            .collect();
        // Keep the mean albedo of the samples at 1, so the lighting carries the skin's colour.
        for c in 0..3 {
            let mean = kept
                .iter()
                .map(|s| f64::from(rho[texel(s)][c]))
                .sum::<f64>()
                / kept.len() as f64;
            for r in &mut rho {
                r[c] /= mean.max(1e-9) as f32;
            }
        }
        lighting = Lighting {
            coefficients: std::array::from_fn(|c| solve_channel(&kept, c, &|s| rho[texel(s)][c])),
        };
    }
    Some(lighting)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::face::Template;
    use crate::fit::{Camera, Pose};
    use crate::render::render_face;

    /// A skin-like albedo with darker brows and lips (which the trimming must ignore).
    fn albedo(uv: [f32; 2]) -> [f32; 3] {
        let [u, v] = uv;
        let base = [0.78, 0.56, 0.45];
        let variation = 1.0 + 0.03 * (9.0 * u).sin() * (7.0 * v).cos();
        let dark = ((v - 0.3).abs() < 0.02 && (u - 0.5).abs() > 0.08)
            || ((v - 0.78).abs() < 0.025 && (u - 0.5).abs() < 0.1);
        let f = if dark { 0.35 } else { variation };
        base.map(|b| b * f)
    }

    #[test]
    fn sh_lighting_of_a_synthetic_render_is_recovered_within_two_percent() {
        let template = Template::bundled();
        let camera = Camera::centred(900.0, 480, 480);
        let truth = Lighting {
            coefficients: [
                [1.9, 0.35, 0.55, 0.3, 0.05, -0.08, -0.12, 0.1, 0.04],
                [1.8, 0.3, 0.5, 0.28, 0.04, -0.06, -0.1, 0.08, 0.03],
                [1.7, 0.28, 0.45, 0.25, 0.03, -0.05, -0.09, 0.07, 0.02],
            ],
        };
        // Three head poses give the same texel several normals.
        let mut samples = Vec::new();
        for yaw in [-20.0, 0.0, 25.0] {
            let pose = Pose {
                rotation_deg: [yaw, 5.0, 0.0],
                translation_cm: [0.0, 0.0, -45.0],
            };
            let p = render_face(
                &template,
                &template.mesh.positions,
                &pose,
                &camera,
                480,
                480,
            );
            for i in (0..p.coverage.len()).step_by(3) {
                if p.coverage[i] < 1.0 {
                    continue;
                }
                let colour = truth.shade(albedo(p.uv[i]), p.normal[i]);
                samples.push(Sample {
                    colour,
                    normal: p.normal[i],
                    uv: p.uv[i],
                });
            }
        }
        assert!(samples.len() > 10_000, "{}", samples.len());
        let est = estimate_lighting(&samples, &EstimateSettings::default()).unwrap();
        // The estimate carries the mean skin albedo of each channel.
        let skin = [0.78f32, 0.56, 0.45];
        let mut worst = 0.0f32;
        for (c, (truth_c, est_c)) in truth.coefficients.iter().zip(&est.coefficients).enumerate() {
            let norm = truth_c.iter().map(|x| x * x).sum::<f32>().sqrt();
            for (k, (&want, &raw)) in truth_c.iter().zip(est_c).enumerate() {
                let got = raw / skin[c];
                worst = worst.max((got - want).abs() / norm);
                assert!(
                    (got - want).abs() <= 0.02 * norm,
                    "channel {c} coefficient {k}: {got} vs {want}"
                );
            }
        }
        eprintln!(
            "largest SH coefficient error: {:.2} % of the channel's norm",
            worst * 100.0
        );
    }
}
