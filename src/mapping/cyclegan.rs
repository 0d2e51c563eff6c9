//! CycleGAN in blendshape-weight space (paper §4): generators G: X → Y and F: Y → X, discriminators
//! D_X and D_Y, trained on unpaired samples of two expression domains with the energy
//! `E_gan(G, D_Y) + E_gan(F, D_X) + λ · E_cyc` (non-saturating binary cross-entropy for the
//! adversarial terms, L1 for the cycle term, λ = 10).

use serde::{Deserialize, Serialize};

use super::mlp::{Adam, Gradient, Mlp, Rng};

/// Training settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainSettings {
    /// Units in each of the three hidden layers (the paper: 100).
    pub hidden: usize,
    /// Weight of the cycle-consistency term (the paper: 10).
    pub lambda: f32,
    /// Passes over the larger domain.
    pub epochs: usize,
    /// Samples per Adam step.
    pub batch: usize,
    /// Adam learning rate.
    pub rate: f32,
    /// Standard deviation of the initial weights (the paper: 0.01).
    pub init_sigma: f64,
    /// Random seed (initialisation and sample order).
    pub seed: u64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            hidden: 100,
            lambda: 10.0,
            epochs: 200,
            batch: 16,
            rate: 2e-4,
            init_sigma: 0.01,
            seed: 1,
        }
    }
}

/// The four trained networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleGan {
    /// X → Y.
    pub g: Mlp,
    /// Y → X.
    pub f: Mlp,
    /// Real-X score.
    pub d_x: Mlp,
    /// Real-Y score.
    pub d_y: Mlp,
}

/// Mean losses of one epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpochLosses {
    /// Adversarial loss of both generators.
    pub generators: f32,
    /// Both discriminators.
    pub discriminators: f32,
    /// L1 cycle error per weight.
    pub cycle: f32,
}

fn bce_grad(p: f32, real: bool) -> (f32, f32) {
    // Loss −log p (real) or −log(1 − p) (fake), and its derivative with respect to p.
    let p = p.clamp(1e-6, 1.0 - 1e-6);
    if real {
        (-p.ln(), -1.0 / p)
    } else {
        (-(1.0 - p).ln(), 1.0 / (1.0 - p))
    }
}

fn scale(g: &mut Gradient, s: f32) {
    for (w, b) in &mut g.layers {
        w.iter_mut().chain(b.iter_mut()).for_each(|v| *v *= s);
    }
}

/// Generator-side gradients of one sample through `gen` (source → target), the target-domain
/// discriminator `disc` and the other generator `back` (cycle): adds to `g_gen` and `g_back`,
/// returns (adversarial loss, cycle L1 per weight).
#[allow(clippy::too_many_arguments)]
fn generator_sample(
    gen_net: &Mlp,
    back: &Mlp,
    disc: &Mlp,
    x: &[f32],
    lambda: f32,
    g_gen: &mut Gradient,
    g_back: &mut Gradient,
    scratch: &mut Gradient,
) -> (f32, f32) {
    let forward = gen_net.trace(x);
    let judged = disc.trace(&forward.output);
    let (adv, d_p) = bce_grad(judged.output[0], true);
    let mut d_fake = disc.backward(&judged, &[d_p], scratch);
    let cycle = back.trace(&forward.output);
    let n = x.len() as f32;
    let d_rec: Vec<f32> = cycle
        .output
        .iter()
        .zip(x)
        .map(|(r, v)| lambda * (r - v).signum() / n)
        .collect();
    let l1 = cycle
        .output
        .iter()
        .zip(x)
        .map(|(r, v)| (r - v).abs())
        .sum::<f32>()
        / n;
    let d_mid = back.backward(&cycle, &d_rec, g_back);
    for (a, b) in d_fake.iter_mut().zip(&d_mid) {
        *a += b;
    }
    gen_net.backward(&forward, &d_fake, g_gen);
    (adv, l1)
}

impl CycleGan {
    /// Fresh networks for `d` blendshape weights.
    pub fn new(d: usize, settings: &TrainSettings, rng: &mut Rng) -> Self {
        let h = settings.hidden;
        let s = settings.init_sigma;
        CycleGan {
            g: Mlp::new(&[d, h, h, h, d], s, rng),
            f: Mlp::new(&[d, h, h, h, d], s, rng),
            d_x: Mlp::new(&[d, h, h, h, 1], s, rng),
            d_y: Mlp::new(&[d, h, h, h, 1], s, rng),
        }
    }

