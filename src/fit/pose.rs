//! Head pose: rotation and translation of the face model into the camera frame.

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid pose `x ↦ R x + T` (model cm → camera cm).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Yaw (about y), pitch (about x) and roll (about z) in degrees; `R = Ry(yaw)·Rx(pitch)·Rz(roll)`.
    /// Positive yaw turns the face toward the subject's left, positive pitch nods it down,
    /// positive roll raises the subject's left side (counter-clockwise in the picture).
    pub rotation_deg: [f64; 3],
    /// Translation, cm (the face is at negative z).
    pub translation_cm: [f64; 3],
}

impl Pose {
    /// The pose with this rotation matrix and translation.
    pub fn from_parts(r: &Rotation3<f64>, t: &Vector3<f64>) -> Self {
        // R = Ry(a)·Rx(b)·Rz(c): R[1][2] = −sin b, R[0][2] = cos b sin a, R[2][2] = cos b cos a,
        // R[1][0] = cos b sin c, R[1][1] = cos b cos c.
        let m = r.matrix();
        let pitch = (-m[(1, 2)]).clamp(-1.0, 1.0).asin();
        let yaw = m[(0, 2)].atan2(m[(2, 2)]);
        let roll = m[(1, 0)].atan2(m[(1, 1)]);
        Pose {
            rotation_deg: [yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()],
            translation_cm: [t.x, t.y, t.z],
        }
    }

    /// The rotation matrix.
    pub fn rotation(&self) -> Rotation3<f64> {
        let [yaw, pitch, roll] = self.rotation_deg.map(f64::to_radians);
        Rotation3::from_axis_angle(&Vector3::y_axis(), yaw)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), pitch)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), roll)
    }

    /// The translation.
    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.translation_cm)
    }

    /// Moves a model point into the camera frame.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation() * p + self.translation()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_angles_round_trip_and_follow_the_documented_convention() {
        let pose = Pose {
            rotation_deg: [25.0, -12.0, 7.5],
            translation_cm: [1.0, 2.0, -40.0],
        };
        let back = Pose::from_parts(&pose.rotation(), &pose.translation());
        for k in 0..3 {
            assert!((back.rotation_deg[k] - pose.rotation_deg[k]).abs() < 1e-9);
        }
        // Positive yaw turns the face (looking along +z) toward +x, the subject's left.
        let yaw = Pose {
            rotation_deg: [30.0, 0.0, 0.0],
            translation_cm: [0.0; 3],
        };
        assert!(yaw.apply(&Vector3::z()).x > 0.4);
        // Positive pitch nods it down.
        let pitch = Pose {
            rotation_deg: [0.0, 30.0, 0.0],
            translation_cm: [0.0; 3],
        };
        assert!(pitch.apply(&Vector3::z()).y < -0.4);
    }
}
