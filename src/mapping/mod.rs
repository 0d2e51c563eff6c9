//! Expression mapping in blendshape space (paper §4): the CycleGAN's small MLPs ([`mlp`]), its
//! training ([`cyclegan`]), model files ([`model`]), the emotion prototypes the bundled models
//! learn from ([`prototypes`]), relaying through neutral and source-expression detection
//! ([`models`]), training data ([`training`], [`dataset`]) and the linear baseline of Eq. 7.

pub mod cyclegan;
pub mod dataset;
pub mod mlp;
pub mod model;
pub mod models;
pub mod posed;
pub mod prototypes;
pub mod training;

pub use crate::project::expression::Expression;
pub use model::{ExpressionModel, ModelError};
pub use models::{Detection, ModelSet, Route};

/// The paper's linear baseline (Eq. 7): `y = x − X̄ + Ȳ`, with the domain means X̄ and Ȳ; the
/// result is clamped to the blendshape range [0, 1].
pub fn linear_map(x: &[f32], source_mean: &[f32], target_mean: &[f32]) -> Vec<f32> {
    x.iter()
        .zip(source_mean.iter().zip(target_mean))
        .map(|(v, (s, t))| (v - s + t).clamp(0.0, 1.0))
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn linear_baseline_is_eq_7() {
        // Binary fractions, so the arithmetic is exact; the last value is clamped from 1.125.
        let x = [0.125f32, 0.5, 0.875, 0.0625];
        let xm = [0.25f32; 4];
        let ym = [0.375f32, 0.125, 0.5, 0.125];
        assert_eq!(super::linear_map(&x, &xm, &ym), vec![0.25, 0.375, 1.0, 0.0]);
    }
}
