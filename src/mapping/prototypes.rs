//! Emotion prototypes in blendshape space, the training data of the bundled models: the
//! Emotional FACS (EMFACS) action-unit combinations of each basic emotion, each action unit
//! mapped to our ARKit-named shapes, added on top of neutral speech-like weights (jaw, lip and
//! blink variation) with per-sample intensity and left/right asymmetry. The tables are in
//! `docs/MAPPING.md`.

use crate::face::rig::{self, ARKIT};

use super::Expression;
use super::mlp::Rng;

/// Which side of the face an action unit acts on (FACS `R`/`L` prefixes, the subject's side).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Both sides.
    Both,
    /// The subject's right only.
    Right,
}

/// A FACS action unit and the ARKit shapes (with their weights) that produce it on our rig.
#[derive(Clone, Copy, Debug)]
pub struct ActionUnit {
    /// FACS number.
    pub au: u8,
    /// FACS name.
    pub name: &'static str,
    /// (shape name, weight at the unit's full intensity). `…Left`/`…Right` shapes follow the
    /// unit's side.
    pub shapes: &'static [(&'static str, f32)],
}

/// The action units the prototypes use.
pub const ACTION_UNITS: [ActionUnit; 14] = [
    ActionUnit {
        au: 1,
        name: "inner brow raiser",
        shapes: &[("browInnerUp", 1.0)],
    },
    ActionUnit {
        au: 2,
        name: "outer brow raiser",
        shapes: &[("browOuterUpLeft", 1.0), ("browOuterUpRight", 1.0)],
    },
    ActionUnit {
        au: 4,
        name: "brow lowerer",
        shapes: &[("browDownLeft", 1.0), ("browDownRight", 1.0)],
    },
    ActionUnit {
        au: 5,
        name: "upper lid raiser",
        shapes: &[("eyeWideLeft", 1.0), ("eyeWideRight", 1.0)],
    },
    ActionUnit {
        au: 6,
        name: "cheek raiser",
        shapes: &[
            ("cheekSquintLeft", 1.0),
            ("cheekSquintRight", 1.0),
            ("eyeSquintLeft", 0.4),
            ("eyeSquintRight", 0.4),
        ],
    },
    ActionUnit {
        au: 7,
        name: "lid tightener",
        shapes: &[("eyeSquintLeft", 1.0), ("eyeSquintRight", 1.0)],
    },
    ActionUnit {
        au: 9,
        name: "nose wrinkler",
        shapes: &[
            ("noseSneerLeft", 1.0),
            ("noseSneerRight", 1.0),
            ("mouthUpperUpLeft", 0.3),
            ("mouthUpperUpRight", 0.3),
        ],
    },
    ActionUnit {
        au: 12,
        name: "lip corner puller",
        shapes: &[("mouthSmileLeft", 1.0), ("mouthSmileRight", 1.0)],
    },
    ActionUnit {
        au: 14,
        name: "dimpler",
        shapes: &[("mouthDimpleLeft", 1.0), ("mouthDimpleRight", 1.0)],
    },
    ActionUnit {
        au: 15,
        name: "lip corner depressor",
        shapes: &[("mouthFrownLeft", 1.0), ("mouthFrownRight", 1.0)],
    },
    ActionUnit {
        au: 16,
        name: "lower lip depressor",
        shapes: &[("mouthLowerDownLeft", 1.0), ("mouthLowerDownRight", 1.0)],
    },
    ActionUnit {
        au: 20,
        name: "lip stretcher",
        shapes: &[("mouthStretchLeft", 1.0), ("mouthStretchRight", 1.0)],
    },
    ActionUnit {
        au: 23,
        name: "lip tightener",
        shapes: &[
            ("mouthPressLeft", 0.6),
            ("mouthPressRight", 0.6),
            ("mouthRollLower", 0.3),
            ("mouthRollUpper", 0.3),
        ],
    },
    ActionUnit {
        au: 26,
        name: "jaw drop",
        shapes: &[("jawOpen", 0.5)],
    },
];

