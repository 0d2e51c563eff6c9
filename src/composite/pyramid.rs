//! Laplacian-pyramid blending (Burt & Adelson 1983): each layer is split into band-pass levels,
//! the levels are mixed with the matching level of the mask's Gaussian pyramid and the result is
//! collapsed again, so a seam is feathered over a width that fits each frequency band.

/// A float RGB image (0 … 255), row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `channels` values per pixel, row-major.
    pub data: Vec<f32>,
    /// Values per pixel (3 for colour, 1 for a mask).
    pub channels: usize,
}

impl Plane {
    /// A zero plane.
    pub fn new(width: usize, height: usize, channels: usize) -> Self {
        Plane {
            width,
            height,
            data: vec![0.0; width * height * channels],
            channels,
        }
    }
}

/// Binomial weights of the 5-tap filter.
const TAPS: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// Reflects an index into 0 … n − 1 (edge pixel not repeated).
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n == 1 {
        return 0;
    }
    let mut i = i;
    if i < 0 {
        i = -i;
    }
    if i >= n {
        i = 2 * (n - 1) - i;
    }
    i.clamp(0, n - 1) as usize
}

/// The source indices (reflected at the edges) of the five taps around `2 i` for each of the
/// `n_out` kept samples of an axis `n` long.
fn reduce_taps(n_out: usize, n: usize) -> Vec<[usize; 5]> {
    (0..n_out)
        .map(|i| std::array::from_fn(|k| reflect(2 * i as isize + k as isize - 2, n)))
        .collect()
}

/// Blurs with the separable binomial filter and keeps every other pixel.
fn reduce(p: &Plane) -> Plane {
    let (w, h, ch) = (p.width, p.height, p.channels);
    let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
    // Horizontal pass at the kept columns, then vertical at the kept rows.
    let mut mid = Plane::new(nw, h, ch);
    let columns = reduce_taps(nw, w);
    for y in 0..h {
        let row = &p.data[y * w * ch..(y + 1) * w * ch];
        let out = &mut mid.data[y * nw * ch..(y + 1) * nw * ch];
        for (x, taps) in columns.iter().enumerate() {
            for c in 0..ch {
                let mut s = 0.0;
                for (t, &j) in TAPS.iter().zip(taps) {
                    s += t * row[j * ch + c];
                }
                out[x * ch + c] = s;
            }
        }
    }
    let mut out = Plane::new(nw, nh, ch);
    let stride = nw * ch;
    for (y, taps) in reduce_taps(nh, h).iter().enumerate() {
        let rows = taps.map(|j| &mid.data[j * stride..(j + 1) * stride]);
        for (i, o) in out.data[y * stride..(y + 1) * stride]
            .iter_mut()
            .enumerate()
        {
            let mut s = 0.0;
            for (t, r) in TAPS.iter().zip(&rows) {
                s += t * r[i];
            }
            *o = s;
        }
    }
    out
}

/// How output index `i` of a doubled axis reads the `n` inputs: even `i` → taps (1, 6, 1) / 8
/// around `i / 2`, odd `i` → (4, 4) / 8 between `(i − 1) / 2` and `(i + 1) / 2` (indices
/// reflected at the edges).
#[derive(Clone, Copy)]
enum Interpolate {
    Centre([usize; 3]),
    Between([usize; 2]),
}

fn expand_taps(n_out: usize, n: usize) -> Vec<Interpolate> {
    (0..n_out)
        .map(|i| {
            let half = (i / 2) as isize;
            if i % 2 == 0 {
                Interpolate::Centre([half - 1, half, half + 1].map(|j| reflect(j, n)))
            } else {
                Interpolate::Between([half, half + 1].map(|j| reflect(j, n)))
            }
        })
        .collect()
}

/// Doubles a plane to `width` × `height` (zero insertion and the binomial filter × 4, done as
/// the equivalent two-tap / three-tap interpolation per parity).
fn expand(p: &Plane, width: usize, height: usize) -> Plane {
    let ch = p.channels;
    let mut mid = Plane::new(width, p.height, ch);
    let columns = expand_taps(width, p.width);
    for y in 0..p.height {
        let row = &p.data[y * p.width * ch..(y + 1) * p.width * ch];
        let out = &mut mid.data[y * width * ch..(y + 1) * width * ch];
        for (x, taps) in columns.iter().enumerate() {
            for c in 0..ch {
                out[x * ch + c] = match *taps {
                    Interpolate::Centre([a, b, d]) => {
                        (row[a * ch + c] + 6.0 * row[b * ch + c] + row[d * ch + c]) / 8.0
                    }
                    Interpolate::Between([a, b]) => (row[a * ch + c] + row[b * ch + c]) / 2.0,
                };
            }
        }
    }
    let mut out = Plane::new(width, height, ch);
    let stride = width * ch;
    let row = |j: usize| &mid.data[j * stride..(j + 1) * stride];
    for (y, taps) in expand_taps(height, p.height).iter().enumerate() {
        let o = &mut out.data[y * stride..(y + 1) * stride];
        match *taps {
            Interpolate::Centre([a, b, d]) => {
                let (ra, rb, rd) = (row(a), row(b), row(d));
                for i in 0..stride {
                    o[i] = (ra[i] + 6.0 * rb[i] + rd[i]) / 8.0;
                }
            }
            Interpolate::Between([a, b]) => {
                let (ra, rb) = (row(a), row(b));
                for i in 0..stride {
                    o[i] = (ra[i] + rb[i]) / 2.0;
                }
            }
        }
    }
    out
}

