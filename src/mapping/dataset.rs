//! Training data for expression models: the frames of tracked projects labelled with an
//! expression (by segment or by the video's file name), and the file-naming conventions of the
//! RAVDESS, MEAD and SAVEE emotion datasets.

use std::path::{Path, PathBuf};

use crate::fit::Presence;
use crate::project::Project;

use super::Expression;

/// What a dataset's file name says about a clip.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClipLabel {
    /// The expression acted.
    pub expression: Expression,
    /// The actor's code.
    pub actor: String,
    /// The dataset's intensity level, where it has one (RAVDESS 1–2, MEAD 1–3).
    pub level: Option<u8>,
    /// Which naming convention matched.
    pub convention: &'static str,
}

/// The label a RAVDESS, MEAD or SAVEE file name gives a video, if any. RAVDESS:
/// `MM-VV-EE-II-SS-RR-AA` (modality 01 or 02 — video —, emotion EE, intensity II, actor AA);
/// MEAD: `…/M003/video/front/angry/level_3/001.mp4` or `M003_front_angry_level3_001.mp4`;
/// SAVEE: `…/DC/sa01.avi` or `DC_sa01.avi` (a, d, f, h, n, sa, su).
pub fn label(path: &Path) -> Option<ClipLabel> {
    let stem = path.file_stem()?.to_str()?;
    ravdess(stem)
        .or_else(|| mead_flat(stem))
        .or_else(|| mead_tree(path))
        .or_else(|| savee(path, stem))
}

fn ravdess(stem: &str) -> Option<ClipLabel> {
    let fields: Vec<u8> = stem
        .split('-')
        .map(|f| (f.len() == 2).then(|| f.parse().ok()).flatten())
        .collect::<Option<_>>()?;
    if fields.len() != 7 || !matches!(fields[0], 1 | 2) {
        return None;
    }
    let expression = match fields[2] {
        1 => Expression::Neutral,
        2 => Expression::Calm,
        3 => Expression::Happy,
        4 => Expression::Sad,
        5 => Expression::Angry,
        6 => Expression::Fearful,
        7 => Expression::Disgusted,
        8 => Expression::Surprised,
        _ => return None,
    };
    Some(ClipLabel {
        expression,
        actor: format!("Actor_{:02}", fields[6]),
        level: Some(fields[3]),
        convention: "RAVDESS",
    })
}

fn mead_actor(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some('M' | 'W')) && s.len() == 4 && c.all(|d| d.is_ascii_digit())
}

fn mead_flat(stem: &str) -> Option<ClipLabel> {
    let tokens: Vec<&str> = stem.split('_').collect();
    if !mead_actor(tokens.first()?) {
        return None;
    }
    let e = tokens
        .iter()
        .position(|t| t.parse::<Expression>().is_ok())?;
    let level = tokens[e + 1..]
        .iter()
        .find_map(|t| t.strip_prefix("level"))?;
    let level = level.trim_start_matches('_').parse().ok();
    Some(ClipLabel {
        expression: tokens[e].parse().ok()?,
        actor: tokens[0].to_string(),
        level,
        convention: "MEAD",
    })
}

fn mead_tree(path: &Path) -> Option<ClipLabel> {
    let parts: Vec<&str> = path.iter().filter_map(|p| p.to_str()).collect();
    let n = parts.len();
    if n < 6 {
        return None;
    }
    let level = parts[n - 2].strip_prefix("level_")?.parse().ok();
    let expression = parts[n - 3].parse().ok()?;
    let actor = parts[..n - 3].iter().rev().find(|p| mead_actor(p))?;
    Some(ClipLabel {
        expression,
        actor: actor.to_string(),
        level,
        convention: "MEAD",
    })
}