/// FACS intensity letters A (trace) to E (maximum) as a fraction of the unit's full weight;
/// a unit listed without a letter counts as D (severe), the apex of a posed expression.
pub fn intensity_letter(letter: Option<char>) -> f32 {
    match letter {
        Some('A') => 0.15,
        Some('B') => 0.3,
        Some('C') => 0.5,
        Some('E') => 0.9,
        _ => 0.7,
    }
}

/// One action unit of a prototype: (unit, intensity letter, side).
pub type ProtoUnit = (u8, Option<char>, Side);

/// The EMFACS prototype of an expression (Friesen & Ekman 1983, as tabulated in the Facial
/// Action Coding System literature); `None` for neutral and calm, which have none.
pub fn prototype(e: Expression) -> Option<&'static [ProtoUnit]> {
    use Side::{Both as B, Right as R};
    let units: &'static [ProtoUnit] = match e {
        Expression::Happy => &[(6, None, B), (12, None, B)],
        Expression::Sad => &[(1, None, B), (4, None, B), (15, None, B)],
        Expression::Surprised => &[(1, None, B), (2, None, B), (5, Some('B'), B), (26, None, B)],
        Expression::Fearful => &[
            (1, None, B),
            (2, None, B),
            (4, None, B),
            (5, None, B),
            (7, None, B),
            (20, None, B),
            (26, None, B),
        ],
        Expression::Angry => &[(4, None, B), (5, None, B), (7, None, B), (23, None, B)],
        Expression::Disgusted => &[
            (4, None, B),
            (7, None, B),
            (9, None, B),
            (15, None, B),
            (16, None, B),
        ],
        Expression::Contempt => &[(12, Some('A'), R), (14, Some('A'), R)],
        Expression::Neutral | Expression::Calm => return None,
    };
    Some(units)
}

fn unit(au: u8) -> &'static ActionUnit {
    ACTION_UNITS
        .iter()
        .find(|u| u.au == au)
        .expect("every prototype unit is in ACTION_UNITS")
}

fn slot(name: &str) -> usize {
    rig::index(name).expect("prototype shapes are ARKit names")
}

/// Adds `w` to a shape, clamped to [0, 1].
fn add(v: &mut [f32], name: &str, w: f32) {
    let k = slot(name);
    v[k] = (v[k] + w).clamp(0.0, 1.0);
}

