//! Expression model files: one trained CycleGAN between two expression domains with everything
//! needed to use and audit it — domain names, blendshape names, training settings, a summary of
//! the training data and the final losses — in a small versioned file: a text line naming the
//! format, one line of JSON (the header), then the weights as little-endian `f32`, checked by
//! the SHA-256 the header records.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::face::rig::{self, ARKIT};

use super::Expression;
use super::cyclegan::{CycleGan, EpochLosses, Samples, TrainSettings};
use super::mlp::{Dense, Mlp};

/// The first word of every model file.
pub const MAGIC: &str = "moodshift-expression-model";
/// The file format this build writes and reads.
pub const FORMAT: u32 = 1;

/// Why a model could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a model file, or a damaged one.
    #[error("{path}: not a usable moodshift expression model: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Written by a newer moodshift.
    #[error(
        "{path}: model format {found} was written by a newer moodshift (this one reads {FORMAT})"
    )]
    NewerFormat {
        /// The file.
        path: PathBuf,
        /// Its format.
        found: u32,
    },
}

/// What the model was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// Where the samples came from, in words.
    pub source: String,
    /// The projects, videos or prototype descriptions used.
    pub items: Vec<String>,
    /// Samples of the source domain.
    pub from_samples: usize,
    /// Samples of the target domain.
    pub to_samples: usize,
    /// Mean weights of the source domain (X̄ of Eq. 7).
    pub from_mean: Vec<f32>,
    /// Mean weights of the target domain (Ȳ).
    pub to_mean: Vec<f32>,
}

impl DataSummary {
    /// A summary of the samples `xs` (source) and `ys` (target).
    pub fn of(source: String, items: Vec<String>, xs: &[Vec<f32>], ys: &[Vec<f32>]) -> Self {
        DataSummary {
            source,
            items,
            from_samples: xs.len(),
            to_samples: ys.len(),
            from_mean: mean(xs),
            to_mean: mean(ys),
        }
    }
}

/// The per-weight mean of samples.
pub fn mean(samples: &[Vec<f32>]) -> Vec<f32> {
    let d = samples.first().map_or(0, Vec::len);
    let mut m = vec![0.0f64; d];
    for s in samples {
        for (a, &v) in m.iter_mut().zip(s) {
            *a += f64::from(v);
        }
    }
    m.iter()
        .map(|a| (a / samples.len().max(1) as f64) as f32)
        .collect()
}

/// What a model is trained on: frames (52 weights each) of the source and target domains, of
/// further expressions for the discriminators to reject, and held-out frames of both domains to
/// measure the mapping on, with its summary.
#[derive(Clone, Debug)]
pub struct TrainData {
    /// Source-domain frames.
    pub xs: Vec<Vec<f32>>,
    /// Target-domain frames.
    pub ys: Vec<Vec<f32>>,
    /// Frames of other expressions.
    pub others: Vec<Vec<f32>>,
    /// Held-out source-domain frames.
    pub held_x: Vec<Vec<f32>>,
    /// Held-out target-domain frames.
    pub held_y: Vec<Vec<f32>>,
    /// What they are.
    pub summary: DataSummary,
}

/// Final losses, as recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FinalLosses {
    /// Adversarial loss of both generators.
    pub generators: f32,
    /// Both discriminators.
    pub discriminators: f32,
    /// L1 cycle error per weight.
    pub cycle: f32,
    /// Held-out distance of the last epoch, when there were held-out samples.
    #[serde(default)]
    pub held_out: Option<f32>,
}

impl From<EpochLosses> for FinalLosses {
    fn from(l: EpochLosses) -> Self {
        FinalLosses {
            generators: l.generators,
            discriminators: l.discriminators,
            cycle: l.cycle,
            held_out: l.held_out,
        }
    }
}

/// A trained mapping between two expression domains: G maps `from` → `to`, F back; D_X scores
/// `from`-like weights, D_Y `to`-like ones.
#[derive(Clone, Debug, PartialEq)]
pub struct ExpressionModel {
    /// Source domain (X).
    pub from: Expression,
    /// Target domain (Y).
    pub to: Expression,
    /// Names of the input/output weights, in order.
    pub blendshapes: Vec<String>,
    /// How it was trained.
    pub settings: TrainSettings,
    /// What it was trained on.
    pub data: DataSummary,
    /// The last epoch's losses.
    pub losses: FinalLosses,
    /// The networks.
    pub net: CycleGan,
    /// Where each of `blendshapes` sits in the 52 [`ARKIT`] weights (looked up once).
    slots: Vec<usize>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    from: Expression,
    to: Expression,
    blendshapes: Vec<String>,
    settings: TrainSettings,
    data: DataSummary,
    losses: FinalLosses,
    /// Layer sizes of G, F, D_X, D_Y (input first).
    layers: [Vec<usize>; 4],
    /// Whether G and F add their input's logit before the output sigmoid.
    residual_generators: bool,
    weights_sha256: String,
}

