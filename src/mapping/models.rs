//! The set of expression models in use — the bundled neutral ↔ emotion models plus any the user
//! trained — with routing between any two domains (directly, or relayed through neutral as in
//! the paper's Figure 6) and source-expression detection by the discriminators.

use std::sync::OnceLock;

use super::Expression;
use super::model::{ExpressionModel, ModelError};

/// The bundled models: neutral ↔ each of the six emotions, trained on EMFACS prototypes by
/// `assets/mapping/prepare_models.sh`.
const BUNDLED: [(&str, &[u8]); 6] = [
    (
        "neutral-happy",
        include_bytes!("../../assets/mapping/neutral-happy.model"),
    ),
    (
        "neutral-sad",
        include_bytes!("../../assets/mapping/neutral-sad.model"),
    ),
    (
        "neutral-angry",
        include_bytes!("../../assets/mapping/neutral-angry.model"),
    ),
    (
        "neutral-surprised",
        include_bytes!("../../assets/mapping/neutral-surprised.model"),
    ),
    (
        "neutral-disgusted",
        include_bytes!("../../assets/mapping/neutral-disgusted.model"),
    ),
    (
        "neutral-fearful",
        include_bytes!("../../assets/mapping/neutral-fearful.model"),
    ),
];

/// Expression models, searched in order.
#[derive(Clone, Debug, Default)]
pub struct ModelSet {
    models: Vec<ExpressionModel>,
}

/// One model used in one direction.
#[derive(Clone, Copy, Debug)]
pub struct Leg<'a> {
    /// The model.
    pub model: &'a ExpressionModel,
    /// G (`from` → `to`) when true, F when false.
    pub forward: bool,
}

impl Leg<'_> {
    /// The domain this leg maps from.
    pub fn source(&self) -> Expression {
        if self.forward {
            self.model.from
        } else {
            self.model.to
        }
    }

    /// The domain this leg maps to.
    pub fn target(&self) -> Expression {
        if self.forward {
            self.model.to
        } else {
            self.model.from
        }
    }

    /// Maps one frame's 52 weights.
    pub fn map(&self, x: &[f32]) -> Vec<f32> {
        if self.forward {
            self.model.forward(x)
        } else {
            self.model.backward(x)
        }
    }

    /// The target domain's discriminator on one frame's weights.
    pub fn target_score(&self, y: &[f32]) -> f32 {
        if self.forward {
            self.model.score_to(y)
        } else {
            self.model.score_from(y)
        }
    }
}

/// How to map one domain to another: zero legs (same domain), one, or two through neutral.
#[derive(Clone, Debug)]
pub struct Route<'a> {
    /// The source domain.
    pub from: Expression,
    /// The target domain.
    pub to: Expression,
    /// The models applied in order.
    pub legs: Vec<Leg<'a>>,
}

impl Route<'_> {
    /// Maps one frame's 52 weights along the route.
    pub fn map(&self, x: &[f32]) -> Vec<f32> {
        self.legs.iter().fold(x.to_vec(), |v, leg| leg.map(&v))
    }

    /// The target domain's discriminator on mapped weights (the confidence the window smoothing
    /// of Eq. 6 weights frames by); 1 for an empty route, where nothing is mapped.
    pub fn target_score(&self, y: &[f32]) -> f32 {
        self.legs.last().map_or(1.0, |leg| leg.target_score(y))
    }
}

/// The outcome of source-expression detection.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Every domain the models know with its mean discriminator score, best first.
    pub scores: Vec<(Expression, f32)>,
}

impl Detection {
    /// The most likely source domain.
    pub fn best(&self) -> Option<Expression> {
        self.scores.first().map(|s| s.0)
    }
}

impl ModelSet {
    /// A set of models, searched in the order given.
    pub fn new(models: Vec<ExpressionModel>) -> Self {
        ModelSet { models }
    }

    /// The bundled models (parsed once).
    pub fn bundled() -> &'static ModelSet {
        static SET: OnceLock<ModelSet> = OnceLock::new();
        SET.get_or_init(|| {
            let models = BUNDLED
                .iter()
                .map(|(name, bytes)| {
                    ExpressionModel::from_bytes(bytes, std::path::Path::new(name))
                        .expect("the bundled models are checked by the test suite")
                })
                .collect();
            ModelSet { models }
        })
    }

    /// The user's models (loaded from files) ahead of the bundled ones, so a personal model of a
    /// domain pair wins.
    pub fn with_user_models(paths: &[std::path::PathBuf]) -> Result<Self, ModelError> {
        let mut models = paths
            .iter()
            .map(|p| ExpressionModel::load(p))
            .collect::<Result<Vec<_>, _>>()?;
        models.extend(Self::bundled().models.iter().cloned());
        Ok(ModelSet { models })
    }

    /// The models, in search order.
    pub fn models(&self) -> &[ExpressionModel] {
        &self.models
    }

    /// A single model that maps `from` → `to`, in either of its directions.
    pub fn direct(&self, from: Expression, to: Expression) -> Option<Leg<'_>> {
        self.models.iter().find_map(|m| {
            if (m.from, m.to) == (from, to) {
                Some(Leg {
                    model: m,
                    forward: true,
                })
            } else if (m.to, m.from) == (from, to) {
                Some(Leg {
                    model: m,
                    forward: false,
                })
            } else {
                None
            }
        })
    }

    /// The route `from` → `to`: nothing for the same domain, a direct model when there is one,
    /// else two legs relayed through neutral (sad → angry = sad → neutral → angry).
    pub fn route(&self, from: Expression, to: Expression) -> Result<Route<'_>, String> {
        let legs = if from == to {
            Vec::new()
        } else if let Some(leg) = self.direct(from, to) {
            vec![leg]
        } else {
            let n = Expression::Neutral;
            match (self.direct(from, n), self.direct(n, to)) {
                (Some(a), Some(b)) => vec![a, b],
                _ => {
                    return Err(format!(
                        "no model maps {from} to {to}, directly or through neutral \
                         (train one with `moodshift train --from {from} --to {to} …`)"
                    ));
                }
            }
        };
        Ok(Route { from, to, legs })
    }

    /// Every domain some model knows, in [`Expression::ALL`] order.
    pub fn domains(&self) -> Vec<Expression> {
        Expression::ALL
            .into_iter()
            .filter(|e| self.models.iter().any(|m| m.from == *e || m.to == *e))
            .collect()
    }

    /// Which domain `frames` (52 weights each) most likely show: each domain's score is the mean,
    /// over the frames and over every discriminator of that domain, of the discriminator's
    /// output (D_X of a model for its `from` domain, D_Y for its `to` domain).
    pub fn detect(&self, frames: &[Vec<f32>]) -> Detection {
        let mut scores: Vec<(Expression, f32)> = self
            .domains()
            .into_iter()
            .map(|e| {
                let (mut sum, mut n) = (0.0f64, 0usize);
                for m in &self.models {
                    for f in frames {
                        if m.from == e {
                            sum += f64::from(m.score_from(f));
                            n += 1;
                        }
                        if m.to == e {
                            sum += f64::from(m.score_to(f));
                            n += 1;
                        }
                    }
                }
                (e, (sum / n.max(1) as f64) as f32)
            })
            .collect();
        scores.sort_by(|a, b| b.1.total_cmp(&a.1));
        Detection { scores }
    }
}
