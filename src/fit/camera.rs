//! The pinhole camera of a clip: focal length in pixels, principal point at the image centre.
//! Camera frame: x right, y up, z toward the viewer (the face is at negative z), as the rig's.

use nalgebra::{Matrix2x3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// A pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels (image y points down).
    pub cy: f64,
}

impl Camera {
    /// A camera with the principal point at the centre of a `width` × `height` image.
    pub fn centred(focal_px: f64, width: u32, height: u32) -> Self {
        Camera {
            focal_px,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
        }
    }

    /// Image position (pixels, y down) of a camera-frame point.
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let depth = (-p.z).max(1e-6);
        Vector2::new(
            self.cx + self.focal_px * p.x / depth,
            self.cy - self.focal_px * p.y / depth,
        )
    }

    /// The derivative of [`Camera::project`] at `p`.
    pub fn jacobian(&self, p: &Vector3<f64>) -> Matrix2x3<f64> {
        let depth = (-p.z).max(1e-6);
        let f = self.focal_px / depth;
        Matrix2x3::new(f, 0.0, f * p.x / depth, 0.0, -f, -f * p.y / depth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences() {
        let cam = Camera::centred(800.0, 640, 480);
        let p = Vector3::new(3.0, -2.0, -45.0);
        let j = cam.jacobian(&p);
        for axis in 0..3 {
            let mut q = p;
            q[axis] += 1e-5;
            let d = (cam.project(&q) - cam.project(&p)) / 1e-5;
            for row in 0..2 {
                assert!((d[row] - j[(row, axis)]).abs() < 1e-3, "{axis} {row}");
            }
        }
        // The axis through the principal point lands on the image centre; +y is up.
        assert_eq!(
            cam.project(&Vector3::new(0.0, 0.0, -10.0)),
            Vector2::new(320.0, 240.0)
        );
        assert!(cam.project(&Vector3::new(0.0, 1.0, -10.0)).y < 240.0);
    }
}
