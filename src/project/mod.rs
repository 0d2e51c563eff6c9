//! The project file: a human-readable RON document with the source video's identity, the
//! tracking settings, the fitted camera, identity and per-frame performance, and (later) the
//! user's expression segments. Bulky per-frame landmarks live in a binary sidecar
//! ([`landmarks`]). The format is described in `docs/PROJECT_FORMAT.md`.

pub mod expression;
pub mod fingerprint;
pub mod landmarks;
pub mod readback;
pub mod strength;
pub mod track;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fit::{Camera, FrameFit};
use crate::track::{MeshModel, TrackerSettings};

pub use fingerprint::Fingerprint;
pub use track::{TrackReport, track_project, track_project_with_identity};

/// The schema version this build writes and the newest it reads.
pub const SCHEMA: u32 = 1;

/// Errors of loading and saving projects.
#[derive(Debug, thiserror::Error)]
pub enum ProjectError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The project file may not be written.
    #[error(
        "{path}: the project file is read-only; make it writable (chmod u+w) or save it under another name"
    )]
    ReadOnly {
        /// The file.
        path: PathBuf,
    },
    /// The project's timeline breaks the rules of [`check_segments`].
    #[error(
        "{path}: the timeline has problems: {problems}; fix them in the file or with `moodshift segment set` / `segment remove`"
    )]
    Timeline {
        /// The file.
        path: PathBuf,
        /// Every problem, with its segment's number.
        problems: String,
    },
    /// The file is not a valid project.
    #[error("{path}: not a valid moodshift project: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line and column.
        reason: String,
    },
    /// The file was written by a newer moodshift.
    #[error(
        "{path}: written by a newer moodshift (project schema {found}; this build reads up to {SCHEMA}); update moodshift"
    )]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its schema version.
        found: u32,
    },
    /// The source video is missing, or is not the one the project was made from.
    #[error("{0}")]
    Source(String),
    /// Tracking failed or was cancelled.
    #[error(transparent)]
    Track(#[from] crate::track::TrackError),
    /// The project named to lend its identity cannot.
    #[error("{0}")]
    Identity(String),
}

/// The source video: where it is and what it was when the project was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Source {
    /// Path of the video, relative to the project file's folder when it was saved (absolute if
    /// it is on another drive).
    pub path: PathBuf,
    /// Size and content hash.
    pub fingerprint: Fingerprint,
}

/// What the project records of the video stream.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VideoSummary {
    /// Coded width, pixels.
    pub width: u32,
    /// Coded height, pixels.
    pub height: u32,
    /// Number of frames.
    pub frames: usize,
    /// Nominal frame rate (numerator, denominator).
    pub frame_rate: (i32, i32),
    /// Stream time base (numerator, denominator).
    pub time_base: (i32, i32),
    /// Display rotation, degrees counter-clockwise.
    pub rotation: f64,
    /// Presentation time of every frame, seconds from the first.
    pub frame_times: Vec<f64>,
}

/// The tracker settings, as stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tracking {
    /// Landmark model: 468 or 478 points.
    pub landmarks: usize,
    /// Which face to follow at the start (0 = the largest).
    pub face_index: usize,
    /// Minimum face presence score.
    pub min_presence: f32,
}

impl Tracking {
    /// The tracker settings these describe.
    pub fn settings(&self) -> TrackerSettings {
        TrackerSettings {
            model: if self.landmarks == 468 {
                MeshModel::Mesh468
            } else {
                MeshModel::Mesh478
            },
            face_index: self.face_index,
            min_presence: self.min_presence,
        }
    }

    /// From tracker settings.
    pub fn from_settings(s: &TrackerSettings) -> Self {
        Tracking {
            landmarks: s.model.points(),
            face_index: s.face_index,
            min_presence: s.min_presence,
        }
    }
}

