//! BlazeFace short-range face detection: letterboxed 128×128 input, SSD anchors, box and keypoint
//! decoding, weighted non-maximum suppression, projection back to image pixels.

use image::RgbImage;

use super::warp::{Border, roi_to_tensor};
use super::{Detection, Roi};

/// Detector input size.
pub const INPUT: usize = 128;
/// Anchors of the short-range model.
pub const ANCHORS: usize = 896;
const MIN_SCORE: f32 = 0.5;
const NMS_IOU: f32 = 0.3;

/// Anchor centres in normalised tensor coordinates, in the model's output order.
pub fn anchors() -> Vec<(f32, f32)> {
    // SsdAnchorsCalculator: 4 layers, strides 8, 16, 16, 16; equal strides merge; 2 anchors per
    // layer and cell (aspect 1 and the interpolated scale), fixed size, offsets 0.5.
    let strides = [8usize, 16, 16, 16];
    let mut out = Vec::with_capacity(ANCHORS);
    let mut layer = 0;
    while layer < strides.len() {
        let mut last = layer;
        while last + 1 < strides.len() && strides[last + 1] == strides[layer] {
            last += 1;
        }
        let per_cell = 2 * (last - layer + 1);
        let cells = INPUT.div_ceil(strides[layer]);
        for y in 0..cells {
            for x in 0..cells {
                let centre = (
                    (x as f32 + 0.5) / cells as f32,
                    (y as f32 + 0.5) / cells as f32,
                );
                out.extend(std::iter::repeat_n(centre, per_cell));
            }
        }
        layer = last + 1;
    }
    out
}

/// The square ROI covering the whole image (the short side padded: a black letterbox).
pub fn letterbox(width: u32, height: u32) -> Roi {
    let side = width.max(height) as f32;
    Roi {
        cx: width as f32 / 2.0,
        cy: height as f32 / 2.0,
        width: side,
        height: side,
        rotation: 0.0,
    }
}

/// The detector's input tensor for an image: values in [−1, 1], zero border.
pub fn input_tensor(image: &RgbImage) -> (Vec<f32>, Roi) {
    let roi = letterbox(image.width(), image.height());
    let t = roi_to_tensor(image, &roi, INPUT, INPUT, Border::Zero, (-1.0, 1.0));
    (t, roi)
}

/// A candidate in normalised tensor coordinates: box corners and 6 keypoints.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    score: f32,
    xmin: f32,
    ymin: f32,
    xmax: f32,
    ymax: f32,
    keypoints: [(f32, f32); 6],
}

impl Candidate {
    fn iou(&self, o: &Candidate) -> f32 {
        let iw = (self.xmax.min(o.xmax) - self.xmin.max(o.xmin)).max(0.0);
        let ih = (self.ymax.min(o.ymax) - self.ymin.max(o.ymin)).max(0.0);
        let inter = iw * ih;
        let union = (self.xmax - self.xmin) * (self.ymax - self.ymin)
            + (o.xmax - o.xmin) * (o.ymax - o.ymin)
            - inter;
        if union <= 0.0 { 0.0 } else { inter / union }
    }
}

/// Decodes raw outputs (`regressors` 896×16, `classificators` 896) into detections in image
/// pixels, strongest first.
pub fn decode(
    regressors: &[f32],
    logits: &[f32],
    anchors: &[(f32, f32)],
    letterbox: &Roi,
) -> Vec<Detection> {
    let s = INPUT as f32;
    let mut candidates: Vec<Candidate> = Vec::new();
    for (i, &(ax, ay)) in anchors.iter().enumerate() {
        let score = 1.0 / (1.0 + (-logits[i].clamp(-100.0, 100.0)).exp());
        if score < MIN_SCORE {
            continue;
        }
        let r = &regressors[i * 16..][..16];
        let (xc, yc) = (r[0] / s + ax, r[1] / s + ay);
        let (w, h) = (r[2] / s, r[3] / s);
        if w < 0.0 || h < 0.0 {
            continue;
        }
        let mut keypoints = [(0.0, 0.0); 6];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = (r[4 + 2 * k] / s + ax, r[5 + 2 * k] / s + ay);
        }
        candidates.push(Candidate {
            score,
            xmin: xc - w / 2.0,
            ymin: yc - h / 2.0,
            xmax: xc + w / 2.0,
            ymax: yc + h / 2.0,
            keypoints,
        });
    }
    weighted_nms(candidates)
        .into_iter()
        .map(|c| to_image(&c, letterbox))
        .collect()
}

/// MediaPipe's weighted NMS: each kept detection is the score-weighted mean of the candidates
/// overlapping the strongest remaining one (IoU > 0.3), with the strongest one's score.
fn weighted_nms(mut candidates: Vec<Candidate>) -> Vec<Candidate> {
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept = Vec::new();
    while let Some(top) = candidates.first().copied() {
        let (overlapping, rest): (Vec<Candidate>, Vec<Candidate>) =
            candidates.into_iter().partition(|c| top.iou(c) > NMS_IOU);
        candidates = rest;
        let total: f32 = overlapping.iter().map(|c| c.score).sum();
        let mut merged = Candidate {
            score: top.score,
            xmin: 0.0,
            ymin: 0.0,
            xmax: 0.0,
            ymax: 0.0,
            keypoints: [(0.0, 0.0); 6],
        };
        for c in &overlapping {
            let w = c.score / total;
            merged.xmin += c.xmin * w;
            merged.ymin += c.ymin * w;
            merged.xmax += c.xmax * w;
            merged.ymax += c.ymax * w;
            for k in 0..6 {
                merged.keypoints[k].0 += c.keypoints[k].0 * w;
                merged.keypoints[k].1 += c.keypoints[k].1 * w;
            }
        }
        kept.push(if overlapping.len() > 1 { merged } else { top });
    }
    kept
}

/// From letterboxed tensor coordinates to image pixels.
fn to_image(c: &Candidate, lb: &Roi) -> Detection {
    let map = |x: f32, y: f32| ((x - 0.5) * lb.width + lb.cx, (y - 0.5) * lb.height + lb.cy);
    let (x0, y0) = map(c.xmin, c.ymin);
    let (x1, y1) = map(c.xmax, c.ymax);
    let mut keypoints = [(0.0, 0.0); 6];
    for (k, kp) in keypoints.iter_mut().enumerate() {
        *kp = map(c.keypoints[k].0, c.keypoints[k].1);
    }
    Detection {
        score: c.score,
        xmin: x0,
        ymin: y0,
        width: x1 - x0,
        height: y1 - y0,
        keypoints,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchor_layout() {
        let a = anchors();
        assert_eq!(a.len(), ANCHORS);
        assert_eq!(a[0], (0.5 / 16.0, 0.5 / 16.0));
        assert_eq!(a[1], a[0]);
        assert_eq!(a[512], (0.5 / 8.0, 0.5 / 8.0));
        assert_eq!(a[512 + 5], a[512]);
        assert_eq!(a[512 + 6], (1.5 / 8.0, 0.5 / 8.0));
    }

    #[test]
    fn nms_merges_overlaps_and_keeps_separate_faces() {
        let c = |score, x: f32| Candidate {
            score,
            xmin: x,
            ymin: 0.0,
            xmax: x + 1.0,
            ymax: 1.0,
            keypoints: [(x, 0.0); 6],
        };
        let kept = weighted_nms(vec![c(0.9, 0.0), c(0.6, 0.1), c(0.8, 5.0)]);
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].score, 0.9);
        assert!((kept[0].xmin - 0.04).abs() < 1e-6, "{}", kept[0].xmin);
        assert_eq!(kept[1].xmin, 5.0);
    }
}
