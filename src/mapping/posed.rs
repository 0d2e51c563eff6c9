//! How strongly real faces pose each expression, as MediaPipe's blendshape network reads it:
//! the change over the same person's neutral speech at the apex of MEAD's level-3 clips (two
//! actors not in the dev set; the ranges are in issue 19 and docs/QUALITY.md). These are the
//! goals of the per-person strength calibration (`export::strength`): at intensity 1 an edit
//! from neutral should read as strongly as a posed expression.
//!
//! Each goal is the middle of the two actors' range, for the cues the network reads on faces
//! (mouthFrown is left out: the network reads ICT's frown as 0.01 of itself and real posed sad
//! frowns as +0.05…+0.27, docs/RIG.md, so no gain could be measured against it). Sad faces
//! lower the brows (one actor, 0…+0.42) or raise their inner ends (the other, +0.18); both are
//! goals: raising browDown lowers the read-back of browInnerUp (d12: +0.06 → −0.28), but face-api
//! reads the lowered brows as sad (d12: P(sad) 0.52 with both goals, 0.16 with the raise alone).

use super::Expression;

/// Whether real posed faces give a reference for `e`: neutral (the zero change) and every
/// expression [`posed_change`] lists.
pub fn has_reference(e: Expression) -> bool {
    e == Expression::Neutral || !posed_change(e).is_empty()
}

/// The posed change of each main cue for a change from `from` to `to`: the target's posed change
/// over neutral less the source's (happy → neutral takes a posed smile away, happy → sad takes
/// the smile away and adds the sad brows and lids), cue by cue over both expressions' cues;
/// empty where either expression has no reference or the two are the same.
pub fn posed_change_between(from: Expression, to: Expression) -> Vec<(&'static str, f32)> {
    if from == to || !has_reference(from) || !has_reference(to) {
        return Vec::new();
    }
    let mut goals: Vec<(&'static str, f32)> = posed_change(to).to_vec();
    for &(cue, change) in posed_change(from) {
        match goals.iter_mut().find(|(c, _)| *c == cue) {
            Some((_, goal)) => *goal -= change,
            None => goals.push((cue, -change)),
        }
    }
    goals.retain(|(_, goal)| goal.abs() >= 0.01);
    goals
}

/// The posed change of each main cue (read-back cue names, `export::readback::CUES`) for a
/// change from neutral to `target`; empty for neutral and for the expressions without a posed
/// reference (contempt, calm).
pub fn posed_change(target: Expression) -> &'static [(&'static str, f32)] {
    match target {
        Expression::Neutral | Expression::Contempt | Expression::Calm => &[],
        Expression::Happy => &[
            ("mouthSmile", 0.405),
            ("mouthUpperUp", 0.425),
            ("eyeSquint", 0.225),
        ],
        Expression::Sad => &[
            ("eyeSquint", 0.37),
            ("browDown", 0.21),
            ("browInnerUp", 0.18),
        ],
        Expression::Angry => &[("browDown", 0.31), ("eyeSquint", 0.49), ("jawOpen", 0.17)],
        Expression::Surprised => &[
            ("browInnerUp", 0.61),
            ("browOuterUp", 0.455),
            ("eyeWide", 0.11),
            ("eyeSquint", -0.16),
        ],
        Expression::Disgusted => &[
            ("browDown", 0.33),
            ("eyeSquint", 0.375),
            ("mouthUpperUp", 0.225),
        ],
        Expression::Fearful => &[
            ("browInnerUp", 0.485),
            ("browOuterUp", 0.22),
            ("eyeWide", 0.065),
            ("eyeSquint", -0.125),
        ],
    }
}

/// The mean mouthSmile reading of a real face posing `target` (W009's MEAD level-3 clips read
/// by the network: sad 0.00, angry 0.06, disgusted 0.09, surprised 0.12, fearful 0.22 — a
/// fearful face's stretched lips read as a little smile —, her neutral speech 0.01). A source
/// that smiles well beyond it (d12's "neutral" talking clip reads 0.33: he laughs as he talks;
/// the bundled astronaut photo 0.90, twice a posed smile's change) has its smile taken down to
/// it by the strength calibration, since none of these faces is read as the target with a smile
/// kept: d12 → disgusted read happy on 4 of 7 frames. None for happy (whose smile is a goal of
/// its own) and the expressions without a reference.
pub fn posed_smile(target: Expression) -> Option<f32> {
    match target {
        Expression::Neutral => Some(0.01),
        Expression::Sad => Some(0.0),
        Expression::Angry => Some(0.06),
        Expression::Disgusted => Some(0.09),
        Expression::Surprised => Some(0.12),
        Expression::Fearful => Some(0.22),
        Expression::Happy | Expression::Contempt | Expression::Calm => None,
    }
}

/// The brows' raise a real face posing `target` still holds (read-back cue, level): W009's MEAD
/// level-3 clips read by the project's tracker and network, whole clips (her neutral speech
/// reads browInnerUp 0.32, browOuterUp 0.28 — her brows rest high). Her anger takes both raises
/// away (0.01 / 0.01), her disgust the inner one (0.01 / 0.22), her sadness the outer one (0.04;
/// its inner raise is a goal of its own); happy, surprised and fearful faces raise theirs (none
/// here). A source whose brows rest raised (W009, d12's browInnerUp 0.55) kept that raise under
/// an angry edit's lowered brows — the oblique brows of worry, not a frown — so the strength
/// calibration takes it down to these levels, as it does a held smile ([`posed_smile`]).
pub fn posed_brows(target: Expression) -> &'static [(&'static str, f32)] {
    match target {
        Expression::Angry => &[("browInnerUp", 0.01), ("browOuterUp", 0.01)],
        Expression::Disgusted => &[("browInnerUp", 0.01), ("browOuterUp", 0.22)],
        Expression::Sad => &[("browOuterUp", 0.04)],
        _ => &[],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_change_between_two_expressions_is_the_difference_of_their_posed_changes() {
        assert_eq!(
            posed_change_between(Expression::Neutral, Expression::Happy),
            posed_change(Expression::Happy).to_vec()
        );
        let removal = posed_change_between(Expression::Happy, Expression::Neutral);
        assert_eq!(
            removal,
            vec![
                ("mouthSmile", -0.405),
                ("mouthUpperUp", -0.425),
                ("eyeSquint", -0.225)
            ]
        );
        // Happy → sad: the smile and raised lip go, the lids narrow by sad's less happy's.
        let sad = posed_change_between(Expression::Happy, Expression::Sad);
        let goal = |cue: &str| sad.iter().find(|(c, _)| *c == cue).map(|g| g.1);
        assert!((goal("eyeSquint").unwrap() - 0.145).abs() < 1e-6);
        assert_eq!(goal("mouthSmile"), Some(-0.405));
        assert_eq!(goal("browDown"), Some(0.21));
        assert!(posed_change_between(Expression::Sad, Expression::Sad).is_empty());
        assert!(posed_change_between(Expression::Contempt, Expression::Neutral).is_empty());
        assert!(posed_change_between(Expression::Neutral, Expression::Calm).is_empty());
    }
}
