//! Drawing tracked landmarks and the face mesh over a frame (the `moodshift landmarks` view).

use std::sync::OnceLock;

use image::RgbImage;

use super::FaceLandmarks;
use crate::media::color::Rect;

/// Edge lists of MediaPipe's face mesh (from the mediapipe 0.10.14 wheel, see
/// `assets/models/extract_connections.py`).
#[derive(Debug, serde::Deserialize)]
pub struct Connections {
    /// Triangle edges of the whole mesh.
    pub tesselation: Vec<[usize; 2]>,
    /// Lip contours.
    pub lips: Vec<[usize; 2]>,
    /// Image-right eye (the subject's left).
    pub left_eye: Vec<[usize; 2]>,
    /// Image-left eye (the subject's right).
    pub right_eye: Vec<[usize; 2]>,
    /// Brows.
    pub left_eyebrow: Vec<[usize; 2]>,
    /// Brows.
    pub right_eyebrow: Vec<[usize; 2]>,
    /// Face outline.
    pub face_oval: Vec<[usize; 2]>,
    /// Irises (points 468–477).
    pub left_iris: Vec<[usize; 2]>,
    /// Irises (points 468–477).
    pub right_iris: Vec<[usize; 2]>,
}

/// The bundled connection lists.
pub fn connections() -> &'static Connections {
    static C: OnceLock<Connections> = OnceLock::new();
    C.get_or_init(|| {
        serde_json::from_str(include_str!(
            "../../assets/models/face_mesh_connections.json"
        ))
        .expect("bundled connection list is valid JSON")
    })
}

fn blend(img: &mut RgbImage, x: i32, y: i32, colour: [u8; 3], alpha: f32) {
    if x < 0 || y < 0 || x >= img.width() as i32 || y >= img.height() as i32 {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for c in 0..3 {
        p[c] = (f32::from(p[c]) * (1.0 - alpha) + f32::from(colour[c]) * alpha).round() as u8;
    }
}

/// An anti-aliased line (Xiaolin Wu style coverage on the minor axis).
fn line(img: &mut RgbImage, a: [f32; 2], b: [f32; 2], colour: [u8; 3], alpha: f32) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let steps = dx.abs().max(dy.abs()).ceil().max(1.0) as i32;
    let steep = dy.abs() > dx.abs();
    for i in 0..=steps {
        let t = i as f32 / steps as f32;
        let (x, y) = (a[0] + dx * t, a[1] + dy * t);
        if steep {
            let fx = x.floor();
            let w = x - fx;
            blend(img, fx as i32, y.round() as i32, colour, alpha * (1.0 - w));
            blend(img, fx as i32 + 1, y.round() as i32, colour, alpha * w);
        } else {
            let fy = y.floor();
            let w = y - fy;
            blend(img, x.round() as i32, fy as i32, colour, alpha * (1.0 - w));
            blend(img, x.round() as i32, fy as i32 + 1, colour, alpha * w);
        }
    }
}

fn edges(img: &mut RgbImage, pts: &[[f32; 3]], list: &[[usize; 2]], colour: [u8; 3], alpha: f32) {
    for &[i, j] in list {
        if let (Some(a), Some(b)) = (pts.get(i), pts.get(j)) {
            line(img, [a[0], a[1]], [b[0], b[1]], colour, alpha);
        }
    }
}

/// Draws the mesh, its contours and the landmark points; returns the pixels touched.
pub fn draw(img: &mut RgbImage, face: &FaceLandmarks) -> Rect {
    draw_points(img, &face.points)
}

/// [`draw`] for any 468 or 478 image points (x, y in pixels; z unused).
pub fn draw_points(img: &mut RgbImage, p: &[[f32; 3]]) -> Rect {
    let c = connections();
    edges(img, p, &c.tesselation, [200, 200, 200], 0.35);
    edges(img, p, &c.face_oval, [255, 255, 255], 0.8);
    for (list, colour) in [
        (&c.lips, [255, 60, 60]),
        (&c.left_eye, [60, 255, 60]),
        (&c.left_eyebrow, [60, 255, 60]),
        (&c.left_iris, [60, 255, 60]),
        (&c.right_eye, [60, 160, 255]),
        (&c.right_eyebrow, [60, 160, 255]),
        (&c.right_iris, [60, 160, 255]),
    ] {
        edges(img, p, list, colour, 0.9);
    }
    for q in p {
        blend(
            img,
            q[0].round() as i32,
            q[1].round() as i32,
            [255, 255, 0],
            0.9,
        );
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for q in p {
        x0 = x0.min(q[0]);
        y0 = y0.min(q[1]);
        x1 = x1.max(q[0]);
        y1 = y1.max(q[1]);
    }
    let clamp = |v: f32, hi: u32| v.clamp(0.0, hi as f32) as usize;
    Rect {
        x0: clamp(x0 - 2.0, img.width()),
        y0: clamp(y0 - 2.0, img.height()),
        x1: clamp(x1 + 3.0, img.width()),
        y1: clamp(y1 + 3.0, img.height()),
    }
}

/// Export processor drawing tracked landmarks onto the frames where the face was found.
pub struct Overlay<'a> {
    /// Frame `n`'s landmarks.
    pub frames: &'a [Option<FaceLandmarks>],
}

impl crate::media::FrameProcessor for Overlay<'_> {
    fn wants_frame(&self, index: usize) -> bool {
        self.frames.get(index).is_some_and(|f| f.is_some())
    }

    fn process(&self, frame: &mut crate::media::VideoFrame) -> anyhow::Result<crate::media::Edit> {
        Ok(
            match self.frames.get(frame.index).and_then(|f| f.as_ref()) {
                Some(face) => crate::media::Edit::Region(draw(&mut frame.image, face)),
                None => crate::media::Edit::Unchanged,
            },
        )
    }
}