/// The Gaussian pyramid: `levels` planes, each half the size of the one before.
pub fn gaussian(p: &Plane, levels: usize) -> Vec<Plane> {
    let mut out = vec![p.clone()];
    while out.len() < levels.max(1) {
        let last = out.last().expect("non-empty");
        if last.width < 2 && last.height < 2 {
            break;
        }
        out.push(reduce(last));
    }
    out
}

/// Blends `front` over `back` by `mask` (one channel, 0 … 1) with Laplacian pyramids of
/// `levels` levels.
pub fn blend(front: &Plane, back: &Plane, mask: &Plane, levels: usize) -> Plane {
    let ga = gaussian(front, levels);
    let gb = gaussian(back, levels);
    let gm = gaussian(mask, levels);
    let n = ga.len();
    // Mixed top level, then each band added back while expanding.
    let mix = |a: &Plane, b: &Plane, m: &Plane| {
        let mut out = Plane::new(a.width, a.height, a.channels);
        for i in 0..a.width * a.height {
            let w = m.data[i];
            for c in 0..a.channels {
                let k = i * a.channels + c;
                out.data[k] = w * a.data[k] + (1.0 - w) * b.data[k];
            }
        }
        out
    };
    let mut out = mix(&ga[n - 1], &gb[n - 1], &gm[n - 1]);
    for l in (0..n - 1).rev() {
        let (w, h) = (ga[l].width, ga[l].height);
        let mut next = expand(&out, w, h);
        let (ua, ub) = (expand(&ga[l + 1], w, h), expand(&gb[l + 1], w, h));
        for i in 0..w * h {
            let wm = gm[l].data[i];
            for c in 0..next.channels {
                let k = i * next.channels + c;
                let band_a = ga[l].data[k] - ua.data[k];
                let band_b = gb[l].data[k] - ub.data[k];
                next.data[k] += wm * band_a + (1.0 - wm) * band_b;
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(w: usize, h: usize) -> Plane {
        let mut p = Plane::new(w, h, 3);
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    p.data[(y * w + x) * 3 + c] = (x * 7 + y * 3 + c * 11) as f32 % 255.0;
                }
            }
        }
        p
    }

    #[test]
    fn a_zero_mask_gives_back_the_background_and_a_full_one_the_front() {
        let (a, b) = (ramp(37, 29), Plane::new(37, 29, 3));
        let zero = Plane::new(37, 29, 1);
        let mut one = Plane::new(37, 29, 1);
        one.data.iter_mut().for_each(|v| *v = 1.0);
        let back = blend(&a, &b, &zero, 4);
        assert!(back.data.iter().all(|v| v.abs() < 1e-3));
        let front = blend(&a, &b, &one, 4);
        for (x, y) in front.data.iter().zip(&a.data) {
            assert!((x - y).abs() < 1e-3, "{x} vs {y}");
        }
    }

    #[test]
    fn a_hard_mask_edge_becomes_a_smooth_transition() {
        // Wide enough that the coarsest level (1/8 of the size at 4 levels) still resolves the
        // two halves; on a picture only a few coarse pixels wide the lowest band would spread
        // the mask over the whole width.
        let (w, h) = (256, 32);
        let mut white = Plane::new(w, h, 3);
        white.data.iter_mut().for_each(|v| *v = 255.0);
        let black = Plane::new(w, h, 3);
        let mut mask = Plane::new(w, h, 1);
        for y in 0..h {
            for x in w / 2..w {
                mask.data[y * w + x] = 1.0;
            }
        }
        let out = blend(&white, &black, &mask, 4);
        let row: Vec<f32> = (0..w).map(|x| out.data[(h / 2 * w + x) * 3]).collect();
        // Monotone rise from black to white around the edge, no step larger than a quarter.
        assert!(row[0] < 5.0 && row[w - 1] > 250.0, "{row:?}");
        for x in 1..w {
            assert!(row[x] >= row[x - 1] - 1.0, "{row:?}");
            assert!(row[x] - row[x - 1] < 64.0, "step at {x}: {row:?}");
        }
    }
}
