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
