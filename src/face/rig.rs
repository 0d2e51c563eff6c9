//! The ARKit-named delta-blendshape rig on the canonical mesh:
//! `M(v) = B0 + Σ v_k (B_k − B0)`, 0 ≤ v_k ≤ 1 (the paper's delta formulation, d = 52).
//!
//! The deltas are ICT-FaceKit's scanned expressions transferred onto the mesh by
//! [`super::ict`] and bundled as `assets/face/ict_rig.bin`; iris points (468–477) are rebuilt
//! from the lid contours of each shape.

use super::blendshapes;
use super::topology::{self, Template};

/// The 52 blendshape names: MediaPipe's 51 ARKit outputs in its order, then tongueOut.
pub const ARKIT: [&str; 52] = {
    let mut names = ["tongueOut"; 52];
    let mut i = 0;
    while i < 51 {
        names[i] = blendshapes::NAMES[i + 1];
        i += 1;
    }
    names
};

/// Shapes that carry no geometry on this mesh but keep their slots: gaze comes from the irises
/// (and is the same in source and target), and there is no tongue.
pub const NO_GEOMETRY: [&str; 9] = [
    "eyeLookDownLeft",
    "eyeLookDownRight",
    "eyeLookInLeft",
    "eyeLookInRight",
    "eyeLookOutLeft",
    "eyeLookOutRight",
    "eyeLookUpLeft",
    "eyeLookUpRight",
    "tongueOut",
];

/// The shapes with geometry in [`ARKIT`] order, a left/right pair as one group (both indices).
pub fn mirror_groups() -> Vec<Vec<usize>> {
    let mut groups = Vec::new();
    for (k, name) in ARKIT.iter().enumerate() {
        if NO_GEOMETRY.contains(name) || name.ends_with("Right") {
            continue;
        }
        let mut group = vec![k];
        if let Some(right) = name
            .strip_suffix("Left")
            .and_then(|b| index(&format!("{b}Right")))
        {
            group.push(right);
        }
        groups.push(group);
    }
    groups
}

/// Index of a blendshape name in [`ARKIT`].
pub fn index(name: &str) -> Option<usize> {
    ARKIT.iter().position(|n| *n == name)
}

/// The ARKit slots a shape name drives: its own, or for a name without a side (`mouthSmile`)
/// both sides' (a cue of the read-back).
pub fn slots(shape: &str) -> Vec<usize> {
    match index(shape) {
        Some(k) => vec![k],
        None => ["Left", "Right"]
            .iter()
            .filter_map(|side| index(&format!("{shape}{side}")))
            .collect(),
    }
}

/// The rig: neutral B0 (478 points: 468 mesh vertices and 10 iris points) and 52 deltas.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The neutral shape, cm.
    pub neutral: Vec<[f32; 3]>,
    /// `deltas[k][i]` = B_k − B0 at point `i`.
    pub deltas: Vec<Vec<[f32; 3]>>,
    /// The template's triangles the fold guard of [`Rig::shape`] watches
    /// ([`Template::guarded_triangles`]).
    pub triangles: Vec<[u32; 3]>,
}

/// The bundled rig: ICT-FaceKit's expressions on the canonical mesh (`assets/face/NOTICE`).
pub const ICT_RIG: &[u8] = include_bytes!("../../assets/face/ict_rig.bin");

/// Recorded sha256 of [`ICT_RIG`].
pub const ICT_RIG_SHA256: &str = "d5f5f344d639ecc21ffb178f0fac4c413720cb485c5846051b122a8a2f953b65";

/// Rounds of local relaxation [`Rig::shape`] tries on a folded patch before it scales the
/// whole combination.
const RELAX_ROUNDS: usize = 24;

/// Magic bytes of the rig file.
const RIG_MAGIC: &[u8; 8] = b"MSRIG\x001\n";
/// Centimetres per stored unit: deltas are i16 multiples of 2 µm (range ±6.5 cm).
const RIG_QUANTUM: f32 = 2e-4;

/// The rig file: `RIG_MAGIC`, u32 vertex count, u32 shape count, then per shape its name (u8
/// length + UTF-8) and `vertices × 3` little-endian i16 in units of [`RIG_QUANTUM`] cm, in
/// [`ARKIT`] order.
pub fn encode_deltas(deltas: &[Vec<[f32; 3]>]) -> Result<Vec<u8>, String> {
    if deltas.len() != ARKIT.len() {
        return Err(format!("{} shapes, expected {}", deltas.len(), ARKIT.len()));
    }
    let vertices = deltas[0].len();
    let mut out = RIG_MAGIC.to_vec();
    out.extend((vertices as u32).to_le_bytes());
    out.extend((deltas.len() as u32).to_le_bytes());
    for (name, d) in ARKIT.iter().zip(deltas) {
        if d.len() != vertices {
            return Err(format!("{name}: {} vertices, expected {vertices}", d.len()));
        }
        out.push(name.len() as u8);
        out.extend(name.as_bytes());
        for c in d.iter().flatten() {
            let q = (c / RIG_QUANTUM).round();
            if !(f32::from(i16::MIN)..=f32::from(i16::MAX)).contains(&q) {
                return Err(format!("{name}: a delta of {c} cm does not fit the file"));
            }
            out.extend((q as i16).to_le_bytes());
        }
    }
    Ok(out)
}

