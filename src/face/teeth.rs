//! The teeth rows, gums and tongue of ICT-FaceKit (MIT) placed behind the canonical face's lips:
//! the mouth interior the compositor synthesises when a clip never shows its own
//! (`composite::interior`).
//!
//! The upper teeth and gum are rigid with the head; the lower ones and the tongue follow the jaw
//! shapes (`jawOpen`, `jawLeft`, `jawRight`, `jawForward`) with ICT's own jaw motion, at the
//! rig's weight scale.
//! Built from the kit by [`super::ict::transfer`] and bundled as `assets/face/ict_teeth.bin`.

use super::rig;

/// The bundled teeth (`assets/face/NOTICE`).
pub const ICT_TEETH: &[u8] = include_bytes!("../../assets/face/ict_teeth.bin");

/// Recorded sha256 of [`ICT_TEETH`].
pub const ICT_TEETH_SHA256: &str =
    "6dd3f2522055293f2d54b87eaf964cbcd3bb3606948fed6979aac143113da177";

/// Magic bytes of the teeth file.
const MAGIC: &[u8; 8] = b"MSTEETH2";

/// Centimetres per stored delta unit (i16, 2 µm).
const QUANTUM: f32 = 2e-4;

/// Half the width of the two upper central incisors on the canonical face, cm.
const INCISOR_HALF_WIDTH: f32 = 0.4;

/// The shapes that move the lower teeth.
pub const JAW_SHAPES: [&str; 4] = ["jawOpen", "jawLeft", "jawRight", "jawForward"];

/// Both teeth rows with their gums, and the tongue, on the canonical face.
#[derive(Clone, Debug, PartialEq)]
pub struct Teeth {
    /// Vertex positions at the canonical neutral (model frame, cm).
    pub positions: Vec<[f32; 3]>,
    /// Whether each vertex is a tooth's (enamel) or soft tissue (gum, tongue).
    pub enamel: Vec<bool>,
    /// Triangles (vertex ids).
    pub triangles: Vec<[u32; 3]>,
    /// Per [`JAW_SHAPES`] entry: each vertex's delta at weight 1 (zero on the upper row), cm.
    pub jaw: Vec<Vec<[f32; 3]>>,
}

impl Teeth {
    /// The bundled teeth.
    pub fn bundled() -> Self {
        Self::decode(ICT_TEETH).expect("the bundled teeth file is valid")
    }

    /// The file: [`MAGIC`], u32 vertices, u32 triangles, u32 jaw shapes; positions as f32 × 3;
    /// one u8 per vertex (1: enamel); triangles as u16 × 3; per jaw shape its name (u8 length + UTF-8) and i16 × 3 deltas in
    /// [`QUANTUM`] units. Little-endian.
    pub fn encode(&self) -> Result<Vec<u8>, String> {
        let n = self.positions.len();
        if n > usize::from(u16::MAX) {
            return Err(format!("{n} teeth vertices do not fit u16 indices"));
        }
        let mut out = MAGIC.to_vec();
        for count in [n, self.triangles.len(), self.jaw.len()] {
            out.extend((count as u32).to_le_bytes());
        }
        if self.enamel.len() != n {
            return Err(format!(
                "{} enamel flags for {n} vertices",
                self.enamel.len()
            ));
        }
        for c in self.positions.iter().flatten() {
            out.extend(c.to_le_bytes());
        }
        out.extend(self.enamel.iter().map(|&e| u8::from(e)));
        for i in self.triangles.iter().flatten() {
            out.extend((*i as u16).to_le_bytes());
        }
        for (name, d) in JAW_SHAPES.iter().zip(&self.jaw) {
            if d.len() != n {
                return Err(format!("{name}: {} deltas for {n} vertices", d.len()));
            }
            out.push(name.len() as u8);
            out.extend(name.as_bytes());
            for c in d.iter().flatten() {
                let q = (c / QUANTUM).round();
                if !(f32::from(i16::MIN)..=f32::from(i16::MAX)).contains(&q) {
                    return Err(format!("{name}: a delta of {c} cm does not fit the file"));
                }
                out.extend((q as i16).to_le_bytes());
            }
        }
        Ok(out)
    }

