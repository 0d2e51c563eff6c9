//! MediaPipe's canonical face mesh, decoded from the bundled
//! `geometry_pipeline_metadata_landmarks.binarypb` (protobuf wire format, read by hand).
//!
//! Units are centimetres; y up, z toward the camera, +x the subject's left. Vertex `i` is face
//! landmark `i`.

/// The bundled protobuf (see `assets/face/NOTICE`).
pub const BINARYPB: &[u8] =
    include_bytes!("../../assets/face/geometry_pipeline_metadata_landmarks.binarypb");

/// Recorded sha256 of [`BINARYPB`].
pub const BINARYPB_SHA256: &str =
    "bdbcda96dfcb7da883da124aaa2c55dee49770d934f0fcc71747f8c21bdc75b4";

/// The canonical mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct CanonicalMesh {
    /// 468 vertex positions in cm.
    pub positions: Vec<[f32; 3]>,
    /// 468 texture coordinates (u, v), v pointing down the texture (not flipped).
    pub uvs: Vec<[f32; 2]>,
    /// 898 triangles (vertex indices), covering the mouth and eye openings.
    pub triangles: Vec<[u32; 3]>,
    /// The weighted landmarks MediaPipe uses to separate head pose from expression.
    pub procrustes_basis: Vec<(usize, f32)>,
}

/// A protobuf wire-format reader over a byte slice.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(data: &'a [u8]) -> Self {
        Reader { data, pos: 0 }
    }

    fn done(&self) -> bool {
        self.pos >= self.data.len()
    }

    fn varint(&mut self) -> Result<u64, String> {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.data.get(self.pos).ok_or("truncated varint")?;
            self.pos += 1;
            value |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err("varint too long".into())
    }

    fn bytes(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or("truncated field")?;
        let out = &self.data[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn f32(&mut self) -> Result<f32, String> {
        let b = self.bytes(4)?;
        Ok(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// Next (field number, wire type).
    fn key(&mut self) -> Result<(u64, u64), String> {
        let k = self.varint()?;
        Ok((k >> 3, k & 7))
    }

    fn skip(&mut self, wire: u64) -> Result<(), String> {
        match wire {
            0 => self.varint().map(|_| ()),
            1 => self.bytes(8).map(|_| ()),
            2 => {
                let n = self.varint()? as usize;
                self.bytes(n).map(|_| ())
            }
            5 => self.bytes(4).map(|_| ()),
            w => Err(format!("unsupported wire type {w}")),
        }
    }

    fn message(&mut self) -> Result<Reader<'a>, String> {
        let n = self.varint()? as usize;
        Ok(Reader::new(self.bytes(n)?))
    }
}

impl CanonicalMesh {
    /// Decodes the bundled mesh.
    pub fn bundled() -> Self {
        Self::decode(BINARYPB).expect("the bundled canonical mesh decodes")
    }

    /// Decodes a `GeometryPipelineMetadata` protobuf.
    pub fn decode(data: &[u8]) -> Result<Self, String> {
        let mut floats: Vec<f32> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut basis = Vec::new();
        let mut top = Reader::new(data);
        while !top.done() {
            match top.key()? {
                (1, 2) => {
                    let mut mesh = top.message()?;
                    while !mesh.done() {
                        match mesh.key()? {
                            (3, 2) => {
                                let mut packed = mesh.message()?;
                                while !packed.done() {
                                    floats.push(packed.f32()?);
                                }
                            }
                            (3, 5) => floats.push(mesh.f32()?),
                            (4, 2) => {
                                let mut packed = mesh.message()?;
                                while !packed.done() {
                                    indices.push(packed.varint()? as u32);
                                }
                            }
                            (4, 0) => indices.push(mesh.varint()? as u32),
                            (_, wire) => mesh.skip(wire)?,
                        }
                    }
                }
                (2, 2) => {
                    let mut entry = top.message()?;
                    let (mut id, mut weight) = (None, None);
                    while !entry.done() {
                        match entry.key()? {
                            (1, 0) => id = Some(entry.varint()? as usize),
                            (2, 5) => weight = Some(entry.f32()?),
                            (_, wire) => entry.skip(wire)?,
                        }
                    }
                    basis.push((id.ok_or("basis entry without id")?, weight.unwrap_or(0.0)));
                }
                (_, wire) => top.skip(wire)?,
            }
        }
        if !floats.len().is_multiple_of(5) || !indices.len().is_multiple_of(3) {
            return Err("vertex or index buffer of the wrong length".into());
        }
        let n = floats.len() / 5;
        if indices.iter().any(|&i| i as usize >= n) || basis.iter().any(|&(i, _)| i >= n) {
            return Err("index out of range".into());
        }
        Ok(CanonicalMesh {
            positions: floats.chunks_exact(5).map(|v| [v[0], v[1], v[2]]).collect(),
            uvs: floats.chunks_exact(5).map(|v| [v[3], v[4]]).collect(),
            triangles: indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect(),
            procrustes_basis: basis,
        })
    }
}
