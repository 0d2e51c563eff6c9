//! 8-bit planar YUV ↔ packed RGB24 conversion (BT.601 / BT.709, limited / full range).
//!
//! Chroma is upsampled by replication and downsampled by box averaging. With that pair a
//! YUV → RGB → YUV round trip returns the original samples up to rounding (±1), so frames that
//! are decoded, inspected and re-encoded do not drift in colour.

/// The YUV ↔ RGB matrix of a stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Matrix {
    /// ITU-R BT.601 (SD video, JPEG).
    Bt601,
    /// ITU-R BT.709 (HD video).
    Bt709,
}

/// Quantisation range of the YUV samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    /// Y in 16..=235, chroma in 16..=240 ("TV", MPEG).
    Limited,
    /// All of 0..=255 ("PC", JPEG).
    Full,
}

/// Chroma subsampling of a planar 8-bit frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chroma {
    /// 4:2:0, chroma halved in both directions.
    Yuv420,
    /// 4:2:2, chroma halved horizontally.
    Yuv422,
    /// 4:4:4, no subsampling.
    Yuv444,
}

impl Chroma {
    /// log2 of the horizontal and vertical subsampling factors.
    pub fn shifts(self) -> (usize, usize) {
        match self {
            Chroma::Yuv420 => (1, 1),
            Chroma::Yuv422 => (1, 0),
            Chroma::Yuv444 => (0, 0),
        }
    }

    /// Size of a chroma plane for a frame of `width` × `height`.
    pub fn plane_size(self, width: usize, height: usize) -> (usize, usize) {
        let (sx, sy) = self.shifts();
        (
            (width + (1 << sx) - 1) >> sx,
            (height + (1 << sy) - 1) >> sy,
        )
    }
}

/// Colour interpretation of a YUV stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ColorSpec {
    /// Conversion matrix.
    pub matrix: Matrix,
    /// Sample range.
    pub range: Range,
}

/// Borrowed planes of an 8-bit planar YUV frame.
pub struct Planes<'a> {
    /// Y, U, V plane data.
    pub data: [&'a [u8]; 3],
    /// Bytes per row of each plane.
    pub stride: [usize; 3],
}

/// Mutably borrowed planes of an 8-bit planar YUV frame.
pub struct PlanesMut<'a> {
    /// Y, U, V plane data.
    pub data: [&'a mut [u8]; 3],
    /// Bytes per row of each plane.
    pub stride: [usize; 3],
}

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// Left edge (inclusive).
    pub x0: usize,
    /// Top edge (inclusive).
    pub y0: usize,
    /// Right edge (exclusive).
    pub x1: usize,
    /// Bottom edge (exclusive).
    pub y1: usize,
}