/// Reads a rig file written by [`encode_deltas`]: 52 × vertices deltas in cm.
pub fn decode_deltas(bytes: &[u8]) -> Result<Vec<Vec<[f32; 3]>>, String> {
    let body = bytes
        .strip_prefix(RIG_MAGIC.as_slice())
        .ok_or("not a moodshift rig file")?;
    let word = |at: usize| -> Result<usize, String> {
        body.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| "rig file truncated".to_string())
    };
    let (vertices, count) = (word(0)?, word(4)?);
    if count != ARKIT.len() {
        return Err(format!(
            "rig file holds {count} shapes, expected {}",
            ARKIT.len()
        ));
    }
    let mut pos = 8;
    let mut deltas = Vec::with_capacity(count);
    for expected in ARKIT {
        let len = *body.get(pos).ok_or("rig file truncated")? as usize;
        let name = body
            .get(pos + 1..pos + 1 + len)
            .ok_or("rig file truncated")?;
        if name != expected.as_bytes() {
            return Err(format!("rig file: expected shape {expected}"));
        }
        pos += 1 + len;
        let data = body
            .get(pos..pos + vertices * 6)
            .ok_or("rig file truncated")?;
        pos += vertices * 6;
        let value =
            |i: usize| f32::from(i16::from_le_bytes([data[2 * i], data[2 * i + 1]])) * RIG_QUANTUM;
        deltas.push(
            (0..vertices)
                .map(|v| [value(3 * v), value(3 * v + 1), value(3 * v + 2)])
                .collect(),
        );
    }
    if pos != body.len() {
        return Err("rig file has trailing bytes".into());
    }
    Ok(deltas)
}

/// Smallest cosine between a triangle's normal and its neutral normal that [`Rig::shape`]
/// accepts before it scales a combination back.
pub const FOLD_GUARD_COS: f32 = 0.05;

