//! The edited video: every frame inside a segment re-composited with its transformed weights,
//! streamed through the media pipeline (original audio copied packet for packet, every
//! timestamp kept); frames outside segments and frames without a face pass through untouched.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use image::RgbImage;

use crate::appearance::clip::{AppearanceSettings, ProjectRenderer};
use crate::composite::mouth::{MouthBank, MouthShape, choose_donors};
use crate::composite::{Composite, FaceAppearance, FaceCompositor};
use crate::face::Template;
use crate::face::rig::Rig;
use crate::fit::{FrameFit, Pose, Presence};
use crate::mapping::ModelSet;
use crate::media::pipeline::{Edit, FrameProcessor, Progress, TranscodeOptions, TranscodeReport};
use crate::media::{EncodeSettings, VideoFrame, transcode};
use crate::project::{Performance, Project};

/// Which appearance model re-renders the face.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum AppearanceKind {
    /// The frame's own pixels carried onto the new geometry and relit (default).
    #[default]
    Warp,
    /// The clip's static albedo under the SH lighting (the paper's model).
    Albedo,
}

/// The per-frame work of an expression export: the project's tracked and transformed curves
/// (borrowed, so a long clip costs a byte a frame here) and which frames change.
pub struct ExpressionEdit<'p> {
    compositor: FaceCompositor,
    tracked: &'p [FrameFit],
    targets: &'p [Vec<f32>],
    edited: Vec<bool>,
}

impl<'p> ExpressionEdit<'p> {
    /// The edit of a tracked project whose transformed curves are current (see
    /// [`crate::transform::ensure_transformed`]), with the clip's appearance estimated by
    /// `renderer`.
    pub fn new(
        project: &'p Project,
        renderer: &mut ProjectRenderer,
        kind: AppearanceKind,
    ) -> anyhow::Result<Self> {
        let perf = project
            .performance
            .as_ref()
            .context("the project has no tracking yet; run `moodshift track` first")?;
        Self::with_compositor(project, compositor_for(perf, renderer, kind)?)
    }

    /// [`ExpressionEdit::new`] with the project's compositor made already ([`compositor_for`]).
    pub fn with_compositor(
        project: &'p Project,
        compositor: FaceCompositor,
    ) -> anyhow::Result<Self> {
        let perf = project
            .performance
            .as_ref()
            .context("the project has no tracking yet; run `moodshift track` first")?;
        let curves = project
            .transformed
            .as_ref()
            .context("the project's transformation has not been computed")?;
        let edited = perf
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let inside = project.segments.iter().any(|s| s.contains(i));
                inside
                    && f.presence != Presence::Absent
                    && f.pose.is_some()
                    && curves.frames.get(i).is_some_and(|t| *t != f.weights)
            })
            .collect();
        Ok(ExpressionEdit {
            compositor,
            tracked: &perf.frames,
            targets: &curves.frames,
            edited,
        })
    }

    /// Frames the edit changes.
    pub fn edited_frames(&self) -> usize {
        self.edited.iter().filter(|&&e| e).count()
    }

    /// Whether the edit changes frame `index`.
    fn changes(&self, index: usize) -> bool {
        self.edited.get(index).copied().unwrap_or(false)
    }

    /// Frame `index`'s pose, tracked and target weights, when the edit changes it.
    fn frame(&self, index: usize) -> Option<(&FrameFit, &Pose, &[f32])> {
        if !self.changes(index) {
            return None;
        }
        let tracked = &self.tracked[index];
        Some((tracked, tracked.pose.as_ref()?, &self.targets[index]))
    }

    /// The target mesh of frame `index` in image coordinates, when the frame is edited.
    pub fn target_points(&self, index: usize) -> Option<Vec<[f32; 3]>> {
        let (_, pose, target) = self.frame(index)?;
        Some(self.compositor.project(pose, target))
    }

    /// Re-composites frame `index` in place; none when the frame is not edited.
    pub fn compose(&self, index: usize, image: &mut RgbImage) -> Option<Composite> {
        let (tracked, pose, target) = self.frame(index)?;
        self.compositor.compose(
            image,
            pose,
            &tracked.weights,
            target,
            tracked.irises_px.as_ref(),
        )
    }
}

impl FrameProcessor for ExpressionEdit<'_> {
    fn wants_frame(&self, index: usize) -> bool {
        self.changes(index)
    }

    fn process(&self, frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        Ok(match self.compose(frame.index, &mut frame.image) {
            Some(c) => Edit::Region(c.rect),
            None => Edit::Unchanged,
        })
    }
}