fn sizes(net: &Mlp) -> Vec<usize> {
    let mut s = vec![net.inputs()];
    s.extend(net.layers.iter().map(|l| l.outputs));
    s
}

impl ExpressionModel {
    /// Trains a `from` → `to` model on `data`, learning the [`mapped_blendshapes`]; `progress`
    /// gets (epoch, losses). `None` when either domain has no samples.
    pub fn train(
        from: Expression,
        to: Expression,
        data: &TrainData,
        settings: &TrainSettings,
        progress: &mut dyn FnMut(usize, EpochLosses),
    ) -> Option<Self> {
        let blendshapes = mapped_blendshapes();
        let slots: Vec<usize> = blendshapes.iter().filter_map(|n| rig::index(n)).collect();
        let pick = |v: &[Vec<f32>]| -> Vec<Vec<f32>> {
            v.iter()
                .map(|s| slots.iter().map(|&k| s[k]).collect())
                .collect()
        };
        let mut last = EpochLosses::default();
        let (xs, ys, others) = (pick(&data.xs), pick(&data.ys), pick(&data.others));
        let (held_x, held_y) = (pick(&data.held_x), pick(&data.held_y));
        let samples = Samples {
            xs: &xs,
            ys: &ys,
            others: &others,
            held_x: &held_x,
            held_y: &held_y,
        };
        let net = CycleGan::train(samples, settings, &mut |e, l| {
            last = l;
            progress(e, l);
        })?;
        Some(ExpressionModel {
            from,
            to,
            blendshapes,
            settings: *settings,
            data: data.summary.clone(),
            losses: last.into(),
            net,
            slots,
        })
    }

