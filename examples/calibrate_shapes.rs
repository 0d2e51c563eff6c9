//! Developer tool: calibrates mouth shapes of the rig against MediaPipe's blendshape network.
//!
//! Each calibrated shape is a biharmonic deformation driven by handles on the lips and the skin
//! around them (`assets/face/calibrated_shapes.json`). Starting from the rig's hand-built shape,
//! the handles' x/y displacements are moved by Adam on a finite-difference gradient of
//!
//!   ln s(1) + 0.5 ln s(0.5) − 20 Σ_k max(0, rise_k − rise + 0.05)² − folds − 0.5 |q − q0|²
//!
//! where s(w) is the network's score for the shape's own output at weight w, rise_k the rise of
//! output k over the neutral at weight 1 and "folds" penalises triangles whose normal turns more
//! than 70° from the neutral's, alone, with every other shape at 1 or in 32 random mixes of all
//! shapes (the others as the rig has them now, so the order of NAME... matters; docs/RIG.md gives
//! the one used). A left/right pair is calibrated together (the right shape is the
//! mirror of the left), a symmetric shape with mirrored handles. Usage:
//!
//!   cargo run --release --example calibrate_shapes -- [--iterations N] NAME...
//!
//! and it rewrites the named entries of `assets/face/calibrated_shapes.json`.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use moodshift::face::blendshapes::BlendshapeNet;
use moodshift::face::calibrated::{self, Calibrated, Handle};
use moodshift::face::check;
use moodshift::face::deform::Deformer;
use moodshift::face::rig::{self, ARKIT, Rig};
use moodshift::face::topology::{self, Template};
use nalgebra::Vector3;

const ANCHORS: [usize; 4] = [1, 4, 6, 168];
const RADIUS: f64 = 3.5;
const STEP_CM: f64 = 0.02;

/// The handle vertices of the mouth shapes: the lip contours and two rings of skin around them.
fn handle_vertices(template: &Template) -> Vec<usize> {
    let lips: std::collections::BTreeSet<usize> = topology::OUTER_LIP_UPPER
        .iter()
        .chain(&topology::OUTER_LIP_LOWER)
        .chain(&topology::INNER_LIP_UPPER)
        .chain(&topology::INNER_LIP_LOWER)
        .copied()
        .collect();
    let region = template.grow(&lips, 2);
    region
        .into_iter()
        .filter(|v| !ANCHORS.contains(v))
        .collect()
}

struct Problem {
    net: BlendshapeNet,
    rig: Rig,
    triangles: Vec<[u32; 3]>,
    neutral_normals: Vec<Vector3<f64>>,
    /// Per handle its scalar biharmonic field over the 468 vertices.
    fields: Vec<Vec<f64>>,
    handles: Vec<usize>,
    mirror: Vec<usize>,
    /// Target shapes: (ARKIT index, mirrored?) — each uses the same parameters.
    targets: Vec<(usize, bool)>,
    symmetric: bool,
    base: [f32; 52],
    /// Sum of every other shape's delta (468 vertices): the "all shapes at 1" mesh is the neutral
    /// plus this plus the calibrated shape(s).
    others: Vec<Vector3<f64>>,
    /// Random mixes of all shapes: the other shapes' part (468 vertices) and the weight of each
    /// target.
    mixes: Vec<(Vec<Vector3<f64>>, Vec<f64>)>,
}

impl Problem {
    /// Handle displacements for one target from the parameters (x, y, z per handle).
    fn displacements(&self, q: &[Vector3<f64>], mirrored: bool) -> Vec<Vector3<f64>> {
        let mut h = vec![Vector3::zeros(); self.handles.len()];
        let slot: BTreeMap<usize, usize> = self
            .handles
            .iter()
            .enumerate()
            .map(|(k, &v)| (v, k))
            .collect();
        for (k, &v) in self.handles.iter().enumerate() {
            let d = q[k];
            if mirrored {
                let m = slot[&self.mirror[v]];
                h[m] += Vector3::new(-d.x, d.y, d.z);
            } else {
                h[k] += d;
            }
        }
        if self.symmetric {
            // The parameters hold the left half; the right half is their mirror.
            let left = h.clone();
            for (k, &v) in self.handles.iter().enumerate() {
                let m = slot[&self.mirror[v]];
                if m != k {
                    h[m] = Vector3::new(-left[k].x, left[k].y, left[k].z);
                } else {
                    h[k].x = 0.0;
                }
            }
        }
        h
    }

