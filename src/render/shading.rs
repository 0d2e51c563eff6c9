//! The shading model of the renderer (paper Eq. 2): a Lambertian face with albedo ρ lit by
//! second-order spherical harmonics, `I = ρ · Σₖ lₖ Yₖ(n)` per colour channel, with the nine real
//! SH basis functions of a unit normal n (the Lambert kernel's band factors are absorbed into l).
//! This file is the single definition the CPU renderer and the WGSL shaders follow.

/// The nine real spherical-harmonic basis functions at a unit normal `n` (x, y, z), in the order
/// Y₀₀, Y₁₋₁, Y₁₀, Y₁₁, Y₂₋₂, Y₂₋₁, Y₂₀, Y₂₁, Y₂₂.
pub fn sh_basis(n: [f32; 3]) -> [f32; 9] {
    let [x, y, z] = n;
    [
        0.282_095,
        0.488_603 * y,
        0.488_603 * z,
        0.488_603 * x,
        1.092_548 * x * y,
        1.092_548 * y * z,
        0.315_392 * (3.0 * z * z - 1.0),
        1.092_548 * x * z,
        0.546_274 * (x * x - y * y),
    ]
}

/// Lighting: nine SH coefficients per colour channel (R, G, B).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lighting {
    /// `coefficients[c][k]`: channel c, basis function k.
    pub coefficients: [[f32; 9]; 3],
}

impl Lighting {
    /// Uniform light of intensity `level` (only the constant band).
    pub fn ambient(level: f32) -> Self {
        let mut coefficients = [[0.0; 9]; 3];
        for c in &mut coefficients {
            c[0] = level / 0.282_095;
        }
        Lighting { coefficients }
    }

    /// The shading (irradiance) of each channel at a unit normal.
    pub fn shading(&self, n: [f32; 3]) -> [f32; 3] {
        let y = sh_basis(n);
        // Summed in basis order, as `Iterator::sum` would (the hot loop of the compositor).
        std::array::from_fn(|c| {
            let l = &self.coefficients[c];
            let mut s = l[0] * y[0];
            for k in 1..9 {
                s += l[k] * y[k];
            }
            s
        })
    }

    /// The colour of a surface point: albedo times shading, per channel.
    pub fn shade(&self, albedo: [f32; 3], n: [f32; 3]) -> [f32; 3] {
        let s = self.shading(n);
        [albedo[0] * s[0], albedo[1] * s[1], albedo[2] * s[2]]
    }
}