/// A neutral speech-like weight vector: a person's rest offsets, jaw and lip motion of talking
/// (open vowels, rounded vowels, bilabial closures), blinks, small gaze, brow and rest-pose
/// variation.
pub fn neutral_sample(rng: &mut Rng) -> Vec<f32> {
    let mut v = vec![0.0f32; ARKIT.len()];
    let u = |rng: &mut Rng, lo: f32, hi: f32| lo + (hi - lo) * rng.uniform() as f32;
    // A person's rest offsets: fits of real neutral faces hold some shapes well above zero
    // (shrug, frown, press, jawForward around 0.2–0.35 on our clips), so a third of the shapes
    // with geometry get an offset of up to 0.35.
    for (k, name) in ARKIT.iter().enumerate() {
        if !rig::NO_GEOMETRY.contains(name) && rng.uniform() < 0.33 {
            v[k] = u(rng, 0.0, 0.35);
        }
    }
    // Rest-pose variation, half the time: real fits hold most weights at exactly 0 (the box
    // constraint active), and a generator must know what to do with a 0.
    let rest = |rng: &mut Rng, hi: f32| {
        if rng.uniform() < 0.5 {
            u(rng, 0.0, hi)
        } else {
            0.0
        }
    };
    for name in [
        "browDownLeft",
        "browDownRight",
        "browOuterUpLeft",
        "browOuterUpRight",
        "mouthSmileLeft",
        "mouthSmileRight",
        "mouthFrownLeft",
        "mouthFrownRight",
        "mouthStretchLeft",
        "mouthStretchRight",
        "mouthDimpleLeft",
        "mouthDimpleRight",
        "eyeSquintLeft",
        "eyeSquintRight",
    ] {
        add(&mut v, name, rest(rng, 0.08));
    }
    add(&mut v, "browInnerUp", rest(rng, 0.1));
    for name in [
        "cheekSquintLeft",
        "cheekSquintRight",
        "eyeWideLeft",
        "eyeWideRight",
    ] {
        add(&mut v, name, rest(rng, 0.05));
    }
    for name in [
        "noseSneerLeft",
        "noseSneerRight",
        "jawLeft",
        "jawRight",
        "mouthLeft",
        "mouthRight",
    ] {
        add(&mut v, name, rest(rng, 0.03));
    }
    add(&mut v, "mouthShrugLower", rest(rng, 0.15));
    add(&mut v, "mouthShrugUpper", rest(rng, 0.1));
    // Speech: how open this moment of talking is.
    let activity = rng.uniform() as f32;
    let kind = rng.uniform();
    if kind < 0.15 {
        // Bilabial closure (m, b, p): lips pressed, jaw nearly shut.
        add(&mut v, "jawOpen", u(rng, 0.0, 0.08));
        add(&mut v, "mouthPressLeft", u(rng, 0.1, 0.3));
        add(&mut v, "mouthPressRight", u(rng, 0.1, 0.3));
        add(&mut v, "mouthRollLower", u(rng, 0.0, 0.3));
        add(&mut v, "mouthRollUpper", u(rng, 0.0, 0.2));
    } else {
        let jaw = 0.45 * activity * activity + u(rng, 0.0, 0.03);
        add(&mut v, "jawOpen", jaw);
        let lower = u(rng, 0.0, 0.35) * activity;
        add(&mut v, "mouthLowerDownLeft", lower + u(rng, -0.03, 0.03));
        add(&mut v, "mouthLowerDownRight", lower + u(rng, -0.03, 0.03));
        let upper = u(rng, 0.0, 0.2) * activity;
        add(&mut v, "mouthUpperUpLeft", upper + u(rng, -0.02, 0.02));
        add(&mut v, "mouthUpperUpRight", upper + u(rng, -0.02, 0.02));
        if kind < 0.35 {
            // Rounded vowel (o, u, w).
            add(&mut v, "mouthFunnel", u(rng, 0.1, 0.4));
            add(&mut v, "mouthPucker", u(rng, 0.0, 0.4));
        } else if kind < 0.45 {
            // Lips touching while the jaw is open (f, v, labiodental closure).
            add(&mut v, "mouthClose", jaw * u(rng, 0.3, 0.8));
        }
    }
    // Blinks: about one sample in ten.
    let blink = if rng.uniform() < 0.1 {
        u(rng, 0.6, 1.0)
    } else {
        u(rng, 0.0, 0.15)
    };
    add(&mut v, "eyeBlinkLeft", blink + u(rng, -0.05, 0.05));
    add(&mut v, "eyeBlinkRight", blink + u(rng, -0.05, 0.05));
    // Gaze: a small horizontal and vertical look.
    let h = (0.1 * rng.normal()) as f32;
    let (out_left, in_left, out_right, in_right) = if h > 0.0 {
        (h, 0.0, 0.0, h)
    } else {
        (0.0, -h, -h, 0.0)
    };
    add(&mut v, "eyeLookOutLeft", out_left);
    add(&mut v, "eyeLookInLeft", in_left);
    add(&mut v, "eyeLookOutRight", out_right);
    add(&mut v, "eyeLookInRight", in_right);
    let vert = (0.08 * rng.normal()) as f32;
    for side in ["Left", "Right"] {
        let (up, down) = if vert > 0.0 {
            (vert, 0.0)
        } else {
            (0.0, -vert)
        };
        add(&mut v, &format!("eyeLookUp{side}"), up);
        add(&mut v, &format!("eyeLookDown{side}"), down);
    }
    v
}

