//! Per-frame fit: head pose and expression weights of the rig from one frame's 468 landmarks.
//!
//! Block coordinate descent as in the paper: a Gauss–Newton step on the pose (6 parameters,
//! rotation updated multiplicatively) then a box-constrained least-squares step on the weights
//! (projected Gauss–Seidel on the normal equations, 0 ≤ v ≤ 1), repeated. Residuals are
//! reprojection errors in units of the interocular distance, reweighted by Huber's function so
//! a few bad landmarks cannot pull the fit; a temporal prior pulls the weights toward the previous
//! frame's and a small L1 term keeps them sparse.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Rotation3, Vector2, Vector3, Vector6};

use super::camera::Camera;
use super::pose::Pose;
use crate::face::identity;
use crate::face::rig::{ARKIT, NO_GEOMETRY, Rig};
use crate::face::topology;

/// Mesh vertices fitted (every landmark of the 468 mesh).
pub const VERTICES: usize = 468;

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitSettings {
    /// Outer iterations (pose step + expression step) from a cold start.
    pub cold_iterations: usize,
    /// Outer iterations when warm-started from the previous frame.
    pub warm_iterations: usize,
    /// Weight of the pull toward the previous frame's weights.
    pub temporal: f64,
    /// L1 weight on the expression weights.
    pub sparsity: f64,
    /// Huber threshold, fraction of the interocular distance.
    pub huber: f64,
    /// Weight of the face-contour landmarks relative to the others (they slide along the
    /// silhouette).
    pub contour_weight: f64,
    /// Weight of the inner-lip contour's landmarks relative to the others: they carry the
    /// speech (a closure is a millimetre), and 20 of 468 landmarks would otherwise be
    /// outvoted by the rest of the face.
    pub lip_weight: f64,
    /// Weight of the lip landmarks' relative depth (MediaPipe's z against the nose tip), meant to
    /// tell lips pushed forward (pucker, funnel) from lips drawn together. Off by default: on
    /// the clips at hand MediaPipe's z made pucker agree less with the blendshape network
    /// (MEAD happy r 0.77 → 0.62 at weight 0.1, docs/BENCHMARKS.md).
    pub depth_weight: f64,
    /// Strength of the penalty on antagonistic shapes active together ([`ANTAGONISTS`]), as a
    /// fraction of the geometric mean of their curvatures: the scanned shapes overlap, and
    /// without it a fit explains a smile as smile + frown or a lid as wide + squint.
    pub antagonism: f64,
    /// Weight of the pull of each shape toward MediaPipe's blendshape network's reading of the
    /// frame (ARKit's convention, learnt from real faces), for the shapes the network reports
    /// (not [`crate::face::check::NETWORK_SILENT`]). The scanned shapes overlap — an upper-lip
    /// raise is mouthUpperUp, mouthShrugUpper or noseSneer to the landmarks alone — and the
    /// reading picks the one ARKit tools mean. 0 turns it off.
    pub network_prior: f64,
}

/// Shapes that pull the same features opposite ways; the fit keeps them from cancelling each
/// other ([`FitSettings::antagonism`]).
pub const ANTAGONISTS: [(&str, &str); 14] = [
    ("mouthSmileLeft", "mouthFrownLeft"),
    ("mouthSmileRight", "mouthFrownRight"),
    ("mouthLeft", "mouthRight"),
    ("jawLeft", "jawRight"),
    ("eyeWideLeft", "eyeBlinkLeft"),
    ("eyeWideRight", "eyeBlinkRight"),
    ("eyeWideLeft", "eyeSquintLeft"),
    ("eyeWideRight", "eyeSquintRight"),
    ("mouthPucker", "mouthStretchLeft"),
    ("mouthPucker", "mouthStretchRight"),
    ("browDownLeft", "browOuterUpLeft"),
    ("browDownRight", "browOuterUpRight"),
    ("browDownLeft", "browInnerUp"),
    ("browDownRight", "browInnerUp"),
];

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            cold_iterations: 8,
            warm_iterations: 5,
            temporal: 2e-4,
            sparsity: 1e-3,
            huber: 0.03,
            contour_weight: 1.0,
            lip_weight: 6.0,
            depth_weight: 0.0,
            antagonism: 0.3,
            network_prior: 0.02,
        }
    }
}