fn savee(path: &Path, stem: &str) -> Option<ClipLabel> {
    const ACTORS: [&str; 4] = ["DC", "JE", "JK", "KL"];
    let (actor, code) = match stem.split_once('_') {
        Some((a, c)) if ACTORS.contains(&a) => (a.to_string(), c),
        _ => {
            let parent = path.parent()?.file_name()?.to_str()?;
            (ACTORS.contains(&parent).then(|| parent.to_string())?, stem)
        }
    };
    let letters = code.trim_end_matches(|c: char| c.is_ascii_digit());
    if letters.len() == code.len() {
        return None;
    }
    let expression = match letters {
        "a" => Expression::Angry,
        "d" => Expression::Disgusted,
        "f" => Expression::Fearful,
        "h" => Expression::Happy,
        "n" => Expression::Neutral,
        "sa" => Expression::Sad,
        "su" => Expression::Surprised,
        _ => return None,
    };
    Some(ClipLabel {
        expression,
        actor,
        level: None,
        convention: "SAVEE",
    })
}

/// The labelled videos under a dataset folder (recursively), sorted by path.
pub fn scan(dir: &Path) -> std::io::Result<Vec<(PathBuf, ClipLabel)>> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d)? {
            let path = entry?.path();
            if path.is_dir() {
                stack.push(path);
            } else if let Some(l) = label(&path).filter(|_| is_video(&path)) {
                found.push((path, l));
            }
        }
    }
    found.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(found)
}

/// Whether a file's extension is a video container moodshift reads.
pub fn is_video(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(
        ext.to_ascii_lowercase().as_str(),
        "mp4" | "mov" | "mkv" | "avi" | "webm" | "m4v" | "flv"
    )
}

/// The fitted weights (52 per frame) of a tracked project's frames showing `expression`:
/// the frames of segments whose `source` label is that expression, or, when no segment has a
/// label, every frame if the video's file name carries that label. Only frames fitted to
/// landmarks count (not absent or interpolated ones).
pub fn frames_showing(
    project: &Project,
    project_path: &Path,
    expression: Expression,
) -> Vec<Vec<f32>> {
    let Some(perf) = &project.performance else {
        return Vec::new();
    };
    let tracked = |k: usize| {
        perf.frames
            .get(k)
            .filter(|f| f.presence == Presence::Tracked)
            .map(|f| f.weights.clone())
    };
    let labelled: Vec<_> = project
        .segments
        .iter()
        .filter_map(|s| Some((s, s.source.as_deref()?.parse::<Expression>().ok()?)))
        .collect();
    if labelled.is_empty() {
        let by_name = label(&project.source_path(project_path)).map(|l| l.expression);
        return if by_name == Some(expression) {
            (0..perf.frames.len()).filter_map(tracked).collect()
        } else {
            Vec::new()
        };
    }
    labelled
        .iter()
        .filter(|(_, e)| *e == expression)
        .flat_map(|(s, _)| (s.start..s.end).filter_map(tracked))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn l(p: &str) -> Option<(Expression, String, Option<u8>, &'static str)> {
        label(Path::new(p)).map(|l| (l.expression, l.actor, l.level, l.convention))
    }

    #[test]
    fn dataset_names_parse() {
        use Expression::*;
        assert_eq!(
            l("RAVDESS/Actor_12/01-01-03-02-01-01-12.mp4"),
            Some((Happy, "Actor_12".into(), Some(2), "RAVDESS"))
        );
        assert_eq!(l("02-01-02-01-01-01-01.mp4").unwrap().0, Calm);
        // Audio-only RAVDESS files have no face.
        assert_eq!(l("03-01-03-02-01-01-12.wav"), None);
        assert_eq!(
            l("W009_front_angry_level3_001.mp4"),
            Some((Angry, "W009".into(), Some(3), "MEAD"))
        );
        assert_eq!(
            l("MEAD/M003/video/front/fear/level_1/004.mp4"),
            Some((Fearful, "M003".into(), Some(1), "MEAD"))
        );
        assert_eq!(
            l("SAVEE/AudioVisualClip/KL/sa03.avi"),
            Some((Sad, "KL".into(), None, "SAVEE"))
        );
        assert_eq!(l("DC_su12.avi").unwrap().0, Surprised);
        assert_eq!(l("holiday/clip_happy_01.mp4"), None);
        assert_eq!(l("carphone.mp4"), None);
    }
}