/// Adds an expression's prototype at `intensity` (0–1 of the prototype) to `v`, with left/right
/// asymmetry `asymmetry` (the left side scaled by 1 + a, the right by 1 − a); `jitter` gives
/// each unit's own factor (1 for the plain prototype).
pub fn add_prototype(
    v: &mut [f32],
    e: Expression,
    intensity: f32,
    asymmetry: f32,
    jitter: &mut dyn FnMut() -> f32,
) {
    let Some(units) = prototype(e) else { return };
    for &(au, letter, side) in units {
        let level = intensity_letter(letter) * intensity * jitter();
        for &(name, weight) in unit(au).shapes {
            let left = name.ends_with("Left");
            let right = name.ends_with("Right");
            let factor = match side {
                Side::Right if !right => continue,
                _ if left => 1.0 + asymmetry,
                _ if right => 1.0 - asymmetry,
                _ => 1.0,
            };
            add(v, name, level * weight * factor);
        }
    }
}

/// One training sample of an expression domain: a neutral speech-like sample plus the
/// expression's prototype at a random intensity in [0.4, 1], asymmetry N(0, 0.1) (clipped to
/// ±0.3) and a ±15 % factor per unit.
pub fn sample(e: Expression, rng: &mut Rng) -> Vec<f32> {
    let mut v = neutral_sample(rng);
    if prototype(e).is_some() {
        let intensity = 0.4 + 0.6 * rng.uniform() as f32;
        let asymmetry = (0.1 * rng.normal()).clamp(-0.3, 0.3) as f32;
        let mut jitter_rng = Rng::new(rng.next_u64());
        add_prototype(&mut v, e, intensity, asymmetry, &mut || {
            0.85 + 0.3 * jitter_rng.uniform() as f32
        });
    }
    v
}

/// `n` samples of a domain from `seed`.
pub fn samples(e: Expression, n: usize, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = Rng::new(seed);
    (0..n).map(|_| sample(e, &mut rng)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean(v: &[Vec<f32>], name: &str) -> f32 {
        let k = slot(name);
        v.iter().map(|s| s[k]).sum::<f32>() / v.len() as f32
    }

    #[test]
    fn every_prototype_shape_is_an_arkit_name_and_samples_stay_in_range() {
        for u in &ACTION_UNITS {
            for (name, _) in u.shapes {
                assert!(rig::index(name).is_some(), "{name}");
            }
        }
        for e in Expression::ALL {
            for s in samples(e, 200, 5) {
                assert!(s.iter().all(|w| (0.0..=1.0).contains(w)));
            }
        }
    }

    #[test]
    fn prototypes_move_their_action_units_only() {
        let neutral = samples(Expression::Neutral, 2000, 1);
        let happy = samples(Expression::Happy, 2000, 2);
        let sad = samples(Expression::Sad, 2000, 3);
        let contempt = samples(Expression::Contempt, 2000, 4);
        let rise = |v: &[Vec<f32>], name: &str| mean(v, name) - mean(&neutral, name);
        assert!(rise(&happy, "mouthSmileLeft") > 0.3);
        assert!(rise(&happy, "cheekSquintRight") > 0.3);
        assert!(rise(&happy, "browInnerUp").abs() < 0.01);
        assert!(rise(&sad, "mouthFrownLeft") > 0.3 && rise(&sad, "browInnerUp") > 0.3);
        assert!(rise(&sad, "jawOpen").abs() < 0.01);
        // Contempt is one-sided: the subject's right corner only.
        assert!(rise(&contempt, "mouthSmileRight") > 0.05);
        assert!(rise(&contempt, "mouthSmileLeft").abs() < 0.01);
        // Speech: the jaw moves in every domain.
        let k = slot("jawOpen");
        let open = neutral.iter().filter(|s| s[k] > 0.2).count();
        assert!(open > 200 && open < 1000, "{open}");
    }
}