/// The fitted state of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameState {
    /// Head pose.
    pub pose: Pose,
    /// The 52 expression weights (shapes without geometry stay 0).
    pub weights: [f64; 52],
    /// Mean reprojection error over the 468 landmarks, pixels.
    pub error_px: f64,
}

/// A rig prepared for fitting: the neutral and the deltas of the shapes that carry geometry.
pub struct FitModel {
    neutral: DVector<f64>,
    /// 3·468 × K: column k is the delta of shape `active[k]`.
    deltas: DMatrix<f64>,
    active: Vec<usize>,
    landmark_weight: Vec<f64>,
    /// The lip contour vertices whose relative depth is fitted.
    depth_vertices: Vec<usize>,
    /// [`ANTAGONISTS`] as pairs of columns of `deltas`.
    antagonists: Vec<(usize, usize)>,
    /// Per column: whether the network's reading of the shape pulls it.
    network_read: Vec<bool>,
    settings: FitSettings,
}

/// Interocular distance of a frame's landmarks (eye-corner midpoints), pixels.
pub fn interocular(points: &[[f32; 3]]) -> f64 {
    let mid = |a: usize, b: usize| {
        Vector2::new(
            f64::from(points[a][0] + points[b][0]) / 2.0,
            f64::from(points[a][1] + points[b][1]) / 2.0,
        )
    };
    (mid(33, 133) - mid(362, 263)).norm()
}