    /// Reads a file written by [`Teeth::encode`].
    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let mut at = 0usize;
        let mut take = |len: usize| -> Result<&[u8], String> {
            let s = bytes
                .get(at..at + len)
                .ok_or("the teeth file is truncated")?;
            at += len;
            Ok(s)
        };
        if take(8)? != MAGIC {
            return Err("not a moodshift teeth file".into());
        }
        let mut word = || -> Result<usize, String> {
            Ok(u32::from_le_bytes(take(4)?.try_into().expect("4 bytes")) as usize)
        };
        let (n, t, s) = (word()?, word()?, word()?);
        if s != JAW_SHAPES.len() {
            return Err(format!("{s} jaw shapes, expected {}", JAW_SHAPES.len()));
        }
        let f32_at =
            |b: &[u8], i: usize| f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap());
        let raw = take(12 * n)?;
        let positions = (0..n)
            .map(|v| std::array::from_fn(|k| f32_at(raw, 3 * v + k)))
            .collect();
        let enamel = take(n)?.iter().map(|&b| b == 1).collect();
        let raw = take(6 * t)?;
        let u16_at = |i: usize| u32::from(u16::from_le_bytes([raw[2 * i], raw[2 * i + 1]]));
        let triangles: Vec<[u32; 3]> = (0..t)
            .map(|k| std::array::from_fn(|j| u16_at(3 * k + j)))
            .collect();
        if triangles.iter().flatten().any(|&i| i as usize >= n) {
            return Err("a teeth triangle refers to a missing vertex".into());
        }
        let mut jaw = Vec::with_capacity(s);
        for expected in JAW_SHAPES {
            let len = usize::from(take(1)?[0]);
            if take(len)? != expected.as_bytes() {
                return Err(format!(
                    "the teeth file's jaw shapes are not {JAW_SHAPES:?}"
                ));
            }
            let raw = take(6 * n)?;
            let q =
                |i: usize| f32::from(i16::from_le_bytes([raw[2 * i], raw[2 * i + 1]])) * QUANTUM;
            jaw.push(
                (0..n)
                    .map(|v| std::array::from_fn(|k| q(3 * v + k)))
                    .collect(),
            );
        }
        if at != bytes.len() {
            return Err("the teeth file has trailing bytes".into());
        }
        Ok(Teeth {
            positions,
            enamel,
            triangles,
            jaw,
        })
    }

    /// The teeth with the jaw at `weights` (ARKit order).
    pub fn shape(&self, weights: &[f32]) -> Vec<[f32; 3]> {
        let mut p = self.positions.clone();
        for (name, d) in JAW_SHAPES.iter().zip(&self.jaw) {
            let w = rig::index(name)
                .and_then(|k| weights.get(k))
                .copied()
                .unwrap_or(0.0);
            if w == 0.0 {
                continue;
            }
            for (q, d) in p.iter_mut().zip(d) {
                for k in 0..3 {
                    q[k] += w * d[k];
                }
            }
        }
        p
    }

    /// The upper central incisors' cutting edge on the midline (model frame, cm): the lowest
    /// point of the upper row's enamel within [`INCISOR_HALF_WIDTH`] of the midline, at x = 0.
    /// The upper row is rigid with the head, so this point is too.
    pub fn upper_edge(&self) -> [f32; 3] {
        let upper = |i: usize| self.jaw.iter().all(|d| d[i].iter().all(|c| c.abs() < 1e-4));
        let lowest = self
            .positions
            .iter()
            .enumerate()
            .filter(|&(i, p)| self.enamel[i] && p[0].abs() < INCISOR_HALF_WIDTH && upper(i))
            .map(|(_, p)| *p)
            .min_by(|a, b| a[1].total_cmp(&b[1]))
            .unwrap_or([0.0; 3]);
        [0.0, lowest[1], lowest[2]]
    }

    /// The teeth placed in a subject's head: moved with the nose base (the skull's part nearest
    /// the upper teeth, which lips, smiles and jaw never move) from the canonical neutral
    /// `canonical` to the subject's neutral `subject` (468 vertices each) and scaled by the
    /// distance between the outer eye corners.
    pub fn fitted(&self, canonical: &[[f32; 3]], subject: &[[f32; 3]]) -> Self {
        use super::topology::{NOSE_BASE, OUTER_EYE_CORNERS};
        let centre = |p: &[[f32; 3]]| -> [f32; 3] {
            std::array::from_fn(|k| {
                NOSE_BASE.iter().map(|&i| p[i][k]).sum::<f32>() / NOSE_BASE.len() as f32
            })
        };
        let span = |p: &[[f32; 3]]| {
            let (a, b) = (p[OUTER_EYE_CORNERS.0], p[OUTER_EYE_CORNERS.1]);
            (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()
        };
        let (c0, c1) = (centre(canonical), centre(subject));
        let s = (span(subject) / span(canonical).max(1e-3)).clamp(0.7, 1.4);
        Teeth {
            positions: self
                .positions
                .iter()
                .map(|p| std::array::from_fn(|k| c1[k] + s * (p[k] - c0[k])))
                .collect(),
            enamel: self.enamel.clone(),
            triangles: self.triangles.clone(),
            jaw: self
                .jaw
                .iter()
                .map(|d| d.iter().map(|v| v.map(|c| c * s)).collect())
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bundled_teeth_sit_behind_the_lips_and_the_lower_row_follows_the_jaw() {
        assert_eq!(crate::track::asset_sha256(ICT_TEETH), ICT_TEETH_SHA256);
        let teeth = Teeth::bundled();
        assert_eq!(Teeth::decode(&teeth.encode().unwrap()).unwrap(), teeth);
        let template = crate::face::Template::bundled();
        let face = &template.mesh.positions;
        // Behind the inner lips (vertices 13, 14), between the mouth corners.
        let lip_z = face[13][2].min(face[14][2]);
        let front = teeth
            .positions
            .iter()
            .map(|p| p[2])
            .fold(f32::MIN, f32::max);
        assert!(
            front < lip_z && front > lip_z - 1.2,
            "front {front}, lips {lip_z}"
        );
        // The front teeth show between the mouth corners; the molars reach back under the cheeks.
        let corner = 0.5 * (face[308][0] - face[78][0]).abs();
        let enamel: Vec<&[f32; 3]> = teeth
            .positions
            .iter()
            .zip(&teeth.enamel)
            .filter_map(|(p, &e)| e.then_some(p))
            .collect();
        assert!(enamel.len() > 1000 && enamel.len() + 1000 < teeth.positions.len());
        let front_tooth = enamel.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
        let front_x = enamel
            .iter()
            .filter(|p| p[2] > front_tooth - 0.3)
            .map(|p| p[0].abs())
            .fold(0.0, f32::max);
        let widest = enamel.iter().map(|p| p[0].abs()).fold(0.0, f32::max);
        assert!(
            front_x < corner,
            "front teeth to x = ±{front_x}, corners ±{corner}"
        );
        assert!(
            widest < corner + 1.2,
            "molars to ±{widest}, corners ±{corner}"
        );
        // jawOpen = 1 drops the lower row by centimetres and leaves the upper row.
        let mut w = [0.0f32; 52];
        w[rig::index("jawOpen").unwrap()] = 1.0;
        let open = teeth.shape(&w);
        let drops: Vec<f32> = teeth
            .positions
            .iter()
            .zip(&open)
            .map(|(a, b)| a[1] - b[1])
            .collect();
        let moved = drops.iter().filter(|&&d| d > 1.0).count();
        let still = drops.iter().filter(|&&d| d.abs() < 1e-3).count();
        assert!(moved > teeth.positions.len() / 4, "{moved}");
        assert!(still > teeth.positions.len() / 4, "{still}");
    }

    #[test]
    fn the_upper_incisor_edge_shows_just_below_the_upper_lip() {
        let teeth = Teeth::bundled();
        let face = &crate::face::Template::bundled().mesh.positions;
        let edge = teeth.upper_edge();
        // Between the inner lips' midpoints (13 upper, 14 lower) of the slightly parted
        // canonical mouth, nearer the upper lip, and a few millimetres behind them.
        assert!(
            edge[1] < face[13][1] && edge[1] > face[14][1],
            "edge {edge:?}, lips {:?} {:?}",
            face[13],
            face[14]
        );
        assert!(face[13][1] - edge[1] < 0.5 * (face[13][1] - face[14][1]));
        assert!(
            edge[2] < face[13][2] && edge[2] > face[13][2] - 0.8,
            "{edge:?}"
        );
        // Rigid with the head: the jaw does not move it.
        let mut w = [0.0f32; 52];
        w[rig::index("jawOpen").unwrap()] = 1.0;
        let open = Teeth {
            positions: teeth.shape(&w),
            ..teeth.clone()
        };
        assert_eq!(open.upper_edge(), edge);
    }
}