    fn mesh(&self, q: &[Vector3<f64>], mirrored: bool, w: f64) -> Vec<[f32; 3]> {
        let h = self.displacements(q, mirrored);
        let n = self.rig.neutral.len().min(468);
        let mut out: Vec<[f32; 3]> = self.rig.neutral[..n].to_vec();
        for (field, d) in self.fields.iter().zip(&h) {
            if d.norm() == 0.0 {
                continue;
            }
            for (o, &f) in out.iter_mut().zip(field) {
                o[0] += (w * f * d.x) as f32;
                o[1] += (w * f * d.y) as f32;
                o[2] += (w * f * d.z) as f32;
            }
        }
        rig::with_irises(&out)
    }

    /// The mesh with every shape at weight 1, the calibrated ones from `q`.
    fn all_at_one(&self, q: &[Vector3<f64>]) -> Vec<[f32; 3]> {
        let mut out: Vec<[f32; 3]> = self.rig.neutral[..468]
            .iter()
            .zip(&self.others)
            .map(|(p, o)| [p[0] + o.x as f32, p[1] + o.y as f32, p[2] + o.z as f32])
            .collect();
        for &(_, mirrored) in &self.targets {
            let h = self.displacements(q, mirrored);
            for (field, d) in self.fields.iter().zip(&h) {
                if d.norm() == 0.0 {
                    continue;
                }
                for (o, &f) in out.iter_mut().zip(field) {
                    o[0] += (f * d.x) as f32;
                    o[1] += (f * d.y) as f32;
                    o[2] += (f * d.z) as f32;
                }
            }
        }
        out
    }

    /// The displacement field (468 vertices) of each target at weight 1.
    fn target_fields(&self, q: &[Vector3<f64>]) -> Vec<Vec<Vector3<f64>>> {
        self.targets
            .iter()
            .map(|&(_, mirrored)| {
                let h = self.displacements(q, mirrored);
                let mut out = vec![Vector3::zeros(); 468];
                for (field, d) in self.fields.iter().zip(&h) {
                    if d.norm() == 0.0 {
                        continue;
                    }
                    for (o, &f) in out.iter_mut().zip(field) {
                        *o += d * f;
                    }
                }
                out
            })
            .collect()
    }

    /// Fold penalty over the random mixes.
    fn mix_penalty(&self, q: &[Vector3<f64>]) -> f64 {
        let fields = self.target_fields(q);
        self.mixes
            .iter()
            .map(|(base, weights)| {
                let mesh: Vec<[f32; 3]> = (0..468)
                    .map(|i| {
                        let mut p = base[i];
                        for (f, w) in fields.iter().zip(weights) {
                            p += f[i] * *w;
                        }
                        let n = self.rig.neutral[i];
                        [n[0] + p.x as f32, n[1] + p.y as f32, n[2] + p.z as f32]
                    })
                    .collect();
                self.fold_penalty(&mesh, 0.15)
            })
            .sum()
    }

    fn scores(&self, mesh: &[[f32; 3]]) -> [f32; 52] {
        let raw = self
            .net
            .scores_for_landmarks(&check::frontal_pixels(mesh))
            .expect("network runs");
        check::reindex(&raw)
    }

    fn fold_penalty(&self, mesh: &[[f32; 3]], threshold: f64) -> f64 {
        let mut pen = 0.0;
        for (t, n0) in self.triangles.iter().zip(&self.neutral_normals) {
            let c = normal(mesh, *t).normalize().dot(n0);
            if c < threshold {
                pen += 200.0 * (threshold - c).powi(2);
            }
        }
        pen
    }