/// The compositor of a tracked performance: the rig adapted to its identity, its camera, the
/// clip's lighting, the chosen appearance and the clip's mouth bank (its donor frames decoded by
/// `renderer`).
pub fn compositor_for(
    perf: &Performance,
    renderer: &mut ProjectRenderer,
    kind: AppearanceKind,
) -> anyhow::Result<FaceCompositor> {
    let template = Template::bundled();
    let rig = Rig::for_subject(&template, &perf.identity);
    let appearance = match kind {
        AppearanceKind::Warp => FaceAppearance::Warp,
        AppearanceKind::Albedo => FaceAppearance::Albedo(renderer.appearance.albedo.clone()),
    };
    let compositor = FaceCompositor::new(
        template,
        rig,
        perf.camera,
        renderer.appearance.lighting,
        appearance,
    );
    let shapes: Vec<(usize, MouthShape)> = perf
        .frames
        .iter()
        .enumerate()
        .filter(|(_, f)| f.presence == Presence::Tracked)
        .filter_map(|(i, f)| Some((i, compositor.mouth_shape(f.pose.as_ref()?, &f.weights))))
        .collect();
    let mut donors = Vec::new();
    for i in choose_donors(&shapes) {
        let f = &perf.frames[i];
        let Some(pose) = f.pose.as_ref() else {
            continue;
        };
        let image = renderer
            .decode(i)
            .with_context(|| format!("decoding mouth donor frame {i}"))?;
        donors.push(compositor.donor(i, &image, pose, &f.weights));
    }
    Ok(compositor.with_mouths(MouthBank::new(donors)))
}

/// Options of [`export_project`].
pub struct ExportOptions<'a> {
    /// Encoder settings.
    pub settings: EncodeSettings,
    /// Appearance model.
    pub appearance: AppearanceKind,
    /// Replace an existing output.
    pub overwrite: bool,
    /// Calibrate each segment's strength on this face before the export (`export::strength`;
    /// cached in the project); off drops the project's calibrations.
    pub calibrate: bool,
    /// Stops the export (the partial file is removed).
    pub cancel: Option<&'a AtomicBool>,
    /// Called after each frame is written.
    pub progress: Option<&'a (dyn Fn(Progress) + Sync)>,
}

/// What an export did.
pub struct ExportReport {
    /// The transcode.
    pub transcode: TranscodeReport,
    /// Frames whose face was replaced.
    pub edited: usize,
    /// Whether the transformation was computed now (else the project's cache was current).
    pub transformed_now: bool,
    /// Estimating the clip's lighting and albedo, ms.
    pub appearance_ms: f64,
    /// Segments (from 0) whose strength was calibrated now.
    pub calibrated: Vec<usize>,
    /// Calibrating them, ms.
    pub calibrate_ms: f64,
}

/// Exports a tracked project with its timeline applied to `output`: the transformation is
/// brought up to date (and cached in the project file), the appearance estimated, and the
/// video streamed through [`ExpressionEdit`].
pub fn export_project(
    project_path: &Path,
    output: &Path,
    models: &ModelSet,
    options: &ExportOptions<'_>,
) -> anyhow::Result<ExportReport> {
    let mut project = Project::load(project_path)?;
    let video = project.verify_source(project_path)?;
    let dropped = !options.calibrate && !project.strength.is_empty();
    if dropped {
        project.strength.clear();
    }
    let mut transformed_now = crate::transform::ensure_transformed(&mut project, models)?;
    let mut renderer =
        ProjectRenderer::new(&project, project_path, &AppearanceSettings::default())?;
    let perf = project
        .performance
        .as_ref()
        .context("the project has no tracking yet; run `moodshift track` first")?;
    let compositor = compositor_for(perf, &mut renderer, options.appearance)?;
    let started = std::time::Instant::now();
    let calibrated = if options.calibrate {
        super::strength::calibrate(&mut project, models, &compositor, &mut |n| {
            renderer.decode(n)
        })?
    } else {
        Vec::new()
    };
    let calibrate_ms = started.elapsed().as_secs_f64() * 1e3;
    if !calibrated.is_empty() {
        transformed_now |= crate::transform::ensure_transformed(&mut project, models)?;
    }
    if transformed_now || dropped {
        project.save(project_path)?;
    }
    // The renderer's copy of the tracked frames is not needed while streaming.
    let appearance_ms = renderer.estimate_ms;
    drop(renderer);
    let edit = ExpressionEdit::with_compositor(&project, compositor)?;
    let transcode = transcode(
        &video,
        output,
        &edit,
        &TranscodeOptions {
            settings: options.settings.clone(),
            overwrite: options.overwrite,
            cancel: options.cancel,
            progress: options.progress,
        },
    )?;
    Ok(ExportReport {
        transcode,
        edited: edit.edited_frames(),
        transformed_now,
        appearance_ms,
        calibrated,
        calibrate_ms,
    })
}
