//! Rotated-rectangle crops into network input tensors, reproducing MediaPipe's
//! ImageToTensorCalculator on its OpenCV path: corner-to-corner mapping, `warpPerspective`
//! bilinear sampling with 1/32-pixel fixed-point coordinates and 15-bit weights on the 8-bit image,
//! then scaling of the rounded 8-bit values.

use image::RgbImage;

use super::Roi;

/// What a sample outside the image reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Border {
    /// Black (the detector's letterbox).
    Zero,
    /// The nearest edge pixel (the mesh crops).
    Replicate,
}

const INTER_BITS: i32 = 5;
const INTER_TAB: i32 = 1 << INTER_BITS;
const COEF_BITS: i32 = 15;

/// OpenCV's bilinear weight table: for each 1/32 sub-pixel position (fy, fx), four 15-bit weights
/// summing exactly to 2^15.
fn weight_table() -> &'static [[i32; 4]; 1024] {
    static TABLE: std::sync::OnceLock<[[i32; 4]; 1024]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [[0i32; 4]; 1024];
        let scale = f64::from(1 << COEF_BITS);
        for fy in 0..INTER_TAB {
            for fx in 0..INTER_TAB {
                let (y, x) = (f64::from(fy) / 32.0, f64::from(fx) / 32.0);
                let vy = [1.0 - y, y];
                let vx = [1.0 - x, x];
                let mut w = [0i32; 4];
                for i in 0..2 {
                    for j in 0..2 {
                        w[i * 2 + j] = (vy[i] * vx[j] * scale).round() as i32;
                    }
                }
                let sum: i32 = w.iter().sum();
                let diff = sum - (1 << COEF_BITS);
                if diff != 0 {
                    let (imax, imin) = (0..4).fold((0, 0), |(mx, mn), k| {
                        (
                            if w[k] > w[mx] { k } else { mx },
                            if w[k] < w[mn] { k } else { mn },
                        )
                    });
                    if diff < 0 {
                        w[imax] -= diff;
                    } else {
                        w[imin] -= diff;
                    }
                }
                t[(fy * INTER_TAB + fx) as usize] = w;
            }
        }
        t
    })
}

/// Crops `roi` out of `image` into an `out_w × out_h` RGB tensor (NHWC, f32), with the 8-bit
/// samples mapped linearly from 0..=255 onto `lo..=hi`.
pub fn roi_to_tensor(
    image: &RgbImage,
    roi: &Roi,
    out_w: usize,
    out_h: usize,
    border: Border,
    (lo, hi): (f32, f32),
) -> Vec<f32> {
    let (iw, ih) = (image.width() as i32, image.height() as i32);
    let src = image.as_raw();
    let (sin, cos) = (roi.rotation as f64).sin_cos();
    let (cx, cy) = (roi.cx as f64, roi.cy as f64);
    let (w, h) = (roi.width as f64, roi.height as f64);
    // Destination (u, v) → source: c + R(θ)·((u/W − ½)·w, (v/H − ½)·h), an affine map.
    let (a, b) = (cos * w / out_w as f64, -sin * h / out_h as f64);
    let (c, d) = (sin * w / out_w as f64, cos * h / out_h as f64);
    let tx = cx - 0.5 * (cos * w - sin * h);
    let ty = cy - 0.5 * (sin * w + cos * h);
    let table = weight_table();
    let scale = (hi - lo) / 255.0;
    let mut out = vec![0f32; out_w * out_h * 3];
    let fetch = |x: i32, y: i32, ch: usize| -> i32 {
        match border {
            Border::Replicate => {
                let (x, y) = (x.clamp(0, iw - 1), y.clamp(0, ih - 1));
                i32::from(src[((y * iw + x) * 3) as usize + ch])
            }
            Border::Zero => {
                if x < 0 || y < 0 || x >= iw || y >= ih {
                    0
                } else {
                    i32::from(src[((y * iw + x) * 3) as usize + ch])
                }
            }
        }
    };
    for v in 0..out_h {
        for u in 0..out_w {
            let (uf, vf) = (u as f64, v as f64);
            let sx = a * uf + b * vf + tx;
            let sy = c * uf + d * vf + ty;
            // OpenCV: coordinates rounded to 1/32 pixel, integer part and table index.
            let xi = (sx * f64::from(INTER_TAB)).round() as i64;
            let yi = (sy * f64::from(INTER_TAB)).round() as i64;
            let (x0, y0) = ((xi >> INTER_BITS) as i32, (yi >> INTER_BITS) as i32);
            let k = (((yi & 31) << INTER_BITS) | (xi & 31)) as usize;
            let wts = &table[k];
            let dst = &mut out[(v * out_w + u) * 3..][..3];
            let inside = x0 >= 0 && y0 >= 0 && x0 + 1 < iw && y0 + 1 < ih;
            // A sample wholly outside a zero-border image is the border value.
            let outside = x0 < -1 || y0 < -1 || x0 >= iw || y0 >= ih;
            for (ch, o) in dst.iter_mut().enumerate() {
                let value = if inside {
                    let p = |x: i32, y: i32| i32::from(src[((y * iw + x) * 3) as usize + ch]);
                    p(x0, y0) * wts[0]
                        + p(x0 + 1, y0) * wts[1]
                        + p(x0, y0 + 1) * wts[2]
                        + p(x0 + 1, y0 + 1) * wts[3]
                } else if outside && border == Border::Zero {
                    0
                } else {
                    fetch(x0, y0, ch) * wts[0]
                        + fetch(x0 + 1, y0, ch) * wts[1]
                        + fetch(x0, y0 + 1, ch) * wts[2]
                        + fetch(x0 + 1, y0 + 1, ch) * wts[3]
                };
                let byte = ((value + (1 << (COEF_BITS - 1))) >> COEF_BITS).clamp(0, 255);
                *o = byte as f32 * scale + lo;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_sum_to_one() {
        for w in weight_table().iter() {
            assert_eq!(w.iter().sum::<i32>(), 1 << COEF_BITS);
        }
    }

    #[test]
    fn axis_aligned_crop_samples_pixels_exactly() {
        // A 4×4 ROI centred on (4, 4) of an 8×8 gradient, into a 4×4 tensor: pixel (u, v) reads
        // source (2 + u, 2 + v) exactly (corner-to-corner mapping, no half-pixel shift).
        let img = RgbImage::from_fn(8, 8, |x, y| image::Rgb([(x * 10) as u8, (y * 10) as u8, 7]));
        let roi = Roi {
            cx: 4.0,
            cy: 4.0,
            width: 4.0,
            height: 4.0,
            rotation: 0.0,
        };
        let t = roi_to_tensor(&img, &roi, 4, 4, Border::Zero, (0.0, 255.0));
        for v in 0..4 {
            for u in 0..4 {
                let p = &t[(v * 4 + u) * 3..][..3];
                assert_eq!(p, &[(20 + u * 10) as f32, (20 + v * 10) as f32, 7.0]);
            }
        }
        // Outside the image: zero border reads black, replicate border the edge.
        let far = Roi { cx: 20.0, ..roi };
        let z = roi_to_tensor(&img, &far, 2, 2, Border::Zero, (-1.0, 1.0));
        assert!(z.iter().all(|&v| v == -1.0));
        let r = roi_to_tensor(&img, &far, 2, 2, Border::Replicate, (0.0, 255.0));
        assert_eq!(r[0], 70.0);
    }
}
