//! Texture-space colour maps (albedo, dynamic texture): splatting samples into texels, filling
//! empty texels by diffusion from their neighbours, and bilinear lookup.

/// An RGB map over texture space [0, 1]², row 0 at v = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureMap {
    /// Texels per side.
    pub size: usize,
    /// Row-major RGB texels.
    pub texels: Vec<[f32; 3]>,
}

/// Accumulates weighted samples per texel.
#[derive(Clone, Debug)]
pub struct Accumulator {
    size: usize,
    num: Vec<[f64; 3]>,
    den: Vec<f64>,
}

impl Accumulator {
    /// An empty accumulator of `size`² texels.
    pub fn new(size: usize) -> Self {
        let size = size.max(1);
        Accumulator {
            size,
            num: vec![[0.0; 3]; size * size],
            den: vec![0.0; size * size],
        }
    }

    fn texel(&self, uv: [f32; 2]) -> usize {
        let s = self.size as f32;
        let x = ((uv[0].clamp(0.0, 1.0) * s) as usize).min(self.size - 1);
        let y = ((uv[1].clamp(0.0, 1.0) * s) as usize).min(self.size - 1);
        y * self.size + x
    }

    /// Adds `value · weight` to the texel at `uv`.
    pub fn add(&mut self, uv: [f32; 2], value: [f32; 3], weight: f32) {
        let t = self.texel(uv);
        for (acc, v) in self.num[t].iter_mut().zip(value) {
            *acc += f64::from(v * weight);
        }
        self.den[t] += f64::from(weight);
    }

    /// Texels that received samples.
    pub fn filled(&self) -> usize {
        self.den.iter().filter(|&&d| d > 0.0).count()
    }

    /// The weighted means; texels without samples take `fallback`'s texel.
    pub fn finish_over(&self, fallback: &TextureMap) -> TextureMap {
        let texels = (0..self.size * self.size)
            .map(|i| {
                if self.den[i] > 0.0 {
                    self.num[i].map(|v| (v / self.den[i]) as f32)
                } else {
                    let (x, y) = (i % self.size, i / self.size);
                    let s = self.size as f32;
                    fallback.sample([(x as f32 + 0.5) / s, (y as f32 + 0.5) / s])
                }
            })
            .collect();
        TextureMap {
            size: self.size,
            texels,
        }
    }

    /// The weighted means; texels without samples are filled by diffusion.
    pub fn finish(&self) -> TextureMap {
        let known: Vec<Option<[f32; 3]>> = self
            .num
            .iter()
            .zip(&self.den)
            .map(|(n, &d)| (d > 0.0).then(|| n.map(|v| (v / d) as f32)))
            .collect();
        TextureMap {
            size: self.size,
            texels: fill_holes(&known, self.size),
        }
    }
}

/// Fills missing texels from the known ones: coarse-to-fine, each missing texel takes the mean
/// of the next coarser level, then relaxes toward its neighbours' mean (membrane diffusion).
pub fn fill_holes(known: &[Option<[f32; 3]>], size: usize) -> Vec<[f32; 3]> {
    if known.iter().all(Option::is_none) {
        return vec![[0.5; 3]; size * size];
    }
    let coarse = if size > 4 {
        let half = size.div_ceil(2);
        let mut down = vec![None; half * half];
        for y in 0..half {
            for x in 0..half {
                let mut sum = [0.0f32; 3];
                let mut n = 0.0;
                for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (yy, xx) = (2 * y + dy, 2 * x + dx);
                    if let Some(v) = (yy < size && xx < size)
                        .then(|| known[yy * size + xx])
                        .flatten()
                    {
                        for (acc, c) in sum.iter_mut().zip(v) {
                            *acc += c;
                        }
                        n += 1.0;
                    }
                }
                if n > 0.0 {
                    down[y * half + x] = Some(sum.map(|s| s / n));
                }
            }
        }
        Some((fill_holes(&down, half), half))
    } else {
        None
    };
    let mut out: Vec<[f32; 3]> = (0..size * size)
        .map(|i| {
            known[i].unwrap_or_else(|| match &coarse {
                Some((c, half)) => c[((i / size) / 2) * half + (i % size) / 2],
                None => [0.5; 3],
            })
        })
        .collect();
    for _ in 0..4 {
        let prev = out.clone();
        for (i, o) in out.iter_mut().enumerate() {
            if known[i].is_some() {
                continue;
            }
            let (x, y) = (i % size, i / size);
            let mut sum = [0.0f32; 3];
            let mut n = 0.0;
            for (nx, ny) in [
                (x.wrapping_sub(1), y),
                (x + 1, y),
                (x, y.wrapping_sub(1)),
                (x, y + 1),
            ] {
                if nx < size && ny < size {
                    for c in 0..3 {
                        sum[c] += prev[ny * size + nx][c];
                    }
                    n += 1.0;
                }
            }
            *o = sum.map(|s| s / n);
        }
    }
    out
}

impl TextureMap {
    /// Bilinear lookup at `uv` (texel centres at (i + 0.5) / size).
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 3] {
        let s = self.size as f32;
        let fx = (uv[0].clamp(0.0, 1.0) * s - 0.5).clamp(0.0, s - 1.0);
        let fy = (uv[1].clamp(0.0, 1.0) * s - 0.5).clamp(0.0, s - 1.0);
        let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.size - 1), (y0 + 1).min(self.size - 1));
        let (ax, ay) = (fx - x0 as f32, fy - y0 as f32);
        let t = |x: usize, y: usize| self.texels[y * self.size + x];
        let (a, b, c, d) = (t(x0, y0), t(x1, y0), t(x0, y1), t(x1, y1));
        std::array::from_fn(|k| {
            (a[k] * (1.0 - ax) + b[k] * ax) * (1.0 - ay) + (c[k] * (1.0 - ax) + d[k] * ax) * ay
        })
    }

    /// The map as an 8-bit RGB image (values clamped to 0 … 1).
    pub fn to_image(&self) -> image::RgbImage {
        let n = self.size as u32;
        image::RgbImage::from_fn(n, n, |x, y| {
            let v = self.texels[y as usize * self.size + x as usize];
            image::Rgb(v.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holes_are_filled_smoothly_from_their_surroundings() {
        let size = 64;
        let mut acc = Accumulator::new(size);
        // A left half at 0.2 and a right half at 0.8, with a hole in the middle band.
        for y in 0..size {
            for x in 0..size {
                if (24..40).contains(&x) {
                    continue;
                }
                let v = if x < 32 { 0.2 } else { 0.8 };
                let uv = [
                    (x as f32 + 0.5) / size as f32,
                    (y as f32 + 0.5) / size as f32,
                ];
                acc.add(uv, [v; 3], 1.0);
            }
        }
        assert_eq!(acc.filled(), size * (size - 16));
        let map = acc.finish();
        let at = |x: usize| map.texels[32 * size + x][0];
        assert!((at(10) - 0.2).abs() < 1e-6 && (at(50) - 0.8).abs() < 1e-6);
        // Inside the hole the values lie between the two sides and rise from left to right.
        let hole: Vec<f32> = (24..40).map(at).collect();
        assert!(hole.iter().all(|&v| (0.2..=0.8).contains(&v)), "{hole:?}");
        assert!(hole.first().unwrap() < hole.last().unwrap());
        // Bilinear lookup between texel centres.
        let mid = map.sample([10.0 / size as f32, 0.5]);
        assert!((mid[0] - 0.2).abs() < 1e-6);
    }
}