/// The fitted performance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Performance {
    /// The camera.
    pub camera: Camera,
    /// The subject's neutral face: 468 vertices, cm, in the canonical mesh's frame.
    pub identity: Vec<[f32; 3]>,
    /// The project the identity was taken from (`moodshift track --identity-from`), as given;
    /// none when it was estimated from this clip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity_from: Option<PathBuf>,
    /// Mean landmark reprojection error over tracked frames, pixels.
    pub mean_error_px: f64,
    /// The same as a fraction of the interocular distance.
    pub mean_error_iod: f64,
    /// One entry per video frame.
    pub frames: Vec<FrameFit>,
}

/// The clip's appearance (`moodshift render` estimates it): SH lighting and the albedo texture
/// beside the project.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AppearanceRecord {
    /// Nine SH coefficients per colour channel (R, G, B), the channel's mean albedo folded in.
    pub lighting: [[f32; 9]; 3],
    /// The albedo texture (EXR, float RGB in the video's colour space), relative to the
    /// project's folder; a PNG preview sits beside it.
    pub albedo: PathBuf,
    /// Texels per side.
    pub texture_size: usize,
    /// Frames the estimate used.
    pub estimated_from: Vec<usize>,
}

/// A span of the timeline with a target expression.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// First frame.
    pub start: usize,
    /// One past the last frame: the segment covers frames `[start, end)`.
    pub end: usize,
    /// Target expression name.
    pub expression: String,
    /// Strength in [0, 1]: how much of the transformed change `v* − v` is seen (the share
    /// applied is intensity ^ 0.75, `transform::timeline::INTENSITY_EXPONENT`).
    pub intensity: f32,
    /// Frames over which the change fades in at the start.
    #[serde(default)]
    pub ease_in: usize,
    /// Frames over which the change fades out at the end.
    #[serde(default)]
    pub ease_out: usize,
    /// The expression the subject shows in these frames, when known (a label for training
    /// expression models, and the mapping's source domain); none or `auto`: detected.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

impl Segment {
    /// A segment of frames `[start, end)` to `expression` at full intensity, without eases,
    /// its source detected.
    pub fn new(start: usize, end: usize, expression: &str) -> Self {
        Segment {
            start,
            end,
            expression: expression.to_string(),
            intensity: 1.0,
            ease_in: 0,
            ease_out: 0,
            source: None,
        }
    }

    /// The same segment with its source expression given.
    pub fn from_source(mut self, source: &str) -> Self {
        self.source = Some(source.to_string());
        self
    }

    /// Whether the segment covers `frame`.
    pub fn contains(&self, frame: usize) -> bool {
        (self.start..self.end).contains(&frame)
    }
}

/// Checks a timeline: every segment non-empty, inside the video's `frames`, with intensity in
/// [0, 1] (NaN is not), known target and source expressions and eases that fit, and no two
/// overlapping. The message names every
/// problem at once (joined by `; `), each with its segment (numbered from 1 as stored).
pub fn check_segments(segments: &[Segment], frames: usize) -> Result<(), String> {
    let problems = timeline_problems(segments, frames);
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("; "))
    }
}