    /// Trains on unpaired samples `xs` (domain X) and `ys` (domain Y); `progress` gets (epoch,
    /// losses) after each epoch.
    pub fn train(
        xs: &[Vec<f32>],
        ys: &[Vec<f32>],
        settings: &TrainSettings,
        progress: &mut dyn FnMut(usize, EpochLosses),
    ) -> Option<Self> {
        let d = xs.first()?.len();
        if ys.is_empty() || xs.iter().chain(ys).any(|v| v.len() != d) {
            return None;
        }
        let mut rng = Rng::new(settings.seed);
        let mut net = CycleGan::new(d, settings, &mut rng);
        let mut opt = [
            Adam::new(&net.g, settings.rate),
            Adam::new(&net.f, settings.rate),
            Adam::new(&net.d_x, settings.rate),
            Adam::new(&net.d_y, settings.rate),
        ];
        let steps = xs.len().max(ys.len()).div_ceil(settings.batch.max(1));
        for epoch in 0..settings.epochs {
            let mut losses = EpochLosses::default();
            for _ in 0..steps {
                let batch: Vec<(&[f32], &[f32])> = (0..settings.batch.max(1))
                    .map(|_| (&xs[rng.below(xs.len())][..], &ys[rng.below(ys.len())][..]))
                    .collect();
                let inv = 1.0 / batch.len() as f32;
                // Generators.
                let (mut gg, mut gf) = (net.g.zero_gradient(), net.f.zero_gradient());
                let mut scratch_y = net.d_y.zero_gradient();
                let mut scratch_x = net.d_x.zero_gradient();
                for (x, y) in &batch {
                    let (a1, c1) = generator_sample(
                        &net.g,
                        &net.f,
                        &net.d_y,
                        x,
                        settings.lambda,
                        &mut gg,
                        &mut gf,
                        &mut scratch_y,
                    );
                    let (a2, c2) = generator_sample(
                        &net.f,
                        &net.g,
                        &net.d_x,
                        y,
                        settings.lambda,
                        &mut gf,
                        &mut gg,
                        &mut scratch_x,
                    );
                    losses.generators += (a1 + a2) * inv / steps as f32;
                    losses.cycle += (c1 + c2) * 0.5 * inv / steps as f32;
                }
                scale(&mut gg, inv);
                scale(&mut gf, inv);
                opt[0].step(&mut net.g, &gg);
                opt[1].step(&mut net.f, &gf);
                // Discriminators: real samples toward 1, generated ones toward 0.
                let (mut gdx, mut gdy) = (net.d_x.zero_gradient(), net.d_y.zero_gradient());
                for (x, y) in &batch {
                    let fake_y = net.g.forward(x);
                    let fake_x = net.f.forward(y);
                    for (on_y, sample, real) in [
                        (true, &y[..], true),
                        (true, &fake_y[..], false),
                        (false, &x[..], true),
                        (false, &fake_x[..], false),
                    ] {
                        let (disc, grad) = if on_y {
                            (&net.d_y, &mut gdy)
                        } else {
                            (&net.d_x, &mut gdx)
                        };
                        let t = disc.trace(sample);
                        let (l, dp) = bce_grad(t.output[0], real);
                        disc.backward(&t, &[0.5 * dp], grad);
                        losses.discriminators += 0.5 * l * inv / steps as f32;
                    }
                }
                scale(&mut gdx, inv);
                scale(&mut gdy, inv);
                opt[2].step(&mut net.d_x, &gdx);
                opt[3].step(&mut net.d_y, &gdy);
            }
            progress(epoch, losses);
        }
        Some(net)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Neutral-like samples: small random weights; the "smiling" domain raises dims 0 and 1.
    fn domains(rng: &mut Rng, n: usize) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
        let sample = |rng: &mut Rng, smile: bool| -> Vec<f32> {
            (0..6)
                .map(|k| {
                    let base = 0.1 + 0.15 * rng.uniform() as f32;
                    if smile && k < 2 {
                        base + 0.5 + 0.1 * rng.uniform() as f32
                    } else {
                        base
                    }
                })
                .collect()
        };
        (
            (0..n).map(|_| sample(rng, false)).collect(),
            (0..n).map(|_| sample(rng, true)).collect(),
        )
    }

    #[test]
    fn learns_to_map_between_two_domains_and_back() {
        let mut rng = Rng::new(11);
        let (xs, ys) = domains(&mut rng, 256);
        let settings = TrainSettings {
            hidden: 32,
            epochs: 60,
            rate: 2e-3,
            init_sigma: 0.1,
            ..TrainSettings::default()
        };
        let mut last = EpochLosses::default();
        let net = CycleGan::train(&xs, &ys, &settings, &mut |_, l| last = l).unwrap();
        let (held_x, held_y) = domains(&mut Rng::new(99), 100);
        let mapped: Vec<Vec<f32>> = held_x.iter().map(|x| net.g.forward(x)).collect();
        let mean = |v: &[Vec<f32>], k: usize| v.iter().map(|s| s[k]).sum::<f32>() / v.len() as f32;
        let rise0 = mean(&mapped, 0) - mean(&held_x, 0);
        let rise5 = mean(&mapped, 5) - mean(&held_x, 5);
        let cycle: f32 = held_x
            .iter()
            .map(|x| {
                let back = net.f.forward(&net.g.forward(x));
                back.iter().zip(x).map(|(a, b)| (a - b).abs()).sum::<f32>() / x.len() as f32
            })
            .sum::<f32>()
            / held_x.len() as f32;
        // The target discriminator takes the mapped samples for real ones.
        let score =
            |v: &[Vec<f32>]| v.iter().map(|s| net.d_y.forward(s)[0]).sum::<f32>() / v.len() as f32;
        let (fake, real) = (score(&mapped), score(&held_y));
        eprintln!(
            "rise dim 0 {rise0:.3}, dim 5 {rise5:.3}, held-out cycle L1 {cycle:.4}, \
             D_Y mapped {fake:.3} real {real:.3}, last {last:?}"
        );
        assert!(
            (fake - real).abs() < 0.15,
            "D_Y: mapped {fake} vs real {real}"
        );
        assert!(rise0 > 0.3, "the mapped samples should smile: {rise0}");
        assert!(
            rise5.abs() < 0.1,
            "an untouched weight should stay: {rise5}"
        );
        assert!(cycle < 0.05, "cycle error {cycle}");
    }
}
