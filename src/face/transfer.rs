//! Deformation transfer (Sumner & Popović 2004) of the generic rig's deltas onto a subject's
//! neutral face with the same topology, and the edge-strain measure used to judge it.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use super::rig::Rig;
use super::topology::Template;

fn vec3(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// The 3×3 frame of a triangle: two edges and the scaled normal (Sumner & Popović's fourth vertex).
fn frame(a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Matrix3<f64> {
    let (e1, e2) = (b - a, c - a);
    let n = e1.cross(&e2);
    let n = n / n.norm().sqrt().max(1e-12);
    Matrix3::from_columns(&[e1, e2, n])
}

/// Transfers every delta of `rig` (defined on its own neutral) onto `subject` (468 mesh vertices
/// in cm, same topology); iris points follow the nearest lid contour as in the generic rig.
pub fn transfer(template: &Template, rig: &Rig, subject: &[[f32; 3]]) -> Rig {
    let n = 468;
    let tris = &template.triangles;
    // Least squares over vertex positions: each triangle's two target edges should equal the
    // source deformation gradient applied to the subject's edges; a weak pull towards "subject +
    // copied delta" fixes the translation. The matrix is the same for every shape.
    let eps = 1e-3;
    let mut a = DMatrix::<f64>::zeros(n, n);
    for t in tris {
        let [i, j, k] = t.map(|v| v as usize);
        for (p, q) in [(j, i), (k, i)] {
            a[(p, p)] += 1.0;
            a[(q, q)] += 1.0;
            a[(p, q)] -= 1.0;
            a[(q, p)] -= 1.0;
        }
    }
    for d in 0..n {
        a[(d, d)] += eps;
    }
    let chol = a
        .cholesky()
        .expect("the edge Laplacian plus a ridge is positive definite");
    let src0: Vec<Vector3<f64>> = rig.neutral[..n].iter().map(vec3).collect();
    let dst0: Vec<Vector3<f64>> = subject[..n].iter().map(vec3).collect();
    let inverse_frames: Vec<Matrix3<f64>> = tris
        .iter()
        .map(|t| {
            let [i, j, k] = t.map(|v| v as usize);
            frame(src0[i], src0[j], src0[k])
                .try_inverse()
                .unwrap_or_else(Matrix3::identity)
        })
        .collect();
    let mut deltas = Vec::with_capacity(rig.deltas.len());
    for delta in &rig.deltas {
        let src1: Vec<Vector3<f64>> = (0..n).map(|v| src0[v] + vec3(&delta[v])).collect();
        let mut rhs = vec![Vector3::zeros(); n];
        for (t, inv) in tris.iter().zip(&inverse_frames) {
            let [i, j, k] = t.map(|v| v as usize);
            let q = frame(src1[i], src1[j], src1[k]) * inv;
            for (p, o) in [(j, i), (k, i)] {
                let edge = q * (dst0[p] - dst0[o]);
                rhs[p] += edge;
                rhs[o] -= edge;
            }
        }
        for v in 0..n {
            rhs[v] += (dst0[v] + vec3(&delta[v])) * eps;
        }
        let mut moved = vec![[0f32; 3]; n];
        for axis in 0..3 {
            let b = DVector::from_iterator(n, rhs.iter().map(|r| r[axis]));
            let x = chol.solve(&b);
            for v in 0..n {
                moved[v][axis] = x[v] as f32;
            }
        }
        let full = super::rig::with_irises(&moved);
        let base = super::rig::with_irises(subject);
        deltas.push(
            full.iter()
                .zip(&base)
                .map(|(p, q)| [p[0] - q[0], p[1] - q[1], p[2] - q[2]])
                .collect(),
        );
    }
    Rig {
        neutral: super::rig::with_irises(subject),
        deltas,
        triangles: template.guarded_triangles(),
    }
}

/// Mean absolute difference of relative edge-length change between two deformations of the same
/// topology (`a0 → a1` against `b0 → b1`): 0 when both stretch every edge alike.
pub fn strain_error(
    template: &Template,
    a0: &[[f32; 3]],
    a1: &[[f32; 3]],
    b0: &[[f32; 3]],
    b1: &[[f32; 3]],
) -> f64 {
    let mut total = 0.0;
    let mut count = 0usize;
    let len = |p: &[[f32; 3]], i: usize, j: usize| (vec3(&p[i]) - vec3(&p[j])).norm();
    for t in &template.triangles {
        let [i, j, k] = t.map(|v| v as usize);
        for (p, q) in [(i, j), (j, k), (k, i)] {
            let sa = len(a1, p, q) / len(a0, p, q).max(1e-9) - 1.0;
            let sb = len(b1, p, q) / len(b0, p, q).max(1e-9) - 1.0;
            total += (sa - sb).abs();
            count += 1;
        }
    }
    total / count.max(1) as f64
}