/// Every problem [`check_segments`] finds, one sentence each.
pub fn timeline_problems(segments: &[Segment], frames: usize) -> Vec<String> {
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by_key(|&i| (segments[i].start, segments[i].end));
    let mut problems = Vec::new();
    for &i in &order {
        let s = &segments[i];
        let name = format!("segment {} ({}–{})", i + 1, s.start, s.end);
        if s.start >= s.end {
            problems.push(format!(
                "{name}: it ends before it starts (end is one past the last frame)"
            ));
            continue;
        }
        if s.end > frames {
            problems.push(format!("{name}: the video has only {frames} frames"));
        }
        if !(0.0..=1.0).contains(&s.intensity) {
            problems.push(format!("{name}: intensity {} is outside 0–1", s.intensity));
        }
        if let Err(e) = s.expression.parse::<expression::Expression>() {
            problems.push(format!("{name}: {e}"));
        }
        if let Some(Err(e)) = s
            .source
            .as_deref()
            .filter(|&f| f != "auto")
            .map(str::parse::<expression::Expression>)
        {
            problems.push(format!("{name}: source {e}"));
        }
        if s.ease_in + s.ease_out > s.end - s.start {
            problems.push(format!(
                "{name}: ease-in {} + ease-out {} frames are longer than the segment's {}",
                s.ease_in,
                s.ease_out,
                s.end - s.start
            ));
        }
    }
    for pair in order.windows(2) {
        let (a, b) = (&segments[pair[0]], &segments[pair[1]]);
        if b.start < a.end {
            problems.push(format!(
                "segment {} ({}–{}) overlaps segment {} ({}–{}); segments may touch but not overlap",
                pair[0] + 1,
                a.start,
                a.end,
                pair[1] + 1,
                b.start,
                b.end
            ));
        }
    }
    problems
}

/// Settings of the expression transformation (Eq. 6), as stored with the project.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransformSettings {
    /// Half-width k of the smoothing window (frames −k … k around each frame; the paper: 1).
    pub window: usize,
    /// Weight α of the lip-correction term (the paper: 1000; our units: cm).
    pub alpha: f64,
    /// Mesh vertices whose 3-D positions the lip term holds (the paper: the four bounding the
    /// lips in the middle — MediaPipe ids 0, 13, 14, 17).
    pub key_vertices: Vec<usize>,
    /// What the lip term holds (docs/TRANSFORM.md).
    #[serde(default)]
    pub lip: LipTerm,
}

/// What the lip term of Eq. 6 holds the key lip vertices to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LipTerm {
    /// Where the speech put them, frame by frame (the paper): the expression cannot move them.
    Paper,
    /// The speech's motion plus the expression's steady offset (a smile's parting, an upper-lip
    /// raise, anger's press), averaged over about half a second so it carries no speech; where
    /// the source's lips touch, the output's touch too.
    #[default]
    Articulation,
}

impl Default for TransformSettings {
    fn default() -> Self {
        TransformSettings {
            window: 1,
            alpha: 1000.0,
            key_vertices: vec![0, 13, 14, 17],
            lip: LipTerm::default(),
        }
    }
}

/// The transformed weights v* of every frame, cached with what they were computed from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransformedCurves {
    /// SHA-256 over the segments, the settings, the models and the tracked weights; a cache
    /// whose fingerprint differs from the project's current one is stale.
    pub fingerprint: String,
    /// Per segment (in the project's order), the source expression used (given or detected).
    pub sources: Vec<String>,
    /// One entry per video frame: the 52 output weights (the tracked ones outside segments),
    /// empty where the face is absent.
    pub frames: Vec<Vec<f32>>,
}

/// A moodshift project.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Project {
    /// Schema version ([`SCHEMA`]).
    pub schema: u32,
    /// The source video.
    pub source: Source,
    /// The video stream.
    pub video: VideoSummary,
    /// Tracker settings.
    pub tracking: Tracking,
    /// The fit, once `moodshift track` has run.
    pub performance: Option<Performance>,
    /// Lighting and albedo, once estimated.
    #[serde(default)]
    pub appearance: Option<AppearanceRecord>,
    /// Expression segments on the timeline.
    pub segments: Vec<Segment>,
    /// Names of the expression mapping models in use.
    pub mapping_models: Vec<String>,
    /// Settings of the expression transformation.
    #[serde(default)]
    pub transform: TransformSettings,
    /// The transformed curves, when computed (`moodshift curves --transformed`, export).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transformed: Option<TransformedCurves>,
    /// The read-back of the last checked export (`moodshift export` / `transform`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readback: Option<readback::ReadbackRecord>,
    /// The strength calibration of the segments on this face (`export::strength`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub strength: Vec<strength::SegmentStrength>,
}

#[derive(Deserialize)]
struct Header {
    schema: u32,
}