impl Rect {
    /// The whole `width` × `height` frame.
    pub fn full(width: usize, height: usize) -> Self {
        Rect {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    /// This rectangle clipped to the frame and grown outwards to whole chroma blocks.
    pub fn aligned(self, chroma: Chroma, width: usize, height: usize) -> Self {
        let (sx, sy) = chroma.shifts();
        let (bx, by) = (1usize << sx, 1usize << sy);
        Rect {
            x0: (self.x0.min(width) / bx) * bx,
            y0: (self.y0.min(height) / by) * by,
            x1: self
                .x1
                .min(width)
                .div_ceil(bx)
                .saturating_mul(bx)
                .min(width),
            y1: self
                .y1
                .min(height)
                .div_ceil(by)
                .saturating_mul(by)
                .min(height),
        }
    }

    /// True when the rectangle holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }
}

const FRAC: u32 = 16;
const HALF: i32 = 1 << (FRAC - 1);

/// Fixed-point coefficients of one matrix and range.
#[derive(Clone, Copy, Debug)]
struct Coefficients {
    y_offset: i32,
    // YUV → RGB
    y_gain: i32,
    r_v: i32,
    g_u: i32,
    g_v: i32,
    b_u: i32,
    // RGB → YUV
    y_rgb: [i32; 3],
    u_rgb: [i32; 3],
    v_rgb: [i32; 3],
}

impl Coefficients {
    fn new(spec: ColorSpec) -> Self {
        let (kr, kb) = match spec.matrix {
            Matrix::Bt601 => (0.299, 0.114),
            Matrix::Bt709 => (0.2126, 0.0722),
        };
        let kg = 1.0 - kr - kb;
        let (y_scale, c_scale, y_offset) = match spec.range {
            Range::Limited => (219.0 / 255.0, 224.0 / 255.0, 16),
            Range::Full => (1.0, 1.0, 0),
        };
        let fix = |v: f64| (v * f64::from(1u32 << FRAC)).round() as i32;
        let cr = 2.0 * (1.0 - kr);
        let cb = 2.0 * (1.0 - kb);
        Coefficients {
            y_offset,
            y_gain: fix(1.0 / y_scale),
            r_v: fix(cr / c_scale),
            g_u: fix(cb * kb / kg / c_scale),
            g_v: fix(cr * kr / kg / c_scale),
            b_u: fix(cb / c_scale),
            y_rgb: [fix(kr * y_scale), fix(kg * y_scale), fix(kb * y_scale)],
            u_rgb: [
                fix(-kr / cb * c_scale),
                fix(-kg / cb * c_scale),
                fix(0.5 * c_scale),
            ],
            v_rgb: [
                fix(0.5 * c_scale),
                fix(-kg / cr * c_scale),
                fix(-kb / cr * c_scale),
            ],
        }
    }
}

#[inline(always)]
fn clamp_u8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// Converts a YUV frame into packed RGB24 (`rgb.len() == width * height * 3`).
pub fn yuv_to_rgb(
    src: &Planes<'_>,
    chroma: Chroma,
    spec: ColorSpec,
    width: usize,
    height: usize,
    rgb: &mut [u8],
) {
    assert_eq!(rgb.len(), width * height * 3, "RGB buffer size");
    let k = Coefficients::new(spec);
    let (sx, sy) = chroma.shifts();
    let (cw, _) = chroma.plane_size(width, height);
    for (y, out) in rgb.chunks_exact_mut(width * 3).enumerate() {
        let yrow = &src.data[0][y * src.stride[0]..][..width];
        let cy = y >> sy;
        let urow = &src.data[1][cy * src.stride[1]..][..cw];
        let vrow = &src.data[2][cy * src.stride[2]..][..cw];
        if sx == 1 {
            // Two pixels share one chroma sample: its terms are computed once per pair.
            let pairs = width / 2;
            for ((px, l), (&u, &v)) in out
                .chunks_exact_mut(6)
                .zip(yrow.chunks_exact(2))
                .zip(urow.iter().zip(vrow))
            {
                let terms = k.chroma_terms(u, v);
                k.put_rgb(&mut px[..3], l[0], terms);
                k.put_rgb(&mut px[3..], l[1], terms);
            }
            if !width.is_multiple_of(2) {
                let terms = k.chroma_terms(urow[pairs], vrow[pairs]);
                k.put_rgb(&mut out[pairs * 6..], yrow[width - 1], terms);
            }
        } else {
            for ((px, &l), (&u, &v)) in out.chunks_exact_mut(3).zip(yrow).zip(urow.iter().zip(vrow))
            {
                k.put_rgb(px, l, k.chroma_terms(u, v));
            }
        }
    }
}

impl Coefficients {
    /// The red, green and blue chroma contributions of one (U, V) sample, rounding included.
    #[inline(always)]
    fn chroma_terms(&self, u: u8, v: u8) -> [i32; 3] {
        let u = i32::from(u) - 128;
        let v = i32::from(v) - 128;
        [
            self.r_v * v + HALF,
            HALF - self.g_u * u - self.g_v * v,
            self.b_u * u + HALF,
        ]
    }

    #[inline(always)]
    fn put_rgb(&self, px: &mut [u8], luma: u8, terms: [i32; 3]) {
        let l = (i32::from(luma) - self.y_offset) * self.y_gain;
        px[0] = clamp_u8((l + terms[0]) >> FRAC);
        px[1] = clamp_u8((l + terms[1]) >> FRAC);
        px[2] = clamp_u8((l + terms[2]) >> FRAC);
    }

    #[inline(always)]
    fn luma(&self, p: &[u8]) -> u8 {
        clamp_u8(
            (self.y_rgb[0] * i32::from(p[0])
                + self.y_rgb[1] * i32::from(p[1])
                + self.y_rgb[2] * i32::from(p[2])
                + (self.y_offset << FRAC)
                + HALF)
                >> FRAC,
        )
    }

    /// U and V of the summed RGB of `1 << log2_n` pixels (their average colour), rounded.
    #[inline(always)]
    fn chroma(&self, sum: [i32; 3], log2_n: u32) -> (u8, u8) {
        let dot = |c: &[i32; 3]| c[0] * sum[0] + c[1] * sum[1] + c[2] * sum[2];
        let shift = FRAC + log2_n;
        let round = 1 << (shift - 1);
        (
            clamp_u8(((dot(&self.u_rgb) + round) >> shift) + 128),
            clamp_u8(((dot(&self.v_rgb) + round) >> shift) + 128),
        )
    }
}

#[inline(always)]
fn add_rgb(sum: &mut [i32; 3], p: &[u8]) {
    sum[0] += i32::from(p[0]);
    sum[1] += i32::from(p[1]);
    sum[2] += i32::from(p[2]);
}

/// Converts the pixels of `rect` (grown to whole chroma blocks) from packed RGB24 into the
/// YUV planes of `dst`; samples outside the rectangle are left as they are.
pub fn rgb_to_yuv(
    rgb: &[u8],
    width: usize,
    height: usize,
    rect: Rect,
    chroma: Chroma,
    spec: ColorSpec,
    dst: &mut PlanesMut<'_>,
) {
    assert_eq!(rgb.len(), width * height * 3, "RGB buffer size");
    let rect = rect.aligned(chroma, width, height);
    if rect.is_empty() {
        return;
    }
    let k = Coefficients::new(spec);
    let (sx, sy) = chroma.shifts();
    // Whole blocks only: the aligned rectangle ends on a block edge unless it meets an odd edge.
    let whole =
        (rect.x1 - rect.x0).is_multiple_of(1 << sx) && (rect.y1 - rect.y0).is_multiple_of(1 << sy);
    if !whole {
        return rgb_to_yuv_any(rgb, width, height, rect, chroma, &k, dst);
    }
    let (x0, x1) = (rect.x0, rect.x1);
    let [yp, up, vp] = &mut dst.data;
    let [ys, us, vs] = dst.stride;
    for cy in (rect.y0 >> sy)..(rect.y1 >> sy) {
        let uo = &mut up[cy * us + (x0 >> sx)..][..(x1 - x0) >> sx];
        let vo = &mut vp[cy * vs + (x0 >> sx)..][..(x1 - x0) >> sx];
        let row = |y: usize| &rgb[(y * width + x0) * 3..(y * width + x1) * 3];
        match (sx, sy) {
            (1, 1) => {
                let (r0, r1) = (row(2 * cy), row(2 * cy + 1));
                let (ya, yb) = yp[2 * cy * ys..].split_at_mut(ys);
                let y0 = &mut ya[x0..x1];
                let y1 = &mut yb[x0..x1];
                for (((a, b), (ta, tb)), (u, v)) in r0
                    .chunks_exact(6)
                    .zip(r1.chunks_exact(6))
                    .zip(y0.chunks_exact_mut(2).zip(y1.chunks_exact_mut(2)))
                    .zip(uo.iter_mut().zip(vo.iter_mut()))
                {
                    ta[0] = k.luma(&a[..3]);
                    ta[1] = k.luma(&a[3..]);
                    tb[0] = k.luma(&b[..3]);
                    tb[1] = k.luma(&b[3..]);
                    let mut sum = [0; 3];
                    for p in [&a[..3], &a[3..], &b[..3], &b[3..]] {
                        add_rgb(&mut sum, p);
                    }
                    (*u, *v) = k.chroma(sum, 2);
                }
            }
            (1, 0) => {
                let y0 = &mut yp[cy * ys + x0..][..x1 - x0];
                for ((a, t), (u, v)) in row(cy)
                    .chunks_exact(6)
                    .zip(y0.chunks_exact_mut(2))
                    .zip(uo.iter_mut().zip(vo.iter_mut()))
                {
                    t[0] = k.luma(&a[..3]);
                    t[1] = k.luma(&a[3..]);
                    let mut sum = [0; 3];
                    add_rgb(&mut sum, &a[..3]);
                    add_rgb(&mut sum, &a[3..]);
                    (*u, *v) = k.chroma(sum, 1);
                }
            }
            _ => {
                let y0 = &mut yp[cy * ys + x0..][..x1 - x0];
                for ((p, t), (u, v)) in row(cy)
                    .chunks_exact(3)
                    .zip(y0.iter_mut())
                    .zip(uo.iter_mut().zip(vo.iter_mut()))
                {
                    *t = k.luma(p);
                    let mut sum = [0; 3];
                    add_rgb(&mut sum, p);
                    (*u, *v) = k.chroma(sum, 0);
                }
            }
        }
    }
}

/// The general case of [`rgb_to_yuv`]: partial chroma blocks at odd frame edges.
fn rgb_to_yuv_any(
    rgb: &[u8],
    width: usize,
    height: usize,
    rect: Rect,
    chroma: Chroma,
    k: &Coefficients,
    dst: &mut PlanesMut<'_>,
) {
    for y in rect.y0..rect.y1 {
        let src = &rgb[(y * width + rect.x0) * 3..(y * width + rect.x1) * 3];
        let out = &mut dst.data[0][y * dst.stride[0] + rect.x0..][..rect.x1 - rect.x0];
        for (o, p) in out.iter_mut().zip(src.chunks_exact(3)) {
            *o = k.luma(p);
        }
    }
    let (sx, sy) = chroma.shifts();
    let (cw, ch) = chroma.plane_size(width, height);
    let (cx0, cx1) = (rect.x0 >> sx, rect.x1.div_ceil(1 << sx).min(cw));
    let (cy0, cy1) = (rect.y0 >> sy, rect.y1.div_ceil(1 << sy).min(ch));
    for cy in cy0..cy1 {
        let ys = cy << sy;
        let ye = ((cy + 1) << sy).min(height);
        for cx in cx0..cx1 {
            let xs = cx << sx;
            let xe = ((cx + 1) << sx).min(width);
            let mut sum = [0i32; 3];
            for yy in ys..ye {
                for p in rgb[(yy * width + xs) * 3..(yy * width + xe) * 3].chunks_exact(3) {
                    add_rgb(&mut sum, p);
                }
            }
            let n = ((ye - ys) * (xe - xs)) as i32;
            let uv = |c: &[i32; 3]| -> u8 {
                let acc = c[0] * sum[0] + c[1] * sum[1] + c[2] * sum[2];
                // Divide by n with rounding, in fixed point, then add the 128 offset.
                let scaled = (acc + n * HALF).div_euclid(n);
                clamp_u8((scaled >> FRAC) + 128)
            };
            dst.data[1][cy * dst.stride[1] + cx] = uv(&k.u_rgb);
            dst.data[2][cy * dst.stride[2] + cx] = uv(&k.v_rgb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planes(width: usize, height: usize, chroma: Chroma, seed: u32) -> [Vec<u8>; 3] {
        let (cw, ch) = chroma.plane_size(width, height);
        let mut state = seed;
        let mut next = |lo: u32, hi: u32| {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (lo + (state >> 8) % (hi - lo + 1)) as u8
        };
        // Limited-range samples well inside the RGB gamut, so no clipping happens.
        let y = (0..width * height).map(|_| next(60, 190)).collect();
        let u = (0..cw * ch).map(|_| next(110, 146)).collect();
        let v = (0..cw * ch).map(|_| next(110, 146)).collect();
        [y, u, v]
    }

    fn round_trip(chroma: Chroma, spec: ColorSpec, width: usize, height: usize) -> i32 {
        let src = planes(width, height, chroma, 7);
        let (cw, _) = chroma.plane_size(width, height);
        let strides = [width, cw, cw];
        let mut rgb = vec![0u8; width * height * 3];
        yuv_to_rgb(
            &Planes {
                data: [&src[0], &src[1], &src[2]],
                stride: strides,
            },
            chroma,
            spec,
            width,
            height,
            &mut rgb,
        );
        let mut back = [
            vec![0u8; src[0].len()],
            vec![0u8; src[1].len()],
            vec![0u8; src[2].len()],
        ];
        let [b0, b1, b2] = &mut back;
        rgb_to_yuv(
            &rgb,
            width,
            height,
            Rect::full(width, height),
            chroma,
            spec,
            &mut PlanesMut {
                data: [b0, b1, b2],
                stride: strides,
            },
        );
        src.iter()
            .zip(back.iter())
            .flat_map(|(a, b)| {
                a.iter()
                    .zip(b)
                    .map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs())
            })
            .max()
            .unwrap()
    }

    #[test]
    fn round_trip_is_within_rounding() {
        for chroma in [Chroma::Yuv420, Chroma::Yuv422, Chroma::Yuv444] {
            for matrix in [Matrix::Bt601, Matrix::Bt709] {
                for range in [Range::Limited, Range::Full] {
                    let spec = ColorSpec { matrix, range };
                    let err = round_trip(chroma, spec, 34, 18);
                    assert!(err <= 1, "{chroma:?} {spec:?}: max error {err}");
                    let odd = round_trip(chroma, spec, 33, 17);
                    assert!(odd <= 1, "{chroma:?} {spec:?} odd size: max error {odd}");
                }
            }
        }
    }

    #[test]
    fn fast_paths_match_the_general_conversion() {
        let (w, h) = (24, 10);
        let mut state = 99u32;
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|_| {
                state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (state >> 16) as u8
            })
            .collect();
        for chroma in [Chroma::Yuv420, Chroma::Yuv422, Chroma::Yuv444] {
            let spec = ColorSpec {
                matrix: Matrix::Bt709,
                range: Range::Limited,
            };
            let (cw, ch) = chroma.plane_size(w, h);
            let run = |fast: bool| {
                let (mut y, mut u, mut v) =
                    (vec![0u8; w * h], vec![0u8; cw * ch], vec![0u8; cw * ch]);
                let mut planes = PlanesMut {
                    data: [&mut y, &mut u, &mut v],
                    stride: [w, cw, cw],
                };
                let rect = Rect::full(w, h);
                if fast {
                    rgb_to_yuv(&rgb, w, h, rect, chroma, spec, &mut planes);
                } else {
                    rgb_to_yuv_any(
                        &rgb,
                        w,
                        h,
                        rect,
                        chroma,
                        &Coefficients::new(spec),
                        &mut planes,
                    );
                }
                (y, u, v)
            };
            assert_eq!(run(true), run(false), "{chroma:?}");
        }
    }

    #[test]
    fn known_colours_bt601_limited() {
        let spec = ColorSpec {
            matrix: Matrix::Bt601,
            range: Range::Limited,
        };
        // Reference values of the BT.601 limited-range definition.
        let cases = [
            ([16u8, 128, 128], [0u8, 0, 0]),
            ([235, 128, 128], [255, 255, 255]),
            ([81, 90, 240], [255, 0, 0]),
            ([145, 54, 34], [0, 255, 0]),
            ([41, 240, 110], [0, 0, 255]),
        ];
        for (yuv, want) in cases {
            let mut rgb = [0u8; 3];
            yuv_to_rgb(
                &Planes {
                    data: [&yuv[0..1], &yuv[1..2], &yuv[2..3]],
                    stride: [1, 1, 1],
                },
                Chroma::Yuv444,
                spec,
                1,
                1,
                &mut rgb,
            );
            for c in 0..3 {
                assert!(
                    (i32::from(rgb[c]) - i32::from(want[c])).abs() <= 1,
                    "{yuv:?} -> {rgb:?}, want {want:?}"
                );
            }
        }
    }

    #[test]
    fn rect_leaves_outside_untouched() {
        let (w, h) = (16, 8);
        let rgb = vec![200u8; w * h * 3];
        let mut y = vec![7u8; w * h];
        let mut u = vec![7u8; (w / 2) * (h / 2)];
        let mut v = vec![7u8; (w / 2) * (h / 2)];
        let spec = ColorSpec {
            matrix: Matrix::Bt709,
            range: Range::Limited,
        };
        let rect = Rect {
            x0: 3,
            y0: 3,
            x1: 7,
            y1: 5,
        };
        rgb_to_yuv(
            &rgb,
            w,
            h,
            rect,
            Chroma::Yuv420,
            spec,
            &mut PlanesMut {
                data: [&mut y, &mut u, &mut v],
                stride: [w, w / 2, w / 2],
            },
        );
        let aligned = rect.aligned(Chroma::Yuv420, w, h);
        assert_eq!(
            (aligned.x0, aligned.y0, aligned.x1, aligned.y1),
            (2, 2, 8, 6)
        );
        for row in 0..h {
            for col in 0..w {
                let inside = (2..8).contains(&col) && (2..6).contains(&row);
                assert_eq!(y[row * w + col] != 7, inside, "luma at {col},{row}");
            }
        }
    }
}
