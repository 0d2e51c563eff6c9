//! Appearance from video frames: samples from rendered passes and decoded frames, the static
//! albedo, the per-frame dynamic texture, and shading a frame's passes back into colour.

use image::RgbImage;

use super::texture::{Accumulator, TextureMap};
use super::{EstimateSettings, Sample, estimate_lighting};
use crate::render::{Lighting, Passes};

/// Lighting and albedo of a clip.
#[derive(Clone, Debug)]
pub struct Appearance {
    /// SH lighting (carrying the mean skin albedo per channel).
    pub lighting: Lighting,
    /// Albedo relative to the lighting's, in texture space.
    pub albedo: TextureMap,
}

/// The colour of the frame at pixel `i` of `passes`.
fn rgb(image: &RgbImage, passes: &Passes, i: usize) -> [f32; 3] {
    let (x, y) = passes.frame_xy(i);
    image.get_pixel(x, y).0.map(|c| f32::from(c) / 255.0)
}

/// Samples of one frame: every `step`-th fully covered face pixel.
pub fn frame_samples(image: &RgbImage, passes: &Passes, step: usize) -> Vec<Sample> {
    (0..passes.coverage.len())
        .step_by(step.max(1))
        .filter(|&i| passes.coverage[i] >= 1.0)
        .map(|i| Sample {
            colour: rgb(image, passes, i),
            normal: passes.normal[i],
            uv: passes.uv[i],
        })
        .collect()
}

/// Lighting and a `size`² albedo from frames and their passes (pixels subsampled by `step`).
pub fn estimate(
    frames: &[(&RgbImage, &Passes)],
    size: usize,
    step: usize,
    settings: &EstimateSettings,
) -> Option<Appearance> {
    let samples: Vec<Sample> = frames
        .iter()
        .flat_map(|(image, passes)| frame_samples(image, passes, step))
        .collect();
    let lighting = estimate_lighting(&samples, settings)?;
    // Every covered pixel of every frame (not only the subsample) builds the albedo: colour over
    // shading, weighted by the shading squared (the least-squares ratio per texel).
    let mut acc = Accumulator::new(size);
    for (image, passes) in frames {
        for i in 0..passes.coverage.len() {
            if passes.coverage[i] < 1.0 {
                continue;
            }
            let s = lighting.shading(passes.normal[i]);
            let c = rgb(image, passes, i);
            let luminance = (s[0] + s[1] + s[2]) / 3.0;
            if luminance <= 1e-3 {
                continue;
            }
            let ratio = std::array::from_fn(|k| c[k] / s[k].max(1e-3));
            acc.add(passes.uv[i], ratio, luminance * luminance);
        }
    }
    Some(Appearance {
        lighting,
        albedo: acc.finish(),
    })
}

/// The dynamic texture of one frame: its own colour over the shading, in texture space; texels
/// the frame does not show come from `fallback` (the static albedo).
pub fn dynamic_texture(
    image: &RgbImage,
    passes: &Passes,
    lighting: &Lighting,
    fallback: &TextureMap,
) -> TextureMap {
    let mut acc = Accumulator::new(fallback.size);
    for i in 0..passes.coverage.len() {
        if passes.coverage[i] < 1.0 {
            continue;
        }
        let s = lighting.shading(passes.normal[i]);
        let c = rgb(image, passes, i);
        let ratio = std::array::from_fn(|k| c[k] / s[k].max(1e-3));
        acc.add(passes.uv[i], ratio, 1.0);
    }
    acc.finish_over(fallback)
}

/// The shaded colour of every pixel of `passes`' rectangle (zero where the mesh is absent).
pub fn shade_passes(passes: &Passes, lighting: &Lighting, texture: &TextureMap) -> Vec<[f32; 3]> {
    (0..passes.coverage.len())
        .map(|i| {
            if passes.coverage[i] <= 0.0 {
                [0.0; 3]
            } else {
                lighting.shade(texture.sample(passes.uv[i]), passes.normal[i])
            }
        })
        .collect()
}

/// The rendered face composited over `background` by coverage.
pub fn composite(
    background: &RgbImage,
    passes: &Passes,
    lighting: &Lighting,
    texture: &TextureMap,
) -> RgbImage {
    let mut out = background.clone();
    composite_into(&mut out, passes, lighting, texture);
    out
}

/// Composites the rendered face over `frame` in place (only the face's rectangle is touched;
/// rows in parallel).
pub fn composite_into(
    out: &mut RgbImage,
    passes: &Passes,
    lighting: &Lighting,
    texture: &TextureMap,
) {
    use rayon::prelude::*;
    let frame_w = out.width() as usize;
    let (x0, y0, w, h) = (
        passes.x0 as usize,
        passes.y0 as usize,
        passes.width as usize,
        passes.height as usize,
    );
    if w == 0 || h == 0 {
        return;
    }
    let buf: &mut [u8] = out.as_mut();
    buf.par_chunks_mut(frame_w * 3)
        .skip(y0)
        .take(h)
        .enumerate()
        .for_each(|(row, line)| {
            for col in 0..w {
                let i = row * w + col;
                let a = passes.coverage[i];
                if a <= 0.0 {
                    continue;
                }
                let colour = lighting.shade(texture.sample(passes.uv[i]), passes.normal[i]);
                let px = &mut line[(x0 + col) * 3..(x0 + col) * 3 + 3];
                for k in 0..3 {
                    let v = a * colour[k].clamp(0.0, 1.0) * 255.0 + (1.0 - a) * f32::from(px[k]);
                    px[k] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        });
}

/// PSNR (dB) between two images over the fully covered face pixels of `passes`.
pub fn face_psnr(a: &RgbImage, b: &RgbImage, passes: &Passes) -> Option<f64> {
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for i in 0..passes.coverage.len() {
        if passes.coverage[i] < 1.0 {
            continue;
        }
        let (p, q) = (rgb(a, passes, i), rgb(b, passes, i));
        for k in 0..3 {
            sum += f64::from(p[k] - q[k]).powi(2);
        }
        n += 3;
    }
    (n > 0).then(|| 10.0 * (1.0 / (sum / n as f64).max(1e-12)).log10())
}
