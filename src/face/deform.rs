//! Mesh deformation tools on the 468-vertex template: biharmonic interpolation of handle
//! displacements and its soft counterpart for registering the template onto another surface
//! (both on the cotangent Laplacian).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Vector3};

use super::topology::Template;

/// Precomputed operators of a template shape.
pub struct Deformer {
    /// Vertex positions (cm).
    pub positions: Vec<Vector3<f64>>,
    bilaplacian: DMatrix<f64>,
}

impl Deformer {
    /// Builds the square of the cotangent Laplacian of the template's cut triangles (cotangents
    /// clamped ≥ 1e-3).
    pub fn new(template: &Template, positions: &[[f32; 3]]) -> Self {
        let n = positions.len();
        let p: Vec<Vector3<f64>> = positions
            .iter()
            .map(|v| Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2])))
            .collect();
        let mut l = DMatrix::<f64>::zeros(n, n);
        for t in &template.triangles {
            let idx = [t[0] as usize, t[1] as usize, t[2] as usize];
            for k in 0..3 {
                let (o, a, b) = (idx[k], idx[(k + 1) % 3], idx[(k + 2) % 3]);
                let (u, v) = (p[a] - p[o], p[b] - p[o]);
                let cot = (u.dot(&v) / u.cross(&v).norm().max(1e-12)).max(1e-3);
                let w = 0.5 * cot;
                l[(a, b)] -= w;
                l[(b, a)] -= w;
                l[(a, a)] += w;
                l[(b, b)] += w;
            }
        }
        let bilaplacian = l.transpose() * &l;
        Deformer {
            positions: p,
            bilaplacian,
        }
    }

    fn solve_scalar(op: &DMatrix<f64>, fixed: &BTreeMap<usize, f64>) -> Vec<f64> {
        let n = op.nrows();
        let free: Vec<usize> = (0..n).filter(|i| !fixed.contains_key(i)).collect();
        let mut out = vec![0.0; n];
        for (&i, &v) in fixed {
            out[i] = v;
        }
        if free.is_empty() {
            return out;
        }
        let m = free.len();
        let a = DMatrix::from_fn(m, m, |r, c| op[(free[r], free[c])]);
        let b = DVector::from_fn(m, |r, _| {
            -fixed
                .iter()
                .map(|(&j, &v)| op[(free[r], j)] * v)
                .sum::<f64>()
        });
        let x = match a.clone().cholesky() {
            Some(ch) => ch.solve(&b),
            None => a.lu().solve(&b).unwrap_or_else(|| DVector::zeros(m)),
        };
        for (r, &i) in free.iter().enumerate() {
            out[i] = x[r];
        }
        out
    }

    /// Smooth displacements that pull vertices toward targets: minimises
    /// `stiffness · ‖L D‖² + Σ wᵢ ‖pᵢ + Dᵢ − cᵢ‖²` over the displacements `D`, where
    /// `targets[i]` is `Some((cᵢ, wᵢ))` or `None` (free). The soft counterpart of
    /// [`Deformer::biharmonic`], for registering the template onto another surface.
    pub fn soft_fit(
        &self,
        targets: &[Option<(Vector3<f64>, f64)>],
        stiffness: f64,
    ) -> Vec<Vector3<f64>> {
        let n = self.positions.len();
        let mut a = &self.bilaplacian * stiffness;
        let mut b = DMatrix::<f64>::zeros(n, 3);
        for (i, t) in targets.iter().enumerate().take(n) {
            // A tiny ridge keeps vertices without targets (and the null space of L) determined.
            a[(i, i)] += 1e-9;
            if let Some((c, w)) = t {
                a[(i, i)] += w;
                let d = (c - self.positions[i]) * *w;
                for axis in 0..3 {
                    b[(i, axis)] = d[axis];
                }
            }
        }
        let x = match a.clone().cholesky() {
            Some(ch) => ch.solve(&b),
            None => a.lu().solve(&b).unwrap_or_else(|| DMatrix::zeros(n, 3)),
        };
        (0..n)
            .map(|i| Vector3::new(x[(i, 0)], x[(i, 1)], x[(i, 2)]))
            .collect()
    }

    /// Biharmonic displacements: `handles` move as given, `anchors` stay, every vertex farther than
    /// `radius` cm from all handles stays, the rest follows smoothly.
    pub fn biharmonic(
        &self,
        handles: &BTreeMap<usize, Vector3<f64>>,
        anchors: &[usize],
        radius: f64,
    ) -> Vec<Vector3<f64>> {
        let mut fixed: BTreeMap<usize, Vector3<f64>> = handles.clone();
        for &a in anchors {
            fixed.entry(a).or_insert_with(Vector3::zeros);
        }
        for (i, p) in self.positions.iter().enumerate() {
            let near = handles
                .keys()
                .any(|&h| (self.positions[h] - p).norm() <= radius);
            if !near {
                fixed.entry(i).or_insert_with(Vector3::zeros);
            }
        }
        let mut out = vec![Vector3::zeros(); self.positions.len()];
        for axis in 0..3 {
            let f: BTreeMap<usize, f64> = fixed.iter().map(|(&i, d)| (i, d[axis])).collect();
            for (o, v) in out
                .iter_mut()
                .zip(Self::solve_scalar(&self.bilaplacian, &f))
            {
                o[axis] = v;
            }
        }
        out
    }
}
