//! The small multilayer perceptrons of the paper's CycleGAN (§4): fully connected layers with ReLU
//! hidden activations and a sigmoid output, forward and backward passes, weights drawn from
//! N(0, σ²) with a seeded generator, and Adam.

use serde::{Deserialize, Serialize};

/// A seeded pseudo-random generator (SplitMix64), so training is reproducible.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// Uniform index below `n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }
}

/// One fully connected layer: `y = W x + b`, `W` row-major `outputs × inputs`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// Inputs.
    pub inputs: usize,
    /// Outputs.
    pub outputs: usize,
    /// Weights, row-major.
    pub weights: Vec<f32>,
    /// Biases.
    pub biases: Vec<f32>,
}

/// An MLP: ReLU after every layer but the last, sigmoid after the last.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Dense>,
    /// A residual generator (same input and output size): the input's logit is added before
    /// the output sigmoid, `y = σ(logit(x) + net(x))`, so a fresh network is the identity and
    /// training learns the change.
    #[serde(default)]
    pub residual: bool,
}

/// A residual network works on weights squeezed into [ε, 1 − ε], `u = ε + (1 − 2ε) x`, so every
/// logit is finite, and stretches its output back, `y = (σ − ε) / (1 − 2ε)` clamped to [0, 1]:
/// a weight the network leaves alone comes out exactly as it went in, zeros included.
pub const RESIDUAL_EPS: f32 = 0.02;

fn squeeze(x: f32) -> f32 {
    RESIDUAL_EPS + (1.0 - 2.0 * RESIDUAL_EPS) * x.clamp(0.0, 1.0)
}

fn logit(x: f32) -> f32 {
    let u = squeeze(x);
    (u / (1.0 - u)).ln()
}

/// d logit(squeeze(x)) / dx.
fn logit_slope(x: f32) -> f32 {
    let u = squeeze(x);
    (1.0 - 2.0 * RESIDUAL_EPS) / (u * (1.0 - u))
}

fn stretch(sig: f32) -> f32 {
    ((sig - RESIDUAL_EPS) / (1.0 - 2.0 * RESIDUAL_EPS)).clamp(0.0, 1.0)
}

/// What a forward pass keeps for the backward pass: every layer's input and pre-activation.
#[derive(Clone, Debug)]
pub struct Trace {
    inputs: Vec<Vec<f32>>,
    pre: Vec<Vec<f32>>,
    /// The network's output.
    pub output: Vec<f32>,
}

/// Gradients with the shape of an [`Mlp`]'s parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradient {
    /// Per layer: (weights, biases).
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
}