    fn objective(&self, q: &[Vector3<f64>], q0: &[Vector3<f64>]) -> f64 {
        let mut f = 0.0;
        for &(k, mirrored) in &self.targets {
            let full = self.mesh(q, mirrored, 1.0);
            let half = self.mesh(q, mirrored, 0.5);
            let s1 = self.scores(&full);
            let s5 = self.scores(&half);
            let own = f64::from(s1[k] - self.base[k]);
            f += f64::from(s1[k].max(1e-6)).ln() + 0.5 * f64::from(s5[k].max(1e-6)).ln();
            for (j, (&s, &b)) in s1.iter().zip(&self.base).enumerate() {
                let over = f64::from(s - b) - own + 0.05;
                if j != k && over > 0.0 {
                    f -= 20.0 * over * over;
                }
            }
            f -= self.fold_penalty(&full, 0.35);
        }
        f -= self.fold_penalty(&self.all_at_one(q), 0.25);
        f -= self.mix_penalty(q);
        let drift: f64 = q.iter().zip(q0).map(|(a, b)| (a - b).norm_squared()).sum();
        f - 0.5 * drift
    }

    fn report(&self, q: &[Vector3<f64>]) -> String {
        let mut parts = Vec::new();
        for &(k, mirrored) in &self.targets {
            let s1 = self.scores(&self.mesh(q, mirrored, 1.0));
            let own = s1[k] - self.base[k];
            let (top, rise) = (0..52)
                .filter(|&j| j != k)
                .map(|j| (j, s1[j] - self.base[j]))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((k, 0.0));
            parts.push(format!(
                "{} {:.3} (next {} {:+.3})",
                ARKIT[k], own, ARKIT[top], rise
            ));
        }
        parts.join(" | ")
    }
}

fn normal(p: &[[f32; 3]], t: [u32; 3]) -> Vector3<f64> {
    let g = |i: u32| {
        let v = p[i as usize];
        Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
    };
    let (a, b, c) = (g(t[0]), g(t[1]), g(t[2]));
    (b - a).cross(&(c - a))
}