impl Project {
    /// A new project for a video (probed and fingerprinted), to be saved at `project_path`.
    pub fn new(
        video: &Path,
        project_path: &Path,
        tracking: TrackerSettings,
    ) -> Result<Self, ProjectError> {
        let info = crate::media::probe(video).map_err(|e| ProjectError::Source(e.to_string()))?;
        let fingerprint = Fingerprint::of(video)?;
        let first = info.video.frames.pts.first().copied().unwrap_or(0);
        let tb = info.video.time_base;
        let frame_times = info
            .video
            .frames
            .pts
            .iter()
            .map(|&p| tb.seconds(p - first))
            .collect();
        Ok(Project {
            schema: SCHEMA,
            source: Source {
                path: relative_to(video, project_path),
                fingerprint,
            },
            video: VideoSummary {
                width: info.video.width,
                height: info.video.height,
                frames: info.frame_count(),
                frame_rate: (info.video.avg_frame_rate.num, info.video.avg_frame_rate.den),
                time_base: (tb.num, tb.den),
                rotation: info.video.rotation,
                frame_times,
            },
            tracking: Tracking::from_settings(&tracking),
            performance: None,
            appearance: None,
            segments: Vec::new(),
            mapping_models: Vec::new(),
            transform: TransformSettings::default(),
            transformed: None,
            readback: None,
            strength: Vec::new(),
        })
    }

    /// Loads a project; unknown or newer schemas and malformed files give a clear error (with
    /// the line and column of the problem), and so does a timeline that breaks the rules of
    /// [`check_segments`] (every problem at once).
    pub fn load(path: &Path) -> Result<Self, ProjectError> {
        let project = Self::parse(path)?;
        check_segments(&project.segments, project.video.frames).map_err(|problems| {
            ProjectError::Timeline {
                path: path.to_path_buf(),
                problems,
            }
        })?;
        Ok(project)
    }

    /// [`Project::load`] that keeps a timeline whatever its problems, for the commands that
    /// mend it (`moodshift segment set` / `remove`, which check it again before saving).
    pub fn load_to_mend(path: &Path) -> Result<Self, ProjectError> {
        Self::parse(path)
    }