/// Dot product with eight independent partial sums, so the compiler can vectorise it.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl Mlp {
    /// `sizes` = [input, hidden…, output], weights N(0, `sigma`²), biases 0.
    pub fn new(sizes: &[usize], sigma: f64, rng: &mut Rng) -> Self {
        let layers = sizes
            .windows(2)
            .map(|w| Dense {
                inputs: w[0],
                outputs: w[1],
                weights: (0..w[0] * w[1])
                    .map(|_| (rng.normal() * sigma) as f32)
                    .collect(),
                biases: vec![0.0; w[1]],
            })
            .collect();
        Mlp {
            layers,
            residual: false,
        }
    }

    /// A residual generator (see [`Mlp::residual`]); `sizes` must start and end with the same
    /// size.
    pub fn new_residual(sizes: &[usize], sigma: f64, rng: &mut Rng) -> Self {
        assert_eq!(
            sizes.first(),
            sizes.last(),
            "a residual network keeps its size"
        );
        Mlp {
            residual: true,
            ..Mlp::new(sizes, sigma, rng)
        }
    }

    /// Input size.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Output size.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// The output for one input.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        self.trace(x).output
    }

    /// The forward pass, keeping what the backward pass needs.
    pub fn trace(&self, x: &[f32]) -> Trace {
        let mut inputs = Vec::with_capacity(self.layers.len());
        let mut pre = Vec::with_capacity(self.layers.len());
        let mut a = x.to_vec();
        let last = self.layers.len().saturating_sub(1);
        for (k, l) in self.layers.iter().enumerate() {
            let skip = |o: usize| {
                if self.residual && k == last {
                    logit(x[o])
                } else {
                    0.0
                }
            };
            let z: Vec<f32> = (0..l.outputs)
                .map(|o| {
                    let row = &l.weights[o * l.inputs..(o + 1) * l.inputs];
                    dot(row, &a) + l.biases[o] + skip(o)
                })
                .collect();
            inputs.push(a);
            a = if k == last && self.residual {
                z.iter().map(|&v| stretch(sigmoid(v))).collect()
            } else if k == last {
                z.iter().map(|&v| sigmoid(v)).collect()
            } else {
                z.iter().map(|&v| v.max(0.0)).collect()
            };
            pre.push(z);
        }
        Trace {
            inputs,
            pre,
            output: a,
        }
    }

    /// A zero gradient.
    pub fn zero_gradient(&self) -> Gradient {
        Gradient {
            layers: self
                .layers
                .iter()
                .map(|l| (vec![0.0; l.weights.len()], vec![0.0; l.biases.len()]))
                .collect(),
        }
    }

    /// Back-propagates `d_output` (the loss's gradient with respect to the output) through a
    /// traced pass, adding the parameter gradient to `grad`; returns the gradient with respect to
    /// the input.
    pub fn backward(&self, trace: &Trace, d_output: &[f32], grad: &mut Gradient) -> Vec<f32> {
        let last = self.layers.len() - 1;
        // Through the output sigmoid (and a residual network's stretch, flat where it clamps).
        let mut delta: Vec<f32> = trace
            .output
            .iter()
            .zip(d_output)
            .map(|(&y, &g)| {
                if !self.residual {
                    g * y * (1.0 - y)
                } else if y <= 0.0 || y >= 1.0 {
                    0.0
                } else {
                    let sig = squeeze(y);
                    g * sig * (1.0 - sig) / (1.0 - 2.0 * RESIDUAL_EPS)
                }
            })
            .collect();
        let at_output = delta.clone();
        for k in (0..self.layers.len()).rev() {
            let l = &self.layers[k];
            if k != last {
                for (d, &z) in delta.iter_mut().zip(&trace.pre[k]) {
                    if z <= 0.0 {
                        *d = 0.0;
                    }
                }
            }
            let input = &trace.inputs[k];
            let (gw, gb) = &mut grad.layers[k];
            let mut d_input = vec![0.0f32; l.inputs];
            for (o, &d) in delta.iter().enumerate() {
                if d == 0.0 {
                    continue;
                }
                gb[o] += d;
                let row = &l.weights[o * l.inputs..(o + 1) * l.inputs];
                let grow = &mut gw[o * l.inputs..(o + 1) * l.inputs];
                for (g, &x) in grow.iter_mut().zip(input) {
                    *g += d * x;
                }
                for (di, &w) in d_input.iter_mut().zip(row) {
                    *di += d * w;
                }
            }
            delta = d_input;
        }
        if self.residual {
            // The skip path: d logit(x) / dx.
            for ((d, &x), &o) in delta.iter_mut().zip(&trace.inputs[0]).zip(&at_output) {
                *d += o * logit_slope(x);
            }
        }
        delta
    }
}

/// Adam (Kingma & Ba) for one [`Mlp`].
#[derive(Clone, Debug)]
pub struct Adam {
    /// Learning rate.
    pub rate: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    m: Gradient,
    v: Gradient,
    step: i32,
}

impl Adam {
    /// Adam for `net` with learning rate `rate` and decays (β₁, β₂) = (0.5, 0.999), CycleGAN's.
    pub fn new(net: &Mlp, rate: f32) -> Self {
        Adam {
            rate,
            beta1: 0.5,
            beta2: 0.999,
            m: net.zero_gradient(),
            v: net.zero_gradient(),
            step: 0,
        }
    }