fn main() -> Result<()> {
    let mut iterations = 150usize;
    let mut names = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--iterations" {
            iterations = args.next().context("--iterations N")?.parse()?;
        } else {
            names.push(a);
        }
    }
    let template = Template::bundled();
    let deformer = Deformer::new(&template, &template.mesh.positions);
    let handles = handle_vertices(&template);
    let mirror: Vec<usize> = (0..468).map(|i| calibrated::mirror(&deformer, i)).collect();
    eprintln!("{} handles; building their fields", handles.len());
    let fields: Vec<Vec<f64>> = handles
        .iter()
        .map(|&h| {
            let unit: BTreeMap<usize, Vector3<f64>> = handles
                .iter()
                .map(|&o| (o, Vector3::new(if o == h { 1.0 } else { 0.0 }, 0.0, 0.0)))
                .collect();
            deformer
                .biharmonic(&unit, &ANCHORS, RADIUS)
                .iter()
                .map(|d| d.x)
                .collect()
        })
        .collect();
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/face/calibrated_shapes.json"
    );
    let mut table: BTreeMap<String, Calibrated> =
        serde_json::from_str(&std::fs::read_to_string(path)?)?;
    // Start from the hand-built rig (without earlier calibrations) so a rerun reproduces a run.
    let rig = Rig::hand_built(&template);
    // Every shape as the rig has it now: calibrated (including entries made earlier in this run)
    // or hand-built.
    let current = |table: &BTreeMap<String, Calibrated>, j: usize| -> Vec<Vector3<f64>> {
        calibrated::build(table, ARKIT[j], &deformer).unwrap_or_else(|| {
            rig.deltas[j][..468]
                .iter()
                .map(|d| Vector3::new(f64::from(d[0]), f64::from(d[1]), f64::from(d[2])))
                .collect()
        })
    };
    let base = check::scores(&net, &rig, &[0.0; 52]).map_err(anyhow::Error::msg)?;
    let neutral_normals: Vec<Vector3<f64>> = template
        .triangles
        .iter()
        .map(|&t| normal(&rig.neutral, t).normalize())
        .collect();
    for name in names {
        let k = rig::index(&name).with_context(|| format!("unknown shape {name}"))?;
        let pair = name.ends_with("Left");
        let mut targets = vec![(k, false)];
        if pair {
            let right = rig::index(&name.replace("Left", "Right")).context("no mirror")?;
            targets.push((right, true));
        }
        let symmetric = !pair;
        // Initial handle values: the hand-built shape's displacement at each handle.
        let q0: Vec<Vector3<f64>> = handles
            .iter()
            .map(|&h| {
                let d = rig.deltas[k][h];
                Vector3::new(f64::from(d[0]), f64::from(d[1]), f64::from(d[2]))
            })
            .collect();
        let mut others = vec![Vector3::zeros(); 468];
        let other_ids: Vec<usize> = (0..52)
            .filter(|j| targets.iter().all(|t| t.0 != *j))
            .collect();
        let other_fields: Vec<Vec<Vector3<f64>>> =
            other_ids.iter().map(|&j| current(&table, j)).collect();
        for field in &other_fields {
            for (o, d) in others.iter_mut().zip(field) {
                *o += d;
            }
        }
        // 32 random mixes of every shape in [0, 1] (a seed of our own, not the test's).
        let mut state = 0x5eed_1234_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mixes: Vec<(Vec<Vector3<f64>>, Vec<f64>)> = (0..32)
            .map(|_| {
                let mut base = vec![Vector3::zeros(); 468];
                for field in &other_fields {
                    let w = uniform();
                    for (b, d) in base.iter_mut().zip(field) {
                        *b += d * w;
                    }
                }
                (base, targets.iter().map(|_| uniform()).collect())
            })
            .collect();
        let problem = Problem {
            net: net.clone(),
            rig: rig.clone(),
            triangles: template.triangles.clone(),
            neutral_normals: neutral_normals.clone(),
            fields: fields.clone(),
            handles: handles.clone(),
            mirror: mirror.clone(),
            targets,
            symmetric,
            base,
            others,
            mixes,
        };
        // Parameters: x and y of every handle (symmetric shapes: of the left half and midline).
        let free: Vec<usize> = (0..handles.len())
            .filter(|&i| !symmetric || deformer.positions[handles[i]].x >= -1e-3)
            .collect();
        let mut q = q0.clone();
        let (mut m, mut v) = (vec![0.0; free.len() * 2], vec![0.0; free.len() * 2]);
        let (lr, b1, b2) = (0.01, 0.9, 0.999);
        eprintln!("{name}: start {}", problem.report(&q));
        let mut best = (problem.objective(&q, &q0), q.clone());
        for it in 1..=iterations {
            let f = problem.objective(&q, &q0);
            if f > best.0 {
                best = (f, q.clone());
            }
            let grads: Vec<f64> = {
                use rayon::prelude::*;
                (0..free.len() * 2)
                    .into_par_iter()
                    .map(|p| {
                        let mut qq = q.clone();
                        qq[free[p / 2]][p % 2] += STEP_CM;
                        (problem.objective(&qq, &q0) - f) / STEP_CM
                    })
                    .collect()
            };
            for (p, g) in grads.iter().enumerate() {
                m[p] = b1 * m[p] + (1.0 - b1) * g;
                v[p] = b2 * v[p] + (1.0 - b2) * g * g;
                let mh = m[p] / (1.0 - b1.powi(it as i32));
                let vh = v[p] / (1.0 - b2.powi(it as i32));
                let c = &mut q[free[p / 2]][p % 2];
                *c = (*c + lr * mh / (vh.sqrt() + 1e-8)).clamp(-0.9, 0.9);
            }
            if it % 25 == 0 {
                eprintln!("{name} {it}: f {f:.3} {}", problem.report(&q));
            }
        }
        let q = best.1;
        eprintln!("{name}: best f {:.3} {}", best.0, problem.report(&q));
        let h = problem.displacements(&q, false);
        let entry = Calibrated {
            anchors: ANCHORS.to_vec(),
            radius: RADIUS,
            handles: handles
                .iter()
                .zip(&h)
                .map(|(&vertex, d)| Handle {
                    vertex,
                    move_cm: [round(d.x), round(d.y), round(d.z)],
                })
                .collect(),
        };
        table.insert(name.clone(), entry);
        std::fs::write(path, serde_json::to_string_pretty(&table)? + "\n")?;
    }
    Ok(())
}

fn round(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}