    /// The project in the file, its timeline unchecked.
    fn parse(path: &Path) -> Result<Self, ProjectError> {
        let bytes = std::fs::read(path).map_err(|source| ProjectError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let said = |reason: &str| ProjectError::Malformed {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        let text = String::from_utf8(bytes).map_err(|_| {
            said("it is not text (a video or another binary file?); give the project's .ron file")
        })?;
        // A byte-order mark, as some editors save UTF-8, is not part of the project.
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
        if text.trim().is_empty() {
            return Err(said("the file is empty"));
        }
        // A problem at the very end of the text is a file cut off, not a bad value.
        let last_line = text.trim_end().lines().count();
        let malformed = |e: ron::error::SpannedError| {
            if e.code == ron::Error::Eof || e.span.end.line >= last_line {
                said("the file ends early (cut off while it was written or copied?)")
            } else {
                ProjectError::Malformed {
                    path: path.to_path_buf(),
                    reason: e.to_string(),
                }
            }
        };
        // Text that does not even open a structure is some other file; inside one, the parser's
        // place of the problem helps whoever edited it.
        let header: Header = ron::from_str(text).map_err(|e| {
            let opening = text
                .lines()
                .map(str::trim)
                .find(|l| !l.is_empty() && !l.starts_with("//"));
            if opening.is_some_and(|l| l.starts_with('(')) {
                malformed(e)
            } else {
                said("it does not start like a moodshift project (`(schema: …`)")
            }
        })?;
        if header.schema > SCHEMA {
            return Err(ProjectError::NewerSchema {
                path: path.to_path_buf(),
                found: header.schema,
            });
        }
        if header.schema == 0 {
            return Err(ProjectError::Malformed {
                path: path.to_path_buf(),
                reason: "schema 0 does not exist".into(),
            });
        }
        let mut project: Project = ron::from_str(text).map_err(malformed)?;
        project.compact();
        Ok(project)
    }

    /// Drops the parser's spare capacity from the per-frame lists (a list read grows by
    /// doubling: 52 weights take room for 64), which a long clip holds through an export.
    fn compact(&mut self) {
        self.video.frame_times.shrink_to_fit();
        if let Some(perf) = &mut self.performance {
            perf.frames.shrink_to_fit();
            perf.frames
                .iter_mut()
                .for_each(|f| f.weights.shrink_to_fit());
        }
        if let Some(curves) = &mut self.transformed {
            curves.frames.shrink_to_fit();
            curves.frames.iter_mut().for_each(|w| w.shrink_to_fit());
        }
    }

    /// The RON text of the project: structure indented, each list of numbers on one line and
    /// each frame of the performance on a line of its own.
    pub fn to_ron(&self) -> Result<String, ron::Error> {
        // The outline without the per-frame lists (a long clip's frames are most of the
        // project: they are written row by row into the one text, never copied whole).
        let outline = Project {
            performance: self.performance.as_ref().map(|p| Performance {
                camera: p.camera,
                identity: p.identity.clone(),
                identity_from: p.identity_from.clone(),
                mean_error_px: p.mean_error_px,
                mean_error_iod: p.mean_error_iod,
                frames: Vec::new(),
            }),
            transformed: self.transformed.as_ref().map(|t| TransformedCurves {
                fingerprint: t.fingerprint.clone(),
                sources: t.sources.clone(),
                frames: Vec::new(),
            }),
            schema: self.schema,
            source: self.source.clone(),
            video: self.video.clone(),
            tracking: self.tracking,
            appearance: self.appearance.clone(),
            segments: self.segments.clone(),
            mapping_models: self.mapping_models.clone(),
            transform: self.transform.clone(),
            readback: self.readback.clone(),
            strength: self.strength.clone(),
        };
        let config = ron::ser::PrettyConfig::new().depth_limit(2);
        let body = ron::ser::to_string_pretty(&outline, config)?;
        // Each frame on a line of its own; the performance's frames come first in the text.
        fn rows<T: Serialize>(out: &mut String, items: &[T]) -> Result<(), ron::Error> {
            out.push_str("frames: [\n");
            for item in items {
                out.push_str("            ");
                out.push_str(&ron::ser::to_string(item)?);
                out.push_str(",\n");
            }
            out.push_str("        ]");
            Ok(())
        }
        const EMPTY: &str = "frames: []";
        let mut text =
            format!("// moodshift project (schema {SCHEMA}); format: docs/PROJECT_FORMAT.md\n");
        let mut rest = body.as_str();
        if let Some(p) = &self.performance
            && let Some(at) = rest.find(EMPTY)
        {
            text.push_str(&rest[..at]);
            rows(&mut text, &p.frames)?;
            rest = &rest[at + EMPTY.len()..];
        }
        if let Some(t) = &self.transformed
            && let Some(at) = rest.rfind(EMPTY)
        {
            text.push_str(&rest[..at]);
            rows(&mut text, &t.frames)?;
            rest = &rest[at + EMPTY.len()..];
        }
        text.push_str(rest);
        text.push('\n');
        Ok(text)
    }

    /// Saves atomically: writes a temporary file beside `path`, flushes it, keeps the previous
    /// version as `path.bak` and renames the new one into place. A crash at any point leaves the
    /// previous project file whole.
    pub fn save(&self, path: &Path) -> Result<(), ProjectError> {
        // A read-only project is refused before anything (the new text, the backup) is written.
        if std::fs::metadata(path).is_ok_and(|m| m.permissions().readonly()) {
            return Err(ProjectError::ReadOnly {
                path: path.to_path_buf(),
            });
        }
        let temp = self.write_temp(path)?;
        install(temp, path)
    }

    /// The first half of [`Project::save`]: the new text, flushed, in a temporary file beside
    /// `path`.
    fn write_temp(&self, path: &Path) -> Result<tempfile::NamedTempFile, ProjectError> {
        use std::io::Write;
        let io = |source| ProjectError::Io {
            path: path.to_path_buf(),
            source,
        };
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let dir = dir.unwrap_or_else(|| Path::new("."));
        let mut temp = tempfile::Builder::new()
            .prefix(".moodshift-project-")
            .suffix(".partial")
            .tempfile_in(dir)
            .map_err(|e| io(without_temp_path(e)))?;
        let text = self.to_ron().map_err(|e| ProjectError::Malformed {
            path: path.to_path_buf(),
            reason: format!("cannot be written: {e}"),
        })?;
        temp.write_all(text.as_bytes()).map_err(io)?;
        temp.as_file().sync_all().map_err(io)?;
        Ok(temp)
    }

    /// The source video's path, resolved against the project file's folder.
    pub fn source_path(&self, project_path: &Path) -> PathBuf {
        let base = project_path.parent().unwrap_or_else(|| Path::new(""));
        base.join(&self.source.path)
    }

    /// Re-points the source path for saving the project at `to` instead of `from` (save as):
    /// the same video, relative to the new folder when possible.
    pub fn move_to(&mut self, from: &Path, to: &Path) {
        self.source.path = relative_to(&self.source_path(from), to);
    }

    /// Checks that the source video is where the project says and unchanged.
    pub fn verify_source(&self, project_path: &Path) -> Result<PathBuf, ProjectError> {
        let video = self.source_path(project_path);
        if !video.exists() {
            return Err(ProjectError::Source(format!(
                "the project's video {} is missing (moved or deleted?); put it back or edit \
                 source.path in {}",
                video.display(),
                project_path.display()
            )));
        }
        self.source.fingerprint.check(&video)?;
        Ok(video)
    }
}

/// The OS error under the temporary-file crate's "… at path …" wrapper, which names our
/// temporary file rather than the user's project.
fn without_temp_path(e: std::io::Error) -> std::io::Error {
    let code = e
        .get_ref()
        .and_then(|inner| inner.source())
        .and_then(|s| s.downcast_ref::<std::io::Error>())
        .and_then(std::io::Error::raw_os_error);
    match (e.raw_os_error(), code) {
        (None, Some(code)) => std::io::Error::from_raw_os_error(code),
        _ => e,
    }
}

/// The second half of [`Project::save`]: keep the old file as `.bak`, rename the new one in.
fn install(temp: tempfile::NamedTempFile, path: &Path) -> Result<(), ProjectError> {
    let io = |source| ProjectError::Io {
        path: path.to_path_buf(),
        source,
    };
    // The temporary file is private (0600); the project gets the old file's permissions, or
    // the usual 0644 for a new one.
    let permissions = match std::fs::metadata(path) {
        Ok(meta) => {
            rotate_backup(path)?;
            meta.permissions()
        }
        Err(_) => {
            use std::os::unix::fs::PermissionsExt;
            std::fs::Permissions::from_mode(0o644)
        }
    };
    temp.as_file().set_permissions(permissions).map_err(io)?;
    temp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

/// Copies the project at `path` to its backup: whole into a temporary file first, renamed over
/// the old backup only when complete, so a failed copy (a full disk) keeps the last good one.
fn rotate_backup(path: &Path) -> Result<(), ProjectError> {
    let backup = backup_path(path);
    let mut partial = backup.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let copied = std::fs::copy(path, &partial)
        .and_then(|_| std::fs::File::open(&partial)?.sync_all())
        .and_then(|_| std::fs::rename(&partial, &backup));
    copied.map_err(|source| {
        let _ = std::fs::remove_file(&partial);
        ProjectError::Io {
            path: backup,
            source,
        }
    })
}

/// `path.bak`: the previous version kept by [`Project::save`].
pub fn backup_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".bak");
    PathBuf::from(name)
}

/// `video` relative to the folder of `project` when both are on the same root, else absolute.
fn relative_to(video: &Path, project: &Path) -> PathBuf {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let video = abs(video);
    let base = abs(project)
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let (v, b): (Vec<_>, Vec<_>) = (video.components().collect(), base.components().collect());
    let common = v.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return video;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &v[common..] {
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_timeline_reports_every_problem_at_once() {
        let mut bad = Segment::new(10, 40, "happy");
        bad.intensity = f32::NAN;
        let mut long = Segment::new(50, 200, "sad");
        long.intensity = 7.0;
        let overlapping = Segment::new(30, 45, "angry");
        let err = check_segments(&[bad, long, overlapping], 120).unwrap_err();
        for part in [
            "segment 1 (10–40): intensity NaN is outside 0–1",
            "segment 2 (50–200): the video has only 120 frames",
            "segment 2 (50–200): intensity 7 is outside 0–1",
            "segment 1 (10–40) overlaps segment 3 (30–45)",
        ] {
            assert!(err.contains(part), "{part}: {err}");
        }
        assert_eq!(err.lines().count(), 1);
        assert!(check_segments(&[Segment::new(0, 10, "happy")], 120).is_ok());
    }

    fn sample(dir: &Path) -> (Project, PathBuf) {
        let video = dir.join("carphone.mp4");
        std::fs::copy(crate::samples::carphone(), &video).unwrap();
        let path = dir.join("p.ron");
        (
            Project::new(&video, &path, TrackerSettings::default()).unwrap(),
            path,
        )
    }

    #[test]
    fn a_crash_before_the_rename_leaves_the_old_project_whole() {
        let dir = tempfile::tempdir().unwrap();
        let (project, path) = sample(dir.path());
        project.save(&path).unwrap();
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(
            mode & 0o777,
            0o644,
            "a new project is readable like any document"
        );
        let before = std::fs::read(&path).unwrap();
        let mut changed = project.clone();
        changed.mapping_models.push("new".into());
        // The process dies after writing the temporary file: it stays behind, unrenamed.
        let temp = changed.write_temp(&path).unwrap();
        let left = temp.into_temp_path().keep().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert_eq!(Project::load(&path).unwrap(), project);
        assert!(
            left.file_name()
                .unwrap()
                .to_string_lossy()
                .ends_with(".partial")
        );
        // The next save succeeds and only replaces the project.
        changed.save(&path).unwrap();
        assert_eq!(Project::load(&path).unwrap(), changed);
        assert_eq!(std::fs::read(backup_path(&path)).unwrap(), before);
    }

    #[test]
    fn source_path_is_relative_to_the_project() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("projects");
        std::fs::create_dir(&sub).unwrap();
        let video = dir.path().join("carphone.mp4");
        std::fs::copy(crate::samples::carphone(), &video).unwrap();
        let path = sub.join("p.ron");
        let project = Project::new(&video, &path, TrackerSettings::default()).unwrap();
        assert_eq!(project.source.path, Path::new("../carphone.mp4"));
        assert_eq!(
            std::fs::canonicalize(project.source_path(&path)).unwrap(),
            std::fs::canonicalize(&video).unwrap()
        );
        // The whole folder can move: the relative path still finds the video.
        project.save(&path).unwrap();
        let moved = tempfile::tempdir().unwrap();
        std::fs::rename(&video, moved.path().join("carphone.mp4")).unwrap();
        std::fs::create_dir(moved.path().join("projects")).unwrap();
        std::fs::rename(&path, moved.path().join("projects/p.ron")).unwrap();
        let moved_path = moved.path().join("projects/p.ron");
        let loaded = Project::load(&moved_path).unwrap();
        assert!(loaded.verify_source(&moved_path).is_ok());
    }
}
