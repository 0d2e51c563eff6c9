//! The expression domains moodshift maps between.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// An expression domain: the six basic emotions, neutral, and the two extra labels emotion
/// datasets use (MEAD's contempt, RAVDESS's calm).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Expression {
    /// No emotion shown (the relay domain).
    Neutral,
    /// Happiness.
    Happy,
    /// Sadness.
    Sad,
    /// Anger.
    Angry,
    /// Surprise.
    Surprised,
    /// Disgust.
    Disgusted,
    /// Fear.
    Fearful,
    /// Contempt (MEAD).
    Contempt,
    /// Calm (RAVDESS).
    Calm,
}

impl Expression {
    /// Every domain.
    pub const ALL: [Expression; 9] = [
        Expression::Neutral,
        Expression::Happy,
        Expression::Sad,
        Expression::Angry,
        Expression::Surprised,
        Expression::Disgusted,
        Expression::Fearful,
        Expression::Contempt,
        Expression::Calm,
    ];

    /// The six emotions with a bundled neutral ↔ emotion model.
    pub const BUNDLED: [Expression; 6] = [
        Expression::Happy,
        Expression::Sad,
        Expression::Angry,
        Expression::Surprised,
        Expression::Disgusted,
        Expression::Fearful,
    ];

    /// The lowercase name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Expression::Neutral => "neutral",
            Expression::Happy => "happy",
            Expression::Sad => "sad",
            Expression::Angry => "angry",
            Expression::Surprised => "surprised",
            Expression::Disgusted => "disgusted",
            Expression::Fearful => "fearful",
            Expression::Contempt => "contempt",
            Expression::Calm => "calm",
        }
    }
}

impl fmt::Display for Expression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Expression {
    type Err = String;

    /// Accepts the names and the usual synonyms of datasets (`happiness`, `fear`, `anger`,
    /// `disgust`, `surprise`, `sadness`), case-insensitively.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let e = match s.to_ascii_lowercase().as_str() {
            "neutral" => Expression::Neutral,
            "happy" | "happiness" | "joy" => Expression::Happy,
            "sad" | "sadness" => Expression::Sad,
            "angry" | "anger" => Expression::Angry,
            "surprised" | "surprise" => Expression::Surprised,
            "disgusted" | "disgust" => Expression::Disgusted,
            "fearful" | "fear" => Expression::Fearful,
            "contempt" => Expression::Contempt,
            "calm" => Expression::Calm,
            other => {
                return Err(format!(
                    "unknown expression `{other}` (known: {})",
                    Expression::ALL.map(Expression::name).join(", ")
                ));
            }
        };
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::Expression;

    #[test]
    fn names_round_trip_and_synonyms_parse() {
        for e in Expression::ALL {
            assert_eq!(e.name().parse::<Expression>(), Ok(e));
        }
        assert_eq!("Fear".parse::<Expression>(), Ok(Expression::Fearful));
        assert!("bored".parse::<Expression>().unwrap_err().contains("known"));
    }
}