    /// Applies one step of `grad` (already averaged over the batch) to `net`.
    pub fn step(&mut self, net: &mut Mlp, grad: &Gradient) {
        self.step += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.step);
        let c2 = 1.0 - b2.powi(self.step);
        for (k, layer) in net.layers.iter_mut().enumerate() {
            let params = [&mut layer.weights, &mut layer.biases];
            let (gw, gb) = &grad.layers[k];
            let (mw, mb) = &mut self.m.layers[k];
            let (vw, vb) = &mut self.v.layers[k];
            for (p, (g, (m, v))) in params.into_iter().zip([(gw, (mw, vw)), (gb, (mb, vb))]) {
                for i in 0..p.len() {
                    m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                    v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                    p[i] -= self.rate * (m[i] / c1) / ((v[i] / c2).sqrt() + 1e-8);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backward_matches_finite_differences() {
        let mut rng = Rng::new(7);
        // Larger weights than the paper's N(0, 0.01) so every unit is active and the test sees
        // non-trivial gradients.
        check_gradients(Mlp::new(&[5, 7, 6, 3], 0.6, &mut rng), &mut rng);
        check_gradients(Mlp::new_residual(&[3, 7, 6, 3], 0.6, &mut rng), &mut rng);
    }

    fn check_gradients(net: Mlp, rng: &mut Rng) {
        let x: Vec<f32> = (0..net.inputs())
            .map(|_| 0.1 + 0.8 * rng.uniform() as f32)
            .collect();
        let target = [0.2f32, 0.9, 0.4];
        // Loss: ½ Σ (y − t)².
        let loss = |n: &Mlp, x: &[f32]| -> f64 {
            n.forward(x)
                .iter()
                .zip(&target)
                .map(|(y, t)| 0.5 * f64::from(y - t).powi(2))
                .sum()
        };
        let trace = net.trace(&x);
        let d_out: Vec<f32> = trace
            .output
            .iter()
            .zip(&target)
            .map(|(y, t)| y - t)
            .collect();
        let mut grad = net.zero_gradient();
        let d_x = net.backward(&trace, &d_out, &mut grad);
        let h = 1e-3f32;
        let mut checked = 0;
        for k in 0..net.layers.len() {
            for i in 0..net.layers[k].weights.len() {
                let (mut plus, mut minus) = (net.clone(), net.clone());
                plus.layers[k].weights[i] += h;
                minus.layers[k].weights[i] -= h;
                let fd = (loss(&plus, &x) - loss(&minus, &x)) / (2.0 * f64::from(h));
                let an = f64::from(grad.layers[k].0[i]);
                assert!(
                    (fd - an).abs() < 1e-4 + 1e-2 * fd.abs(),
                    "layer {k} w{i}: {fd} vs {an}"
                );
                checked += 1;
            }
            for i in 0..net.layers[k].biases.len() {
                let (mut plus, mut minus) = (net.clone(), net.clone());
                plus.layers[k].biases[i] += h;
                minus.layers[k].biases[i] -= h;
                let fd = (loss(&plus, &x) - loss(&minus, &x)) / (2.0 * f64::from(h));
                let an = f64::from(grad.layers[k].1[i]);
                assert!(
                    (fd - an).abs() < 1e-4 + 1e-2 * fd.abs(),
                    "layer {k} b{i}: {fd} vs {an}"
                );
            }
        }
        for i in 0..x.len() {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += h;
            xm[i] -= h;
            let fd = (loss(&net, &xp) - loss(&net, &xm)) / (2.0 * f64::from(h));
            assert!(
                (fd - f64::from(d_x[i])).abs() < 1e-4 + 1e-2 * fd.abs(),
                "input {i}"
            );
        }
        assert!(checked > 60);
    }

    #[test]
    fn a_residual_network_with_zero_weights_is_the_identity() {
        let mut net = Mlp::new_residual(&[4, 8, 4], 0.0, &mut Rng::new(2));
        let x = [0.0f32, 0.2, 0.7, 1.0];
        for (y, x) in net.forward(&x).iter().zip(x) {
            assert!((y - x).abs() < 1e-5, "{y} {x}");
        }
        // A push down at a zero weight stays exactly zero.
        net.layers[1].biases[0] = -1.0;
        assert_eq!(net.forward(&x)[0], 0.0);
    }

    #[test]
    fn adam_fits_a_small_regression() {
        let mut rng = Rng::new(3);
        let mut net = Mlp::new(&[2, 16, 1], 0.5, &mut rng);
        let mut adam = Adam::new(&net, 0.01);
        let f = |a: f32, b: f32| 0.2 + 0.6 * a * b;
        let data: Vec<([f32; 2], f32)> = (0..64)
            .map(|_| {
                let (a, b) = (rng.uniform() as f32, rng.uniform() as f32);
                ([a, b], f(a, b))
            })
            .collect();
        let mse = |n: &Mlp| {
            data.iter()
                .map(|(x, y)| (n.forward(x)[0] - y).powi(2))
                .sum::<f32>()
                / data.len() as f32
        };
        let before = mse(&net);
        for _ in 0..500 {
            let mut grad = net.zero_gradient();
            for (x, y) in &data {
                let t = net.trace(x);
                net.backward(&t, &[(t.output[0] - y) / data.len() as f32], &mut grad);
            }
            adam.step(&mut net, &grad);
        }
        let after = mse(&net);
        assert!(after < before / 20.0 && after < 1e-3, "{before} → {after}");
    }
}
