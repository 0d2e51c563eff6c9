//! `moodshift track`: landmarks for every frame (into the sidecar, resumable), then the fit of the
//! whole clip into the project file.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use super::landmarks::{self, sidecar_path};
use super::{Performance, Project, ProjectError};
use crate::face::Template;
use crate::fit::{FitSettings, fit_clip_with_identity};
use crate::track::{FaceLandmarks, Resume, track_frames};

/// What a `track` run did.
#[derive(Clone, Debug)]
pub struct TrackReport {
    /// Frames that were already tracked when the run started (a resumed run).
    pub resumed_at: usize,
    /// Frames in the video.
    pub frames: usize,
    /// Frames with a face.
    pub found: usize,
    /// Mean reprojection error: pixels, and fraction of the interocular distance.
    pub mean_error: Option<(f64, f64)>,
    /// Wall time of the fit, milliseconds per frame.
    pub fit_ms_per_frame: f64,
    /// Frames of this run the decoder could not give (a damaged stream), with their times in
    /// seconds: tracked as no face, so the export passes them through unedited.
    pub damaged: Vec<(usize, f64)>,
}

impl TrackReport {
    /// One line on the damaged frames, if any: how many, the first few with their times.
    pub fn damaged_summary(&self) -> Option<String> {
        const SHOWN: usize = 5;
        if self.damaged.is_empty() {
            return None;
        }
        let mut listed: Vec<String> = self
            .damaged
            .iter()
            .take(SHOWN)
            .map(|(i, t)| format!("{i} ({t:.2} s)"))
            .collect();
        if self.damaged.len() > SHOWN {
            listed.push(format!("and {} more", self.damaged.len() - SHOWN));
        }
        let n = self.damaged.len();
        Some(format!(
            "{n} frame{} could not be decoded (the video stream is damaged there): {}; {} \
             tracked as no face, and an export, which cannot decode {} either, leaves {} out \
             (players show the frame before)",
            if n == 1 { "" } else { "s" },
            listed.join(", "),
            if n == 1 { "it is" } else { "they are" },
            if n == 1 { "it" } else { "them" },
            if n == 1 { "it" } else { "them" },
        ))
    }
}

/// Tracks the project's video (continuing an interrupted run from its sidecar), fits the clip
/// and saves the project. `progress` gets (frames tracked, total); `cancel` stops the tracking
/// with the frames so far kept for the next run.
pub fn track_project(
    project_path: &Path,
    progress: &dyn Fn(usize, usize),
    cancel: &AtomicBool,
) -> Result<TrackReport, ProjectError> {
    track_project_with_identity(project_path, None, progress, cancel)
}

/// [`track_project`] with the subject's identity (neutral face) taken from another tracked
/// project of the same person — ideally a neutral shot — instead of estimated from this clip, so
/// that an expression held through the whole clip shows in its weights rather than being
/// absorbed into the face.
pub fn track_project_with_identity(
    project_path: &Path,
    identity_from: Option<&Path>,
    progress: &dyn Fn(usize, usize),
    cancel: &AtomicBool,
) -> Result<TrackReport, ProjectError> {
    let mut project = Project::load(project_path)?;
    let lent = match identity_from {
        Some(other) => {
            let performance = Project::load(other)?.performance.ok_or_else(|| {
                ProjectError::Identity(format!(
                    "{}: not tracked, so it has no identity to lend (run `moodshift track` on \
                     it first)",
                    other.display()
                ))
            })?;
            Some((other.to_path_buf(), performance.identity))
        }
        None => None,
    };
    let video = project.verify_source(project_path)?;
    let total = project.video.frames;
    let settings = project.tracking.settings();
    let points = settings.model.points();
    let opened = landmarks::open(
        &sidecar_path(project_path),
        points,
        total,
        &project.source.fingerprint.sha256,
    )?;
    let mut frames = opened.frames;
    let mut writer = opened.writer;
    let resumed_at = frames.len();
    let mut damaged = Vec::new();
    if frames.len() < total {
        let last = frames
            .iter()
            .enumerate()
            .rev()
            .find_map(|(i, f)| f.as_ref().map(|f| (i, f.points.clone())));
        let resume = Resume {
            frame: frames.len(),
            last_seen: last.map(|(i, p)| (p, i + 1 == frames.len())),
        };
        let mut failure: Option<ProjectError> = None;
        let result = track_frames(
            &video,
            settings,
            &resume,
            &mut |index, face: Option<FaceLandmarks>| {
                let written = writer.append(index, face.as_ref()).and_then(|()| {
                    if index % 64 == 63 {
                        writer.flush()
                    } else {
                        Ok(())
                    }
                });
                if let Err(e) = written {
                    failure = Some(e);
                    return Err(crate::track::TrackError::Inference(
                        "sidecar write failed".into(),
                    ));
                }
                frames.push(face);
                Ok(())
            },
            progress,
            cancel,
        );
        writer.flush()?;
        if let Some(e) = failure {
            return Err(e);
        }
        let pass = result?;
        damaged = pass
            .damaged
            .iter()
            .map(|&i| (i, pass.info.frame_time(i).unwrap_or(0.0)))
            .collect();
    }
    let found = frames.iter().filter(|f| f.is_some()).count();
    let start = Instant::now();
    let views: Vec<Option<&[[f32; 3]]>> = crate::track::point_sets(&frames);
    let (w, h) = (project.video.width, project.video.height);
    let fit = fit_clip_with_identity(
        &Template::bundled(),
        &views,
        w,
        h,
        FitSettings::default(),
        lent.as_ref().map(|(_, n)| &n[..]),
    );
    let fit_ms_per_frame = start.elapsed().as_secs_f64() * 1000.0 / total.max(1) as f64;
    let mean_error = fit.as_ref().and_then(|f| f.mean_error());
    // A new fit invalidates an earlier appearance estimate (it was made on the old mesh).
    project.appearance = None;
    project.performance = fit.map(|fit| {
        let (px, iod) = fit.mean_error().unwrap_or((0.0, 0.0));
        Performance {
            camera: fit.camera,
            identity: fit.neutral,
            identity_from: lent.as_ref().map(|(p, _)| p.clone()),
            mean_error_px: px,
            mean_error_iod: iod,
            frames: fit.frames,
        }
    });
    project.save(project_path)?;
    Ok(TrackReport {
        resumed_at,
        frames: total,
        found,
        mean_error,
        fit_ms_per_frame,
        damaged,
    })
}