impl FitModel {
    /// Prepares `rig` (478 points; the first 468 are fitted).
    pub fn new(rig: &Rig, settings: FitSettings) -> Self {
        let active: Vec<usize> = (0..52)
            .filter(|&k| !NO_GEOMETRY.contains(&ARKIT[k]) && rig.magnitude(k) > 0.0)
            .collect();
        let neutral = DVector::from_fn(3 * VERTICES, |r, _| f64::from(rig.neutral[r / 3][r % 3]));
        let deltas = DMatrix::from_fn(3 * VERTICES, active.len(), |r, c| {
            f64::from(rig.deltas[active[c]][r / 3][r % 3])
        });
        let mut landmark_weight = vec![1.0; VERTICES];
        for &i in &topology::FACE_OVAL {
            landmark_weight[i] = settings.contour_weight;
        }
        for &i in topology::INNER_LIP_UPPER
            .iter()
            .chain(&topology::INNER_LIP_LOWER)
        {
            landmark_weight[i] = settings.lip_weight;
        }
        let mut depth_vertices: Vec<usize> = topology::OUTER_LIP_UPPER
            .iter()
            .chain(&topology::OUTER_LIP_LOWER)
            .chain(&topology::INNER_LIP_UPPER)
            .chain(&topology::INNER_LIP_LOWER)
            .copied()
            .collect();
        depth_vertices.sort_unstable();
        depth_vertices.dedup();
        let column = |name: &str| {
            crate::face::rig::index(name).and_then(|k| active.iter().position(|&a| a == k))
        };
        let antagonists = ANTAGONISTS
            .iter()
            .filter_map(|(a, b)| Some((column(a)?, column(b)?)))
            .collect();
        let network_read = active
            .iter()
            .map(|&k| !crate::face::check::NETWORK_SILENT.contains(&ARKIT[k]))
            .collect();
        FitModel {
            antagonists,
            network_read,
            neutral,
            deltas,
            active,
            landmark_weight,
            depth_vertices,
            settings,
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &FitSettings {
        &self.settings
    }

    /// Model-frame vertex positions for a weight vector (over the active shapes).
    fn shape(&self, v: &DVector<f64>) -> Vec<Vector3<f64>> {
        let s = &self.neutral + &self.deltas * v;
        (0..VERTICES)
            .map(|i| Vector3::new(s[3 * i], s[3 * i + 1], s[3 * i + 2]))
            .collect()
    }

    /// A first pose from the landmarks alone: the neutral aligned to the landmarks lifted into
    /// 3-D (x, −y, −z pixels) by weighted Procrustes, its scale turned into depth.
    pub fn initial_pose(&self, camera: &Camera, points: &[[f32; 3]]) -> Pose {
        let lifted = identity::model_frame(&points[..VERTICES]);
        let model = self.shape(&DVector::zeros(self.active.len()));
        let all: Vec<(usize, f32)> = (0..VERTICES).map(|i| (i, 1.0)).collect();
        let sim = identity::align(&model, &lifted, &all);
        let centroid = model.iter().fold(Vector3::zeros(), |a, b| a + b) / VERTICES as f64;
        let image_centroid = sim.apply(centroid);
        let depth = camera.focal_px / sim.scale.max(1e-9);
        let at = Vector3::new(
            (image_centroid.x - camera.cx) * depth / camera.focal_px,
            (image_centroid.y + camera.cy) * depth / camera.focal_px,
            -depth,
        );
        let r = Rotation3::from_matrix_unchecked(sim.rotation);
        Pose::from_parts(&r, &(at - r * centroid))
    }

    /// Fits one frame. `start` is where to begin (a previous frame's state, or `None` for a cold
    /// start); `prior` the weights the temporal term pulls toward.
    pub fn fit(
        &self,
        camera: &Camera,
        points: &[[f32; 3]],
        start: Option<&FrameState>,
        prior: Option<&[f64; 52]>,
    ) -> FrameState {
        self.fit_read(camera, points, start, prior, None)
    }

    /// [`FitModel::fit`] with the blendshape network's reading of the frame (52 scores in
    /// [`ARKIT`] order) for [`FitSettings::network_prior`].
    pub fn fit_read(
        &self,
        camera: &Camera,
        points: &[[f32; 3]],
        start: Option<&FrameState>,
        prior: Option<&[f64; 52]>,
        reading: Option<&[f32; 52]>,
    ) -> FrameState {
        let k = self.active.len();
        let scale = interocular(points).max(1.0);
        let targets: Vec<Vector2<f64>> = points[..VERTICES]
            .iter()
            .map(|p| Vector2::new(f64::from(p[0]), f64::from(p[1])))
            .collect();
        let (pose, mut v, iterations) = match start {
            Some(s) => (
                s.pose,
                DVector::from_fn(k, |c, _| s.weights[self.active[c]]),
                self.settings.warm_iterations,
            ),
            None => (
                self.initial_pose(camera, points),
                DVector::zeros(k),
                self.settings.cold_iterations,
            ),
        };
        let prior = prior.map(|p| DVector::from_fn(k, |c, _| p[self.active[c]]));
        let reading = reading.map(|s| DVector::from_fn(k, |c, _| f64::from(s[self.active[c]])));
        let mut r = pose.rotation();
        let mut t = pose.translation();
        for _ in 0..iterations {
            let shape = self.shape(&v);
            for _ in 0..2 {
                self.pose_step(camera, &shape, &targets, scale, &mut r, &mut t);
            }
            self.expression_step(
                camera,
                &targets,
                points,
                scale,
                &(r, t),
                &shape,
                &mut v,
                prior.as_ref(),
                reading.as_ref(),
            );
        }
        let shape = self.shape(&v);
        let error_px = shape
            .iter()
            .zip(&targets)
            .map(|(p, l)| (camera.project(&(r * p + t)) - l).norm())
            .sum::<f64>()
            / VERTICES as f64;
        let mut weights = [0.0; 52];
        for (c, &a) in self.active.iter().enumerate() {
            weights[a] = v[c];
        }
        FrameState {
            pose: Pose::from_parts(&r, &t),
            weights,
            error_px,
        }
    }

    /// Huber weight of a residual (in interocular units) times the landmark's own weight.
    fn robust(&self, i: usize, residual: f64) -> f64 {
        let h = self.settings.huber;
        let w = if residual <= h { 1.0 } else { h / residual };
        w * self.landmark_weight[i]
    }

    fn pose_step(
        &self,
        camera: &Camera,
        shape: &[Vector3<f64>],
        targets: &[Vector2<f64>],
        scale: f64,
        r: &mut Rotation3<f64>,
        t: &mut Vector3<f64>,
    ) {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for (i, (p, l)) in shape.iter().zip(targets).enumerate() {
            let rp = *r * p;
            let x = rp + *t;
            let res = (camera.project(&x) - l) / scale;
            let w = self.robust(i, res.norm());
            let jp = camera.jacobian(&x) / scale;
            // d x / d ω = −[R p]×, d x / d t = I.
            let skew = -rp.cross_matrix();
            let mut j = nalgebra::Matrix2x6::<f64>::zeros();
            j.fixed_view_mut::<2, 3>(0, 0).copy_from(&(jp * skew));
            j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
            h += j.transpose() * j * w;
            g += j.transpose() * res * w;
        }
        for d in 0..6 {
            h[(d, d)] *= 1.0 + 1e-3;
            h[(d, d)] += 1e-9;
        }
        if let Some(step) = h.cholesky().map(|c| c.solve(&-g)) {
            let omega = Vector3::new(step[0], step[1], step[2]);
            *r = Rotation3::new(omega) * *r;
            *t += Vector3::new(step[3], step[4], step[5]);
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn expression_step(
        &self,
        camera: &Camera,
        targets: &[Vector2<f64>],
        points: &[[f32; 3]],
        scale: f64,
        (r, t): &(Rotation3<f64>, Vector3<f64>),
        shape: &[Vector3<f64>],
        v: &mut DVector<f64>,
        prior: Option<&DVector<f64>>,
        reading: Option<&DVector<f64>>,
    ) {
        let k = self.active.len();
        let rm: Matrix3<f64> = *r.matrix();
        let mut jac = DMatrix::<f64>::zeros(2 * VERTICES, k);
        let mut res = DVector::<f64>::zeros(2 * VERTICES);
        for (i, (p, l)) in shape.iter().zip(targets).enumerate() {
            let x = rm * p + t;
            let e = (camera.project(&x) - l) / scale;
            let w = self.robust(i, e.norm()).sqrt();
            // Rows of d(pixel)/d(model point) = Jπ · R.
            let jm = camera.jacobian(&x) * rm * (w / scale);
            let block = self.deltas.rows(3 * i, 3);
            for row in 0..2 {
                let coeffs = jm.row(row);
                for c in 0..k {
                    jac[(2 * i + row, c)] = coeffs[0] * block[(0, c)]
                        + coeffs[1] * block[(1, c)]
                        + coeffs[2] * block[(2, c)];
                }
                res[2 * i + row] = e[row] * w;
            }
        }
        let mut h = jac.tr_mul(&jac);
        let mut g = jac.tr_mul(&res);
        if self.settings.depth_weight > 0.0 {
            self.add_depth_terms(camera, points, scale, &rm, t, shape, &mut h, &mut g);
        }
        if let Some(p) = prior {
            for c in 0..k {
                h[(c, c)] += self.settings.temporal;
                g[c] += self.settings.temporal * (v[c] - p[c]);
            }
        }
        if let Some(s) = reading {
            let beta = self.settings.network_prior;
            for c in (0..k).filter(|&c| self.network_read[c]) {
                h[(c, c)] += beta;
                g[c] += beta * (v[c] - s[c]);
            }
        }
        for c in 0..k {
            g[c] += self.settings.sparsity;
            h[(c, c)] += 1e-9;
        }
        // λ·v_a·v_b for each antagonistic pair (λ below the pair's curvatures, so the pair's
        // block stays positive definite).
        for &(a, b) in &self.antagonists {
            let lambda = self.settings.antagonism * (h[(a, a)] * h[(b, b)]).sqrt();
            h[(a, b)] += lambda;
            h[(b, a)] += lambda;
            g[a] += lambda * v[b];
            g[b] += lambda * v[a];
        }
        // min ½ δᵀHδ + gᵀδ subject to 0 ≤ v + δ ≤ 1, by projected Gauss–Seidel.
        let mut delta = DVector::<f64>::zeros(k);
        for _ in 0..40 {
            let mut moved = 0.0f64;
            for c in 0..k {
                let grad = g[c] + h.row(c).dot(&delta.transpose());
                let next = (delta[c] - grad / h[(c, c)]).clamp(-v[c], 1.0 - v[c]);
                moved = moved.max((next - delta[c]).abs());
                delta[c] = next;
            }
            if moved < 1e-5 {
                break;
            }
        }
        *v += delta;
    }

    /// Adds the lip landmarks' relative-depth residuals to the normal equations: the model's
    /// depth of each lip vertex relative to the nose tip, in pixels at the nose's distance,
    /// against MediaPipe's relative z (more negative = closer).
    #[allow(clippy::too_many_arguments)]
    fn add_depth_terms(
        &self,
        camera: &Camera,
        points: &[[f32; 3]],
        scale: f64,
        rm: &Matrix3<f64>,
        t: &Vector3<f64>,
        shape: &[Vector3<f64>],
        h: &mut DMatrix<f64>,
        g: &mut DVector<f64>,
    ) {
        let k = self.active.len();
        let nose = topology::NOSE_TIP;
        let reference = rm * shape[nose] + t;
        let depth = (-reference.z).max(1e-6);
        let px_per_cm = camera.focal_px / depth;
        let w = self.settings.depth_weight.sqrt();
        let ref_row = rm.row(2);
        let ref_block = self.deltas.rows(3 * nose, 3);
        let mut row = DVector::<f64>::zeros(k);
        for &i in &self.depth_vertices {
            let x = rm * shape[i] + t;
            let predicted = px_per_cm * (x.z - reference.z);
            let observed = -f64::from(points[i][2] - points[nose][2]);
            let e = w * (predicted - observed) / scale;
            let block = self.deltas.rows(3 * i, 3);
            for c in 0..k {
                let dz = (0..3)
                    .map(|a| ref_row[a] * (block[(a, c)] - ref_block[(a, c)]))
                    .sum::<f64>();
                row[c] = w * px_per_cm * dz / scale;
            }
            *h += &row * row.transpose();
            *g += &row * e;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::face::Template;

    /// Landmarks of a rig shape seen by `camera` at `pose`, with MediaPipe-style z (pixels at the
    /// nose's distance, more negative = closer).
    fn landmarks(rig: &Rig, weights: &[f32], camera: &Camera, pose: &Pose) -> Vec<[f32; 3]> {
        let shape = rig.linear_shape(weights);
        let cam: Vec<Vector3<f64>> = shape
            .iter()
            .map(|p| {
                pose.apply(&Vector3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ))
            })
            .collect();
        let nose = cam[topology::NOSE_TIP];
        let px_per_cm = camera.focal_px / -nose.z;
        cam.iter()
            .map(|x| {
                let q = camera.project(x);
                [q.x as f32, q.y as f32, (-(x.z - nose.z) * px_per_cm) as f32]
            })
            .collect()
    }

    #[test]
    fn a_rendered_expression_is_recovered_with_and_without_the_depth_term() {
        let template = Template::bundled();
        let rig = Rig::canonical(&template);
        let camera = Camera::centred(900.0, 640, 480);
        let pose = Pose {
            rotation_deg: [12.0, -4.0, 3.0],
            translation_cm: [1.0, -0.5, -45.0],
        };
        let mut truth = [0f32; 52];
        for (name, w) in [
            ("mouthPucker", 0.6),
            ("eyeBlinkLeft", 0.8),
            ("browInnerUp", 0.5),
        ] {
            truth[crate::face::rig::index(name).unwrap()] = w;
        }
        let points = landmarks(&rig, &truth, &camera, &pose);
        for depth_weight in [0.0, 0.5] {
            let model = FitModel::new(
                &rig,
                FitSettings {
                    depth_weight,
                    cold_iterations: 20,
                    ..FitSettings::default()
                },
            );
            let fit = model.fit(&camera, &points, None, None);
            assert!(
                fit.error_px < 0.3,
                "depth {depth_weight}: error {}",
                fit.error_px
            );
            for (k, &w) in truth.iter().enumerate() {
                if w > 0.0 {
                    assert!(
                        (fit.weights[k] - f64::from(w)).abs() < 0.15,
                        "depth {depth_weight}: {} = {} (truth {w})",
                        ARKIT[k],
                        fit.weights[k]
                    );
                }
            }
            for k in 0..3 {
                assert!((fit.pose.rotation_deg[k] - pose.rotation_deg[k]).abs() < 1.0);
            }
        }
    }
}