/// The (unnormalised) normal of triangle `t` of `p`.
pub fn triangle_normal(p: &[[f32; 3]], t: [u32; 3]) -> [f32; 3] {
    let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

impl Rig {
    /// Smallest cosine between any triangle's normal in `shape` and in the neutral.
    pub fn worst_normal_cosine(&self, shape: &[[f32; 3]]) -> f32 {
        self.triangles
            .iter()
            .map(|&t| {
                let (a, b) = (triangle_normal(&self.neutral, t), triangle_normal(shape, t));
                let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                let len = |n: [f32; 3]| (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                dot / (len(a) * len(b)).max(1e-20)
            })
            .fold(f32::MAX, f32::min)
    }

    /// The shape for a weight vector (weights outside [0, 1] are clamped): the linear blend
    /// `B0 + Σ v_k (B_k − B0)`, except where it would turn a triangle more than ~87° from its
    /// neutral orientation (two large shapes pulling one patch apart, e.g. a frown and a press at
    /// the lip corner, or lowered brows over a raised lid): there the folded patch is relaxed
    /// toward the neutral's local shape (each of its vertices put where its neighbours' mean
    /// plus its neutral offset from them says), growing ring by ring, so the rest of the face
    /// keeps the full expression. Should that not untangle it, the whole combination is scaled
    /// toward the neutral by the largest factor that keeps every triangle (docs/RIG.md).
    pub fn shape(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let mut p = self.linear_shape(weights);
        if self.triangles.is_empty() || self.worst_normal_cosine(&p) > FOLD_GUARD_COS {
            return p;
        }
        let neighbours = self.neighbours();
        let mut area = std::collections::BTreeSet::new();
        for round in 0..RELAX_ROUNDS {
            let folded = self.folded_vertices(&p);
            if folded.is_empty() {
                return p;
            }
            area.extend(folded);
            if round % 4 == 3 {
                let ring: Vec<usize> = area
                    .iter()
                    .flat_map(|&v: &usize| neighbours[v].iter().copied())
                    .collect();
                area.extend(ring);
            }
            let moved: Vec<(usize, [f32; 3])> = area
                .iter()
                .map(|&v| {
                    let n = &neighbours[v];
                    let k = n.len().max(1) as f32;
                    (
                        v,
                        std::array::from_fn(|a| {
                            let mean = n.iter().map(|&u| p[u][a]).sum::<f32>() / k;
                            let rest = n.iter().map(|&u| self.neutral[u][a]).sum::<f32>() / k;
                            mean + self.neutral[v][a] - rest
                        }),
                    )
                })
                .collect();
            for (v, q) in moved {
                p[v] = q;
            }
        }
        if self.worst_normal_cosine(&p) > FOLD_GUARD_COS {
            return p;
        }
        let scaled =
            |t: f32| -> Vec<f32> { weights.iter().map(|w| w.clamp(0.0, 1.0) * t).collect() };
        let (mut good, mut bad) = (0.0f32, 1.0f32);
        for _ in 0..12 {
            let mid = (good + bad) / 2.0;
            if self.worst_normal_cosine(&self.linear_shape(&scaled(mid))) > FOLD_GUARD_COS {
                good = mid;
            } else {
                bad = mid;
            }
        }
        self.linear_shape(&scaled(good))
    }

    /// Vertices of the triangles that `shape` turns to a normal cosine of [`FOLD_GUARD_COS`] or
    /// less against the neutral.
    fn folded_vertices(&self, shape: &[[f32; 3]]) -> Vec<usize> {
        self.triangles
            .iter()
            .filter(|&&t| {
                let (a, b) = (triangle_normal(&self.neutral, t), triangle_normal(shape, t));
                let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
                let len = |n: [f32; 3]| (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                dot <= FOLD_GUARD_COS * len(a) * len(b)
            })
            .flat_map(|t| t.map(|v| v as usize))
            .collect()
    }

    /// Each mesh vertex's neighbours over the rig's triangles.
    fn neighbours(&self) -> Vec<Vec<usize>> {
        let mut n: Vec<std::collections::BTreeSet<usize>> =
            vec![Default::default(); self.neutral.len()];
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                n[a].insert(b);
                n[b].insert(a);
            }
        }
        n.into_iter().map(|s| s.into_iter().collect()).collect()
    }

    /// The plain linear blend `B0 + Σ v_k (B_k − B0)` (weights clamped to [0, 1]), without the
    /// fold guard of [`Rig::shape`].
    pub fn linear_shape(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let mut out = self.neutral.clone();
        for (k, &w) in weights.iter().enumerate().take(self.deltas.len()) {
            let w = w.clamp(0.0, 1.0);
            if w == 0.0 {
                continue;
            }
            for (o, d) in out.iter_mut().zip(&self.deltas[k]) {
                o[0] += w * d[0];
                o[1] += w * d[1];
                o[2] += w * d[2];
            }
        }
        out
    }

    /// Largest displacement of shape `k`, cm.
    pub fn magnitude(&self, k: usize) -> f32 {
        self.deltas[k]
            .iter()
            .map(|d| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
            .fold(0.0, f32::max)
    }

    /// The generic rig adapted to a subject's neutral (468 vertices, cm) by deformation transfer.
    pub fn for_subject(template: &Template, subject: &[[f32; 3]]) -> Self {
        super::transfer::transfer(template, &Self::canonical(template), subject)
    }

    /// The rig on the canonical mesh: ICT-FaceKit's scanned expressions transferred onto it
    /// (`assets/face/ict_rig.bin`, docs/RIG.md).
    pub fn canonical(template: &Template) -> Self {
        let deltas = decode_deltas(ICT_RIG).expect("the bundled rig asset decodes");
        Self::from_deltas(template, &deltas)
    }

    /// A rig from 52 × 468 mesh deltas on the template's mesh; the iris points of every shape
    /// are rebuilt from its lid contours.
    pub fn from_deltas(template: &Template, mesh_deltas: &[Vec<[f32; 3]>]) -> Self {
        let mesh = &template.mesh.positions;
        let neutral = with_irises(mesh);
        let deltas = mesh_deltas
            .iter()
            .map(|d| {
                let shape: Vec<[f32; 3]> = mesh
                    .iter()
                    .zip(d)
                    .map(|(p, d)| [p[0] + d[0], p[1] + d[1], p[2] + d[2]])
                    .collect();
                with_irises(&shape)
                    .iter()
                    .zip(&neutral)
                    .map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
                    .collect()
            })
            .collect();
        Rig {
            neutral,
            deltas,
            triangles: template.guarded_triangles(),
        }
    }
}

/// Appends the 10 iris points to 468 mesh vertices: per eye the centroid of its lid contour
/// raised 0.2 cm, then ±0.6 cm in x and ±min(0.6, half the lid gap) in y, in MediaPipe's order
/// (centre, +x, +y, −x, −y); 468–472 the subject's right eye.
pub fn with_irises(mesh: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let mut out = mesh[..468].to_vec();
    for (left, top, bottom) in [(false, 159, 145), (true, 386, 374)] {
        let ring = topology::eye_ring(left);
        let n = ring.len() as f32;
        let mut c = [0f32; 3];
        for &v in &ring {
            for a in 0..3 {
                c[a] += mesh[v][a] / n;
            }
        }
        c[2] += 0.2;
        let half_gap = ((mesh[top][1] - mesh[bottom][1]) / 2.0).clamp(0.0, 0.6);
        out.push(c);
        out.push([c[0] + 0.6, c[1], c[2]]);
        out.push([c[0], c[1] + half_gap, c[2]]);
        out.push([c[0] - 0.6, c[1], c[2]]);
        out.push([c[0], c[1] - half_gap, c[2]]);
    }
    out
}
