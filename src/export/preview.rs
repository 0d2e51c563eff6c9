//! The interactive preview of one frame of the edit, as a viewer shows it while the timeline is
//! being shaped: seek and decode the frame, transform just that frame (its segment's window)
//! from the timeline as it is now — saved or not — and composite it. The result is the frame
//! `moodshift export` writes for the same timeline.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use anyhow::Context;
use image::RgbImage;

use crate::appearance::clip::{AppearanceSettings, ProjectRenderer};
use crate::composite::FaceCompositor;
use crate::export::video::{AppearanceKind, compositor_for};
use crate::fit::{FrameFit, Presence};
use crate::mapping::{Expression, ModelSet};
use crate::media::FrameReader;
use crate::project::strength::tracked_fingerprint;
use crate::project::{Project, Segment};
use crate::transform::{Transformer, present_weights, segment_source, segment_strength};

/// Memory for recently decoded frames (about 45 frames of 1280×720).
pub const CACHE_BYTES: usize = 128 << 20;

/// One previewed frame.
#[derive(Clone, Debug)]
pub struct PreviewFrame {
    /// Frame index.
    pub index: usize,
    /// The decoded frame.
    pub source: RgbImage,
    /// The frame with the timeline applied (equal to `source` where nothing changes).
    pub result: RgbImage,
    /// Whether `result` differs from `source` (inside a segment, with a face).
    pub edited: bool,
    /// The tracked mesh in image coordinates (x, y, depth), when the frame has a face.
    pub tracked_mesh: Option<Vec<[f32; 3]>>,
    /// The mesh with the output weights, when the frame has a face.
    pub target_mesh: Option<Vec<[f32; 3]>>,
    /// The frame's output weights (the tracked ones outside segments), when it has a face.
    pub weights: Option<Vec<f32>>,
}

/// A tracked project opened for previewing: its video, the subject's compositor and
/// transformer, the clip's estimated appearance.
pub struct Preview {
    reader: FrameReader,
    compositor: FaceCompositor,
    transformer: Transformer,
    frames: Vec<FrameFit>,
    present: Vec<Vec<f32>>,
    /// The performance's fingerprint, for the segments' strength calibrations.
    tracked: String,
    /// Detected source expressions of `auto` segments, by (start, end).
    detected: HashMap<(usize, usize), Option<Expression>>,
    /// Recently decoded frames, newest last (scrubbing back and forth decodes each once).
    cache: VecDeque<(usize, RgbImage)>,
    /// How many frames the cache keeps.
    cache_frames: usize,
    /// Estimating the clip's lighting and albedo when opening, ms.
    pub appearance_ms: f64,
}

impl Preview {
    /// Opens a tracked project (in memory, saved at or to be saved at `project_path`) for
    /// previewing; estimates the clip's appearance.
    pub fn open(
        project: &Project,
        project_path: &Path,
        kind: AppearanceKind,
    ) -> anyhow::Result<Self> {
        let perf = project
            .performance
            .as_ref()
            .context("the project has no tracking yet; track it first")?;
        let mut renderer =
            ProjectRenderer::new(project, project_path, &AppearanceSettings::default())?;
        let compositor = compositor_for(perf, &mut renderer, kind)?;
        let video = project.verify_source(project_path)?;
        Ok(Preview {
            reader: FrameReader::open(&video)?,
            compositor,
            transformer: Transformer::new(&perf.identity, &project.transform),
            frames: perf.frames.clone(),
            present: present_weights(project),
            tracked: tracked_fingerprint(perf),
            detected: HashMap::new(),
            cache: VecDeque::new(),
            cache_frames: (CACHE_BYTES
                / (3 * project.video.width as usize * project.video.height as usize).max(1))
            .clamp(1, 256),
            appearance_ms: renderer.estimate_ms,
        })
    }

    /// Sets how many recently decoded frames are kept (0: none; benchmarks of the decode).
    pub fn set_cache_frames(&mut self, frames: usize) {
        self.cache_frames = frames;
        while self.cache.len() > frames {
            self.cache.pop_front();
        }
    }

    /// Frames of the video.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Frame `n` as decoded (no edit), from the cache of recent frames when it is there.
    pub fn source(&mut self, n: usize) -> anyhow::Result<RgbImage> {
        if let Some(k) = self.cache.iter().position(|(i, _)| *i == n) {
            let hit = self.cache.remove(k).expect("found");
            self.cache.push_back((n, hit.1.clone()));
            return Ok(hit.1);
        }
        let image = self.reader.frame(n)?.image;
        if self.cache_frames > 0 {
            if self.cache.len() >= self.cache_frames {
                self.cache.pop_front();
            }
            self.cache.push_back((n, image.clone()));
        }
        Ok(image)
    }

    /// The output weights of frame `n` under `project`'s timeline: the transformed ones inside
    /// a segment, the tracked ones elsewhere; none without a face.
    pub fn weights(
        &mut self,
        project: &Project,
        models: &ModelSet,
        n: usize,
    ) -> anyhow::Result<Option<Vec<f32>>> {
        let tracked = match self.present.get(n) {
            Some(w) if !w.is_empty() => w.clone(),
            _ => return Ok(None),
        };
        let Some((number, segment)) = project
            .segments
            .iter()
            .enumerate()
            .find(|(_, s)| s.contains(n))
        else {
            return Ok(Some(tracked));
        };
        let Some(source) = self.source_of(project, models, number, segment)? else {
            return Ok(Some(tracked));
        };
        let target: Expression = segment
            .expression
            .parse()
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("segment {}", number + 1))?;
        let route = models
            .route(source, target)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("segment {}", number + 1))?;
        let solved = self.transformer.segment_part(
            segment,
            &route,
            &self.present,
            n..n + 1,
            &segment_strength(project, segment, source, &self.tracked),
        )?;
        Ok(Some(
            solved
                .into_iter()
                .next()
                .map_or(tracked, |(_, weights)| weights),
        ))
    }

    fn source_of(
        &mut self,
        project: &Project,
        models: &ModelSet,
        number: usize,
        segment: &Segment,
    ) -> anyhow::Result<Option<Expression>> {
        if let Some(name) = segment.source.as_deref().filter(|s| *s != "auto") {
            return Ok(Some(name.parse().map_err(anyhow::Error::msg)?));
        }
        let key = (segment.start, segment.end);
        if let Some(found) = self.detected.get(&key) {
            return Ok(*found);
        }
        let found = segment_source(project, models, number)?;
        self.detected.insert(key, found);
        Ok(found)
    }

    /// Frame `n`: decoded, transformed under `project`'s timeline and composited.
    pub fn frame(
        &mut self,
        project: &Project,
        models: &ModelSet,
        n: usize,
    ) -> anyhow::Result<PreviewFrame> {
        let source = self.source(n)?;
        let mut result = source.clone();
        let weights = self.weights(project, models, n)?;
        let fit = &self.frames[n];
        let (mut tracked_mesh, mut target_mesh, mut edited) = (None, None, false);
        if let (Some(pose), Some(w)) = (fit.pose.as_ref(), weights.as_ref())
            && fit.presence != Presence::Absent
        {
            tracked_mesh = Some(self.compositor.project(pose, &fit.weights));
            target_mesh = Some(self.compositor.project(pose, w));
            if *w != fit.weights {
                edited = self
                    .compositor
                    .compose(&mut result, pose, &fit.weights, w, fit.irises_px.as_ref())
                    .is_some();
            }
        }
        Ok(PreviewFrame {
            index: n,
            source,
            result,
            edited,
            tracked_mesh,
            target_mesh,
            weights,
        })
    }
}