    fn nets(&self) -> [&Mlp; 4] {
        [&self.net.g, &self.net.f, &self.net.d_x, &self.net.d_y]
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut weights = Vec::new();
        for net in self.nets() {
            for l in &net.layers {
                for v in l.weights.iter().chain(&l.biases) {
                    weights.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        let header = Header {
            from: self.from,
            to: self.to,
            blendshapes: self.blendshapes.clone(),
            settings: self.settings,
            data: self.data.clone(),
            losses: self.losses,
            layers: self.nets().map(sizes),
            residual_generators: self.net.g.residual,
            weights_sha256: hex(&Sha256::digest(&weights)),
        };
        let json = serde_json::to_string(&header).expect("the header serialises");
        let mut out = format!("{MAGIC} {FORMAT}\n{json}\n").into_bytes();
        out.extend_from_slice(&weights);
        out
    }

    /// Parses a model file's bytes; `path` names it in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, ModelError> {
        let bad = |reason: String| ModelError::Malformed {
            path: path.to_path_buf(),
            reason,
        };
        let line_end = |from: usize| {
            bytes[from..]
                .iter()
                .position(|&b| b == b'\n')
                .map(|p| from + p)
        };
        let first = line_end(0).ok_or_else(|| bad("no header line".into()))?;
        let magic = std::str::from_utf8(&bytes[..first]).map_err(|_| bad("no header".into()))?;
        let format = magic
            .strip_prefix(MAGIC)
            .and_then(|r| r.trim().parse::<u32>().ok())
            .ok_or_else(|| bad(format!("it does not start with `{MAGIC}`")))?;
        if format > FORMAT {
            return Err(ModelError::NewerFormat {
                path: path.to_path_buf(),
                found: format,
            });
        }
        let second = line_end(first + 1).ok_or_else(|| bad("the header is cut off".into()))?;
        let header: Header = serde_json::from_slice(&bytes[first + 1..second])
            .map_err(|e| bad(format!("header: {e}")))?;
        let weights = &bytes[second + 1..];
        if hex(&Sha256::digest(weights)) != header.weights_sha256 {
            return Err(bad(
                "the weights do not match the header's SHA-256 (damaged or truncated)".into(),
            ));
        }
        let slots = header
            .blendshapes
            .iter()
            .map(|n| rig::index(n).ok_or_else(|| bad(format!("unknown blendshape `{n}`"))))
            .collect::<Result<Vec<usize>, _>>()?;
        let d = header.blendshapes.len();
        let want_io = [(d, d), (d, d), (d, 1), (d, 1)];
        let mut values = weights
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
        let mut nets = Vec::with_capacity(4);
        for (layers, (inputs, outputs)) in header.layers.iter().zip(want_io) {
            if layers.len() < 2 || layers[0] != inputs || layers[layers.len() - 1] != outputs {
                return Err(bad(format!(
                    "layer sizes {layers:?} do not fit {d} blendshapes"
                )));
            }
            let mut dense = Vec::new();
            for w in layers.windows(2) {
                let mut take = |n: usize| -> Result<Vec<f32>, ModelError> {
                    let v: Vec<f32> = values.by_ref().take(n).collect();
                    (v.len() == n)
                        .then_some(v)
                        .ok_or_else(|| bad("fewer weights than the layers need".into()))
                };
                dense.push(Dense {
                    inputs: w[0],
                    outputs: w[1],
                    weights: take(w[0] * w[1])?,
                    biases: take(w[1])?,
                });
            }
            nets.push(Mlp {
                layers: dense,
                residual: inputs == outputs && header.residual_generators,
            });
        }
        if values.next().is_some() || !weights.len().is_multiple_of(4) {
            return Err(bad("more weights than the layers need".into()));
        }
        let mut nets = nets.into_iter();
        let mut next = || nets.next().expect("four networks");
        Ok(ExpressionModel {
            from: header.from,
            to: header.to,
            blendshapes: header.blendshapes,
            settings: header.settings,
            data: header.data,
            losses: header.losses,
            net: CycleGan {
                g: next(),
                f: next(),
                d_x: next(),
                d_y: next(),
            },
            slots,
        })
    }

    /// Reads a model file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Writes the model atomically: a temporary file beside `path`, flushed, then renamed into
    /// place, so an interrupted save never leaves a partial model under the final name.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Io {
            path: path.to_path_buf(),
            source,
        };
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let mut temp = tempfile::Builder::new()
            .prefix(".moodshift-model-")
            .suffix(".partial")
            .tempfile_in(dir.unwrap_or_else(|| Path::new(".")))
            .map_err(io)?;
        temp.write_all(&self.to_bytes()).map_err(io)?;
        temp.as_file().sync_all().map_err(io)?;
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::Permissions::from_mode(0o644);
            temp.as_file().set_permissions(mode).map_err(io)?;
        }
        temp.persist(path).map_err(|e| io(e.error))?;
        Ok(())
    }

    /// Where each of the model's weights sits in the 52 [`ARKIT`] weights.
    pub fn slots(&self) -> &[usize] {
        &self.slots
    }

    fn apply(&self, net: &Mlp, full: &[f32]) -> Vec<f32> {
        let x: Vec<f32> = self.slots.iter().map(|&k| full[k]).collect();
        let mut out = full.to_vec();
        for (&k, v) in self.slots.iter().zip(net.forward(&x)) {
            out[k] = v;
        }
        out
    }

    fn score(&self, net: &Mlp, full: &[f32]) -> f32 {
        let x: Vec<f32> = self.slots.iter().map(|&k| full[k]).collect();
        net.forward(&x)[0]
    }

    /// G (`from` → `to`) of one frame's 52 weights; weights the model does not map (gaze,
    /// tongue) pass through.
    pub fn forward(&self, full: &[f32]) -> Vec<f32> {
        self.apply(&self.net.g, full)
    }

    /// F (`to` → `from`) of one frame's 52 weights.
    pub fn backward(&self, full: &[f32]) -> Vec<f32> {
        self.apply(&self.net.f, full)
    }

    /// D_X: how much one frame's weights look like the `from` domain (0–1).
    pub fn score_from(&self, full: &[f32]) -> f32 {
        self.score(&self.net.d_x, full)
    }

    /// D_Y: how much one frame's weights look like the `to` domain (0–1).
    pub fn score_to(&self, full: &[f32]) -> f32 {
        self.score(&self.net.d_y, full)
    }

    /// The mean change per blendshape G makes on the source frames `xs` (52 weights each),
    /// largest first: (name, mean of G(x) − x).
    pub fn mean_change(&self, xs: &[Vec<f32>]) -> Vec<(&'static str, f32)> {
        let mapped: Vec<Vec<f32>> = xs.iter().map(|x| self.forward(x)).collect();
        let (before, after) = (mean(xs), mean(&mapped));
        let mut change: Vec<(&'static str, f32)> = ARKIT
            .iter()
            .zip(before.iter().zip(&after))
            .map(|(n, (b, a))| (*n, a - b))
            .collect();
        change.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        change
    }
}

/// The blendshapes the mapping learns: every ARKit weight with geometry on our rig. Gaze
/// (`eyeLook…`) and `tongueOut` are not part of an expression and pass through unchanged.
pub fn mapped_blendshapes() -> Vec<String> {
    ARKIT
        .iter()
        .filter(|n| !rig::NO_GEOMETRY.contains(n))
        .map(|n| n.to_string())
        .collect()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
