//! The editor window: menus, toolbar, viewer, timeline, segment inspector, curves panel,
//! dialogs and keyboard shortcuts, over one open [`Document`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use eframe::egui;
use egui::{Key, Modifiers};
use moodshift::export::curves::CurveFormat;
use moodshift::export::video::AppearanceKind;
use moodshift::mapping::ModelSet;
use moodshift::media::{EncodeSettings, Preset};
use moodshift::project::Segment;

use crate::curves::CurvesPanel;
use crate::document::{Document, has_recovery};
use crate::jobs::{Job, JobEnd, JobKind};
use crate::recent::Recent;
use crate::timeline::{Timeline, TimelineEvent, TimelineView, expression_colour, fit_eases};
use crate::viewer::Viewer;
use crate::worker::{Reply, Worker, thumbnails};

/// Export quality presets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// Fast to write, larger and softer (x264 veryfast, CRF 23).
    Draft,
    /// Visually transparent (x264 medium, CRF 18).
    Standard,
    /// Slow, for the final master (x264 slow, CRF 15).
    High,
}

impl Quality {
    /// The encoder settings of the preset.
    pub fn settings(self) -> EncodeSettings {
        let (preset, crf) = match self {
            Quality::Draft => (Preset::Veryfast, 23.0),
            Quality::Standard => (Preset::Medium, 18.0),
            Quality::High => (Preset::Slow, 15.0),
        };
        EncodeSettings {
            crf,
            preset,
            ..EncodeSettings::default()
        }
    }

    fn label(self) -> &'static str {
        match self {
            Quality::Draft => "Draft (fast)",
            Quality::Standard => "Standard",
            Quality::High => "High (slow)",
        }
    }
}

/// The export dialog's fields.
pub struct ExportDialog {
    /// Whether the dialog is open.
    pub open: bool,
    /// Where the video goes.
    pub video_path: String,
    /// Encoder preset.
    pub quality: Quality,
    /// Appearance model of the re-rendered face.
    pub appearance: AppearanceKind,
    /// Replace an existing file.
    pub overwrite: bool,
    /// Where the curves go.
    pub curves_path: String,
    /// Format of the curves.
    pub curves_format: CurveFormat,
    /// The curves with the timeline applied (else as tracked).
    pub curves_transformed: bool,
    /// Where the EXR passes of the frame under the playhead go.
    pub exr_path: String,
}

/// Playback state.
struct Playback {
    /// Frames per second of video time per second of wall time (negative: backwards).
    speed: f64,
    started: Instant,
    from: usize,
    /// Times frames were put on screen, for the real rate.
    shown: Vec<Instant>,
}

/// The editor's whole state.
pub struct Editor {
    doc: Option<Document>,
    /// The frame under the playhead.
    pub playhead: usize,
    /// The selected segment.
    pub selected: Option<usize>,
    /// Expression given to segments created on the timeline or with I/O.
    pub new_expression: String,
    /// The viewer.
    pub viewer: Viewer,
    timeline: Timeline,
    curves: CurvesPanel,
    worker: Option<Worker>,
    requested: Option<(usize, Vec<Segment>)>,
    thumbs: Option<Receiver<Reply>>,
    thumbnails: BTreeMap<usize, egui::TextureHandle>,
    curves_requested: Option<Vec<Segment>>,
    curves_revision: u64,
    output_curves: Option<Vec<Vec<f32>>>,
    job: Option<Job>,
    status: Option<(String, bool)>,
    startup: Option<PathBuf>,
    open_text: String,
    open_dialog: bool,
    save_as_text: String,
    save_as_dialog: bool,
    /// The export dialog.
    pub export: ExportDialog,
    recovery_prompt: bool,
    close_prompt: bool,
    /// A file to open once the user has decided about the unsaved changes.
    pending_open: Option<PathBuf>,
    /// The playhead position the timeline last scrolled to.
    followed: Option<usize>,
    allow_close: bool,
    playing: Option<Playback>,
    mark_in: Option<usize>,
    /// How often unsaved changes are written to the autosave file.
    pub autosave_every: Duration,
    last_autosave: Instant,
    recent: Recent,
    title: String,
    latency_ms: Option<f64>,
    ui_frames: Vec<Instant>,
}

impl Editor {
    /// An editor that opens `path` (a project or a video) when it first draws, keeping its
    /// recent-files list in `config_dir`.
    pub fn new(path: Option<PathBuf>, config_dir: Option<PathBuf>) -> Editor {
        Editor {
            doc: None,
            playhead: 0,
            selected: None,
            new_expression: "happy".into(),
            viewer: Viewer::default(),
            timeline: Timeline::default(),
            curves: CurvesPanel::default(),
            worker: None,
            requested: None,
            thumbs: None,
            thumbnails: BTreeMap::new(),
            curves_requested: None,
            curves_revision: 0,
            output_curves: None,
            job: None,
            status: None,
            startup: path,
            open_text: String::new(),
            open_dialog: false,
            save_as_text: String::new(),
            save_as_dialog: false,
            export: ExportDialog {
                open: false,
                video_path: String::new(),
                quality: Quality::Standard,
                appearance: AppearanceKind::Warp,
                overwrite: false,
                curves_path: String::new(),
                curves_format: CurveFormat::Livelink,
                curves_transformed: true,
                exr_path: String::new(),
            },
            recovery_prompt: false,
            close_prompt: false,
            pending_open: None,
            followed: None,
            allow_close: false,
            playing: None,
            mark_in: None,
            autosave_every: Duration::from_secs(30),
            last_autosave: Instant::now(),
            recent: Recent::load(config_dir),
            title: String::new(),
            latency_ms: None,
            ui_frames: Vec::new(),
        }
    }

    /// The open document.
    pub fn document(&self) -> Option<&Document> {
        self.doc.as_ref()
    }

    /// The status line: the last message and whether it is an error.
    pub fn status(&self) -> Option<(&str, bool)> {
        self.status.as_ref().map(|(m, e)| (m.as_str(), *e))
    }

    /// Whether background work is still going (a frame, the curves, thumbnails or a job).
    pub fn is_busy(&self) -> bool {
        self.startup.is_some()
            || self.worker.as_ref().is_some_and(Worker::is_busy)
            || self.job.is_some()
            || self.thumbs.is_some()
    }

    /// Shows these curves (ARKit names; unknown names are ignored).
    pub fn set_curves(&mut self, names: &[String]) {
        self.curves.shown = names
            .iter()
            .filter_map(|n| moodshift::face::rig::ARKIT.iter().position(|a| a == n))
            .collect();
    }

    /// The frames the timeline and the curves show, `[first, end)`.
    pub fn visible_frames(&self) -> (f32, f32) {
        self.timeline
            .visible(self.doc.as_ref().map_or(0, Document::frames))
    }

    /// Thumbnails decoded so far.
    pub fn thumbnail_count(&self) -> usize {
        self.thumbnails.len()
    }

    /// Whether a job (tracking, an export) is running.
    pub fn job_running(&self) -> bool {
        self.job.is_some()
    }

    /// The recent files, newest first.
    pub fn recent_files(&self) -> &[PathBuf] {
        &self.recent.files
    }

    /// The window title: the project's name, `•` when there are unsaved changes.
    pub fn window_title(&self) -> String {
        match &self.doc {
            Some(d) => format!(
                "{}{} — moodshift",
                d.name(),
                if d.is_dirty() { " •" } else { "" }
            ),
            None => "moodshift".into(),
        }
    }

    fn info(&mut self, message: impl Into<String>) {
        self.status = Some((message.into(), false));
    }

    fn error(&mut self, message: impl Into<String>) {
        self.status = Some((message.into(), true));
    }

    /// Opens a project or a video; a failure leaves the current document open and says why.
    /// With unsaved changes in the open project it asks first.
    pub fn open(&mut self, ctx: &egui::Context, path: &Path) {
        if self.doc.as_ref().is_some_and(Document::is_dirty) {
            self.pending_open = Some(path.to_path_buf());
            return;
        }
        self.open_now(ctx, path);
    }

    fn open_now(&mut self, ctx: &egui::Context, path: &Path) {
        if self.job.is_some() {
            self.error(
                "wait for the running job to finish (or cancel it) before opening another file",
            );
            return;
        }
        match Document::open_any(path) {
            Ok(doc) => {
                self.recent.add(path);
                self.recovery_prompt = doc.on_disk && has_recovery(&doc.path);
                self.info(format!(
                    "opened {}{}",
                    path.display(),
                    if doc.project.performance.is_none() {
                        " — not tracked yet: Track finds the face in every frame"
                    } else {
                        ""
                    }
                ));
                self.set_document(ctx, doc);
            }
            Err(e) => self.error(format!("cannot open {}: {e:#}", path.display())),
        }
    }

    fn set_document(&mut self, ctx: &egui::Context, doc: Document) {
        self.playhead = self.playhead.min(doc.frames().saturating_sub(1));
        self.selected = None;
        self.viewer.clear();
        self.thumbnails.clear();
        self.export.video_path = doc.path.with_extension("edited.mp4").display().to_string();
        self.export.curves_path = doc
            .path
            .with_extension("livelink.csv")
            .display()
            .to_string();
        self.export.exr_path = doc.path.with_extension("passes.exr").display().to_string();
        self.save_as_text = doc.path.display().to_string();
        self.doc = Some(doc);
        self.restart_worker(ctx);
        let doc = self.doc.as_ref().expect("just set");
        let step = (doc.frames() / 60).max(1);
        self.thumbs = Some(thumbnails(&doc.project, &doc.path, step, 72, ctx));
    }

    fn restart_worker(&mut self, ctx: &egui::Context) {
        let doc = self.doc.as_ref().expect("a document");
        self.worker = Some(Worker::start(&doc.project, &doc.path, ctx));
        self.requested = None;
        self.curves_requested = None;
        self.output_curves = None;
    }

    /// The segments the viewer shows: the drag in progress, else the document's.
    fn live_segments(&self) -> Vec<Segment> {
        match (self.timeline.draft(), &self.doc) {
            (Some(d), _) => d.to_vec(),
            (None, Some(doc)) => doc.project.segments.clone(),
            (None, None) => Vec::new(),
        }
    }

    fn apply(&mut self, label: &str, segments: Vec<Segment>) {
        let Some(doc) = self.doc.as_mut() else { return };
        if let Err(e) = doc.edit(label, segments) {
            self.error(format!("{label}: {e}"));
        }
    }

    fn apply_coalescing(&mut self, label: &str, segments: Vec<Segment>) {
        let Some(doc) = self.doc.as_mut() else { return };
        if let Err(e) = doc.edit_coalescing(label, segments) {
            self.error(format!("{label}: {e}"));
        }
    }

    /// Saves the document; a new project is written beside its video.
    pub fn save(&mut self) -> bool {
        let Some(doc) = self.doc.as_mut() else {
            return false;
        };
        match doc.save() {
            Ok(()) => {
                let path = doc.path.clone();
                self.recent.add(&path);
                self.info(format!("saved {}", path.display()));
                true
            }
            Err(e) => {
                self.error(format!("cannot save: {e:#}"));
                false
            }
        }
    }

    fn save_as(&mut self, path: &Path) {
        let Some(doc) = self.doc.as_mut() else { return };
        match doc.save_as(path) {
            Ok(()) => {
                self.recent.add(path);
                self.info(format!("saved as {}", path.display()));
                self.save_as_dialog = false;
            }
            Err(e) => self.error(format!("cannot save as {}: {e:#}", path.display())),
        }
    }

    fn undo(&mut self) {
        let Some(doc) = self.doc.as_mut() else { return };
        let message = match doc.undo() {
            Some(label) => format!("undid {label}"),
            None => "nothing to undo".into(),
        };
        self.clamp_selection();
        self.info(message);
    }

    fn redo(&mut self) {
        let Some(doc) = self.doc.as_mut() else { return };
        let message = match doc.redo() {
            Some(label) => format!("redid {label}"),
            None => "nothing to redo".into(),
        };
        self.clamp_selection();
        self.info(message);
    }

    fn clamp_selection(&mut self) {
        let n = self.doc.as_ref().map_or(0, |d| d.project.segments.len());
        if self.selected.is_some_and(|s| s >= n) {
            self.selected = None;
        }
    }

    /// Starts tracking the project's video in the background (saving the project first).
    pub fn start_track(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        if (!doc.on_disk || doc.is_dirty()) && !self.save() {
            return;
        }
        let path = self.doc.as_ref().expect("a document").path.clone();
        self.job = Some(Job::track(&path));
        self.info("tracking…");
    }

    fn start_export(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        if doc.project.performance.is_none() {
            self.error("track the video before exporting");
            return;
        }
        if doc.project.segments.is_empty() {
            self.error("the timeline has no segments: nothing would change");
            return;
        }
        if (!doc.on_disk || doc.is_dirty()) && !self.save() {
            return;
        }
        let doc = self.doc.as_ref().expect("a document");
        let output = PathBuf::from(self.export.video_path.trim());
        self.job = Some(Job::export(
            &doc.path,
            &output,
            self.export.quality.settings(),
            self.export.appearance,
            self.export.overwrite,
        ));
        self.info(format!("exporting {}…", output.display()));
    }

    fn start_curves_export(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        let project = doc.project.clone();
        let path = doc.path.clone();
        let output = PathBuf::from(self.export.curves_path.trim());
        let (format, transformed, overwrite) = (
            self.export.curves_format,
            self.export.curves_transformed,
            self.export.overwrite,
        );
        let video = project.source_path(&path);
        self.job = Some(Job::spawn(JobKind::Write(output.clone()), move |_, _| {
            let mut project = project;
            if transformed {
                moodshift::transform::ensure_transformed(&mut project, ModelSet::bundled())?;
                project = moodshift::export::curves::with_transformed_weights(&project)
                    .expect("just transformed");
            }
            let frames = moodshift::export::curves::save(
                &project,
                format,
                &output,
                &[&path, &video],
                overwrite,
            )?;
            Ok(format!("{}: {frames} frames of curves", output.display()))
        }));
    }

    fn start_exr_export(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        let project = doc.project.clone();
        let path = doc.path.clone();
        let output = PathBuf::from(self.export.exr_path.trim());
        let (frame, overwrite) = (self.playhead, self.export.overwrite);
        self.job = Some(Job::spawn(JobKind::Write(output.clone()), move |_, _| {
            let mut renderer = moodshift::appearance::clip::ProjectRenderer::new(
                &project,
                &path,
                &Default::default(),
            )?;
            let video = project.source_path(&path);
            let written = moodshift::appearance::clip::write_frame_passes(
                &mut renderer,
                frame,
                &output,
                &[&path, &video],
                overwrite,
            )?;
            Ok(format!(
                "{}: colour, depth, normal and uv of frame {frame}",
                written.display()
            ))
        }));
    }

    fn poll_job(&mut self, ctx: &egui::Context) {
        let Some(job) = self.job.as_mut() else { return };
        let Some(end) = job.poll() else {
            ctx.request_repaint_after(Duration::from_millis(100));
            return;
        };
        let kind = job.kind.clone();
        self.job = None;
        match end {
            JobEnd::Done(summary) => {
                if kind == JobKind::Track {
                    if let Some(doc) = self.doc.as_mut()
                        && let Err(e) = doc.reload_from_disk()
                    {
                        self.error(format!("cannot read the tracked project: {e:#}"));
                        return;
                    }
                    self.restart_worker(ctx);
                }
                if matches!(kind, JobKind::Export(_)) {
                    // The export cached the transformed curves and the segments' strength
                    // calibration in the file; take them.
                    if let Some(doc) = self.doc.as_mut()
                        && !doc.is_dirty()
                        && let Ok(saved) = moodshift::project::Project::load(&doc.path)
                    {
                        doc.project.transformed = saved.transformed;
                        if doc.project.strength != saved.strength {
                            // The preview and the curves apply the new calibration.
                            doc.project.strength = saved.strength;
                            self.restart_worker(ctx);
                        }
                    }
                }
                self.info(summary);
            }
            JobEnd::Cancelled => self.info(match kind {
                JobKind::Track => {
                    "tracking cancelled (the frames so far are kept for the next run)"
                }
                _ => "cancelled; nothing was written",
            }),
            JobEnd::Failed(message) => {
                if kind == JobKind::Track {
                    // The tracking was saved even when it found no face: show what it found.
                    if let Some(doc) = self.doc.as_mut() {
                        let _ = doc.reload_from_disk();
                    }
                    self.restart_worker(ctx);
                }
                self.error(message);
            }
        }
    }

    fn poll_worker(&mut self, ctx: &egui::Context) {
        if let Some(worker) = self.worker.as_mut() {
            for reply in worker.poll() {
                match reply {
                    Reply::Frame(shown) => {
                        self.latency_ms = Some(shown.latency_ms);
                        if let Some(p) = self.playing.as_mut() {
                            p.shown.push(Instant::now());
                        }
                        self.viewer.set_frame(ctx, *shown);
                    }
                    Reply::Curves(revision, frames) => {
                        if revision == self.curves_revision && !frames.is_empty() {
                            self.output_curves = Some(frames);
                        }
                    }
                    Reply::Error(message) => self.status = Some((message, true)),
                    Reply::Skipped | Reply::CurvesSkipped | Reply::Thumbnail(..) => {}
                }
            }
        }
        if let Some(thumbs) = &self.thumbs {
            loop {
                match thumbs.try_recv() {
                    Ok(Reply::Thumbnail(n, image)) => {
                        let t = ctx.load_texture(format!("thumb-{n}"), image, Default::default());
                        self.thumbnails.insert(n, t);
                    }
                    // A video that cannot be read is reported by the frame worker.
                    Ok(_) => {}
                    Err(std::sync::mpsc::TryRecvError::Empty) => break,
                    Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                        self.thumbs = None;
                        break;
                    }
                }
            }
        }
    }

    /// Asks the worker for what the screen should show now.
    fn request_work(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        let segments = self.live_segments();
        let want = (self.playhead, segments);
        if let Some(worker) = self.worker.as_mut() {
            // While playing, ask for a new frame only when the last one is on screen (frames
            // are dropped when the machine does not keep up).
            let idle = !worker.is_busy();
            if self.requested.as_ref() != Some(&want) && (self.playing.is_none() || idle) {
                worker.request_frame(want.0, &want.1);
                self.requested = Some(want);
            }
            if doc.project.performance.is_some()
                && !self.timeline.is_dragging()
                && self.curves_requested.as_ref() != Some(&doc.project.segments)
            {
                self.curves_revision += 1;
                self.output_curves = None;
                worker.request_curves(self.curves_revision, &doc.project.segments);
                self.curves_requested = Some(doc.project.segments.clone());
            }
        }
    }

    fn advance_playback(&mut self, ctx: &egui::Context) {
        let Some(p) = self.playing.as_mut() else {
            return;
        };
        let frames = self.doc.as_ref().map_or(0, Document::frames);
        let fps = self.doc.as_ref().map_or(25.0, Document::fps);
        let elapsed = p.started.elapsed().as_secs_f64();
        let target = p.from as f64 + elapsed * fps * p.speed;
        if target < 0.0 || target >= frames as f64 {
            self.playhead = target.clamp(0.0, frames.saturating_sub(1) as f64) as usize;
            self.playing = None;
            return;
        }
        self.playhead = target as usize;
        let cutoff = Instant::now() - Duration::from_secs(1);
        p.shown.retain(|t| *t >= cutoff);
        ctx.request_repaint();
    }

    fn toggle_play(&mut self) {
        if self.playing.take().is_none() {
            self.play(1.0);
        }
    }

    fn play(&mut self, speed: f64) {
        self.playing = Some(Playback {
            speed,
            started: Instant::now(),
            from: self.playhead,
            shown: Vec::new(),
        });
    }

    fn seek(&mut self, frame: usize) {
        let frames = self.doc.as_ref().map_or(0, Document::frames);
        self.playhead = frame.min(frames.saturating_sub(1));
        if let Some(p) = self.playing.as_mut() {
            p.from = self.playhead;
            p.started = Instant::now();
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let fps = self.doc.as_ref().map_or(25.0, Document::fps);
        let mut actions = Vec::new();
        ctx.input_mut(|i| {
            let command_shift = Modifiers::COMMAND | Modifiers::SHIFT;
            if i.consume_key(command_shift, Key::Z) || i.consume_key(Modifiers::COMMAND, Key::Y) {
                actions.push("redo");
            }
            if i.consume_key(Modifiers::COMMAND, Key::Z) {
                actions.push("undo");
            }
            if i.consume_key(command_shift, Key::S) {
                actions.push("save as");
            }
            if i.consume_key(Modifiers::COMMAND, Key::S) {
                actions.push("save");
            }
            if i.consume_key(Modifiers::COMMAND, Key::O) {
                actions.push("open");
            }
            if i.consume_key(Modifiers::COMMAND, Key::E) {
                actions.push("export");
            }
            for (key, action) in [
                (Key::Space, "play"),
                (Key::J, "j"),
                (Key::K, "k"),
                (Key::L, "l"),
                (Key::I, "in"),
                (Key::O, "out"),
                (Key::Home, "home"),
                (Key::End, "end"),
                (Key::Delete, "delete"),
                (Key::Backspace, "delete"),
            ] {
                if i.consume_key(Modifiers::NONE, key) {
                    actions.push(action);
                }
            }
            if i.consume_key(Modifiers::SHIFT, Key::ArrowLeft) {
                actions.push("back second");
            }
            if i.consume_key(Modifiers::SHIFT, Key::ArrowRight) {
                actions.push("forward second");
            }
            if i.consume_key(Modifiers::NONE, Key::ArrowLeft) {
                actions.push("back");
            }
            if i.consume_key(Modifiers::NONE, Key::ArrowRight) {
                actions.push("forward");
            }
        });
        for action in actions {
            match action {
                "undo" => self.undo(),
                "redo" => self.redo(),
                "save" => {
                    self.save();
                }
                "save as" => self.save_as_dialog = true,
                "open" => self.open_dialog = true,
                "export" => self.export.open = true,
                "play" => self.toggle_play(),
                "k" => self.playing = None,
                "l" | "j" => {
                    let sign = if action == "l" { 1.0 } else { -1.0 };
                    let speed = match &self.playing {
                        Some(p) if p.speed * sign > 0.0 => (p.speed * 2.0).clamp(-8.0, 8.0),
                        _ => sign,
                    };
                    self.play(speed);
                }
                "in" | "out" => self.set_in_out(action == "in"),
                "home" => self.seek(0),
                "end" => self.seek(usize::MAX),
                "delete" => self.delete_selected(),
                "back" | "forward" | "back second" | "forward second" => {
                    self.playing = None;
                    let step = if action.ends_with("second") {
                        fps.round() as usize
                    } else {
                        1
                    };
                    let frame = if action.starts_with("back") {
                        self.playhead.saturating_sub(step)
                    } else {
                        self.playhead.saturating_add(step)
                    };
                    self.seek(frame);
                }
                _ => {}
            }
        }
    }

    /// I / O: the selected segment's in / out point to the playhead; with none selected, I marks
    /// an in point and O makes a segment from it to the playhead.
    fn set_in_out(&mut self, is_in: bool) {
        let Some(doc) = self.doc.as_ref() else { return };
        let mut segments = doc.project.segments.clone();
        let at = self.playhead;
        match self.selected {
            Some(k) if k < segments.len() => {
                let s = &mut segments[k];
                if is_in {
                    s.start = at;
                } else {
                    s.end = at + 1;
                }
                fit_eases(s);
                self.apply(
                    if is_in {
                        "set in point"
                    } else {
                        "set out point"
                    },
                    segments,
                );
            }
            _ if is_in => {
                self.mark_in = Some(at);
                self.info(format!(
                    "in point at frame {at}; O at the out point makes a segment"
                ));
            }
            _ => {
                let Some(from) = self.mark_in.take() else {
                    self.error("press I at the in point first (or select a segment)");
                    return;
                };
                let (a, b) = (from.min(at), from.max(at) + 1);
                segments.push(Segment::new(a, b, &self.new_expression));
                segments.sort_by_key(|s| s.start);
                let label = format!("add {} segment", self.new_expression);
                self.apply(&label, segments);
                self.selected = self
                    .doc
                    .as_ref()
                    .and_then(|d| d.project.segments.iter().position(|s| s.start == a));
            }
        }
    }

    fn delete_selected(&mut self) {
        let Some(doc) = self.doc.as_ref() else { return };
        let Some(k) = self.selected.filter(|&k| k < doc.project.segments.len()) else {
            return;
        };
        let mut segments = doc.project.segments.clone();
        segments.remove(k);
        self.apply("delete segment", segments);
        self.selected = None;
    }

    /// Draws the whole window (eframe calls this every frame; tests call it through kittest).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if let Some(path) = self.startup.take() {
            // A selection given with the startup file applies to it.
            let keep = self.selected;
            self.open(&ctx, &path);
            let n = self.doc.as_ref().map_or(0, |d| d.project.segments.len());
            self.selected = keep.filter(|&k| k < n);
        }
        self.ui_frames.push(Instant::now());
        let cutoff = Instant::now() - Duration::from_secs(1);
        self.ui_frames.retain(|t| *t >= cutoff);
        self.poll_job(&ctx);
        self.poll_worker(&ctx);
        self.shortcuts(&ctx);
        self.advance_playback(&ctx);
        self.handle_close(&ctx);
        self.autosave();
        // The timeline (and the curves with it) keeps the moving playhead in view.
        if self.followed != Some(self.playhead) {
            let frames = self.doc.as_ref().map_or(0, Document::frames);
            self.timeline.follow(self.playhead, frames);
            self.followed = Some(self.playhead);
        }

        self.menu_bar(ui);
        self.status_bar(ui);
        self.timeline_panel(ui);
        self.curves_panel(ui);
        self.inspector(ui);
        egui::CentralPanel::default().show(ui, |ui| {
            self.toolbar(ui);
            self.viewer.ui(ui);
        });
        self.dialogs(&ctx);
        self.request_work();

        let title = self.window_title();
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }

    fn autosave(&mut self) {
        // While recovery is being offered, the old autosave is what it offers: leave it.
        if self.recovery_prompt || self.last_autosave.elapsed() < self.autosave_every {
            return;
        }
        self.last_autosave = Instant::now();
        if let Some(doc) = &self.doc
            && let Err(e) = doc.autosave()
        {
            self.error(format!("autosave failed: {e:#}"));
        }
    }

    fn handle_close(&mut self, ctx: &egui::Context) {
        if !ctx.input(|i| i.viewport().close_requested()) || self.allow_close {
            return;
        }
        if self.doc.as_ref().is_some_and(Document::is_dirty) || self.job.is_some() {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.close_prompt = true;
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::Panel::top("menu").show(ui, |ui| {
            egui::MenuBar::new().ui(ui, |ui| {
                ui.menu_button("File", |ui| {
                    if ui.button("Open…  (Ctrl+O)").clicked() {
                        self.open_dialog = true;
                    }
                    ui.menu_button("Open recent", |ui| {
                        if self.recent.files.is_empty() {
                            ui.label("(none yet)");
                        }
                        for path in self.recent.files.clone() {
                            if ui.button(path.display().to_string()).clicked() {
                                self.open(&ctx, &path);
                            }
                        }
                    });
                    let has_doc = self.doc.is_some();
                    if ui.add_enabled(has_doc, egui::Button::new("Save  (Ctrl+S)")).clicked() {
                        self.save();
                    }
                    if ui
                        .add_enabled(has_doc, egui::Button::new("Save as…  (Ctrl+Shift+S)"))
                        .clicked()
                    {
                        self.save_as_dialog = true;
                    }
                    if ui.add_enabled(has_doc, egui::Button::new("Export…  (Ctrl+E)")).clicked() {
                        self.export.open = true;
                    }
                    if ui.button("Quit").clicked() {
                        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                });
                ui.menu_button("Edit", |ui| {
                    let (undo, redo) = self
                        .doc
                        .as_ref()
                        .map_or((false, false), |d| (d.can_undo(), d.can_redo()));
                    if ui.add_enabled(undo, egui::Button::new("Undo  (Ctrl+Z)")).clicked() {
                        self.undo();
                    }
                    if ui
                        .add_enabled(redo, egui::Button::new("Redo  (Ctrl+Shift+Z)"))
                        .clicked()
                    {
                        self.redo();
                    }
                    if ui
                        .add_enabled(self.selected.is_some(), egui::Button::new("Delete segment  (Del)"))
                        .clicked()
                    {
                        self.delete_selected();
                    }
                });
                ui.menu_button("Help", |ui| {
                    ui.label(
                        "Space play/pause · J/K/L reverse/stop/forward (again: faster) · Left/Right one \
                         frame (Shift: one second) · Home/End · I/O in/out point · Del delete \
                         segment · Ctrl+Z / Ctrl+Shift+Z undo/redo · Ctrl+S save",
                    );
                });
            });
        });
    }

    fn toolbar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let Some(doc) = self.doc.as_ref() else {
                return;
            };
            let frames = doc.frames();
            let fps = doc.fps();
            let time = doc
                .project
                .video
                .frame_times
                .get(self.playhead)
                .copied()
                .unwrap_or(self.playhead as f64 / fps);
            let play_label = if self.playing.is_some() {
                "Pause"
            } else {
                "Play"
            };
            if ui.button(play_label).clicked() {
                self.toggle_play();
            }
            let mut frame = self.playhead;
            let drag = ui.add(
                egui::DragValue::new(&mut frame)
                    .range(0..=frames.saturating_sub(1))
                    .prefix("frame "),
            );
            if drag.changed() {
                self.seek(frame);
            }
            ui.monospace(moodshift::export::curves::timecode(time, fps));
            ui.separator();
            self.viewer.controls(ui);
            ui.separator();
            if let Some(p) = &self.playing {
                ui.label(format!("{:+.0}× · {} fps shown", p.speed, p.shown.len()));
            }
            if let Some(ms) = self.latency_ms {
                ui.weak(format!(
                    "frame in {ms:.0} ms · UI {} fps",
                    self.ui_frames.len()
                ));
            }
            if self.viewer.shown_edited() {
                ui.colored_label(egui::Color32::from_rgb(120, 220, 120), "edited");
            }
        });
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        egui::Panel::bottom("status").show(ui, |ui| {
            ui.horizontal(|ui| {
                if let Some(job) = &self.job {
                    let (done, total) = job.progress();
                    let fraction = if total > 0 {
                        done as f32 / total as f32
                    } else {
                        0.0
                    };
                    let what = match &job.kind {
                        JobKind::Track => "tracking".to_string(),
                        JobKind::Export(p) | JobKind::Write(p) => {
                            format!("writing {}", p.display())
                        }
                    };
                    let eta = job
                        .eta()
                        .map(|d| format!(" · {} s left", d.as_secs()))
                        .unwrap_or_default();
                    ui.add(
                        egui::ProgressBar::new(fraction)
                            .desired_width(220.0)
                            .text(format!("{what}: {done}/{total}{eta}")),
                    );
                    if job.is_cancelling() {
                        ui.label("cancelling…");
                    } else if ui.button("Cancel").clicked() {
                        job.cancel();
                    }
                }
                match &self.status {
                    Some((m, true)) => {
                        ui.colored_label(egui::Color32::from_rgb(255, 110, 100), m);
                    }
                    Some((m, false)) => {
                        ui.label(m);
                    }
                    None => {}
                }
            });
        });
    }

    fn timeline_panel(&mut self, ui: &mut egui::Ui) {
        let Some(doc) = self.doc.as_ref() else { return };
        let mut events = Vec::new();
        egui::Panel::bottom("timeline")
            .exact_size(crate::timeline::height() + 12.0)
            .show(ui, |ui| {
                events = self.timeline.ui(
                    ui,
                    &TimelineView {
                        frames: doc.frames(),
                        fps: doc.fps(),
                        times: &doc.project.video.frame_times,
                        playhead: self.playhead,
                        segments: &doc.project.segments,
                        selected: self.selected,
                        thumbnails: &self.thumbnails,
                        new_expression: &self.new_expression,
                    },
                );
            });
        for event in events {
            match event {
                TimelineEvent::Seek(f) => self.seek(f),
                TimelineEvent::Select(s) => self.selected = s,
                TimelineEvent::Edit(label, segments) => self.apply(&label, segments),
            }
        }
    }

    fn curves_panel(&mut self, ui: &mut egui::Ui) {
        let Some(doc) = self.doc.as_ref() else { return };
        let mut seek = None;
        egui::Panel::bottom("curves")
            .resizable(true)
            .default_size(150.0)
            .show(ui, |ui| {
                seek = self.curves.ui(
                    ui,
                    &doc.project,
                    self.output_curves.as_deref(),
                    self.playhead,
                    self.timeline.visible(doc.frames()),
                );
            });
        if let Some(f) = seek {
            self.seek(f);
        }
    }

    fn inspector(&mut self, ui: &mut egui::Ui) {
        let Some(doc) = self.doc.as_ref() else { return };
        let tracked = doc.project.performance.is_some();
        let segments = doc.project.segments.clone();
        let frames = doc.frames();
        let domains = ModelSet::bundled().domains();
        let mut edit: Option<(String, Vec<Segment>, bool)> = None;
        let mut track = false;
        let mut delete = false;
        egui::Panel::right("inspector")
            .default_size(250.0)
            .show(ui, |ui| {
                ui.heading("Project");
                ui.label(format!(
                    "{}×{} · {} frames · {:.3} fps",
                    doc.project.video.width,
                    doc.project.video.height,
                    frames,
                    doc.fps()
                ));
                match &doc.project.performance {
                    Some(p) => {
                        ui.label(format!(
                            "tracked: {} of {} frames with a face",
                            p.frames
                                .iter()
                                .filter(|f| f.presence != moodshift::fit::Presence::Absent)
                                .count(),
                            p.frames.len()
                        ));
                    }
                    None => {
                        ui.label("not tracked yet");
                    }
                }
                if ui
                    .add_enabled(
                        self.job.is_none(),
                        egui::Button::new(if tracked { "Re-track" } else { "Track" }),
                    )
                    .clicked()
                {
                    track = true;
                }
                ui.separator();
                ui.horizontal(|ui| {
                    egui::ComboBox::new("new-expression", "for new segments")
                        .selected_text(self.new_expression.clone())
                        .show_ui(ui, |ui| {
                            for e in domains.iter().filter(|e| e.name() != "neutral") {
                                ui.selectable_value(
                                    &mut self.new_expression,
                                    e.name().to_string(),
                                    e.name(),
                                );
                            }
                        });
                });
                ui.weak("Drag on the segment lane to add one, or I … O.");
                ui.separator();
                let Some(k) = self.selected.filter(|&k| k < segments.len()) else {
                    ui.label(format!(
                        "{} segment(s); click one to edit it.",
                        segments.len()
                    ));
                    return;
                };
                let mut s = segments[k].clone();
                ui.heading(format!("Segment {}", k + 1));
                strength_lines(ui, &doc.project, k);
                readback_lines(ui, &doc.project, k);
                let mut changed: Option<(&str, bool)> = None;
                ui.horizontal(|ui| {
                    egui::ComboBox::new("segment-expression", "expression")
                        .selected_text(s.expression.clone())
                        .show_ui(ui, |ui| {
                            for e in domains.iter() {
                                if ui
                                    .selectable_value(
                                        &mut s.expression,
                                        e.name().to_string(),
                                        e.name(),
                                    )
                                    .changed()
                                {
                                    changed = Some(("set expression", false));
                                }
                            }
                        });
                });
                ui.horizontal(|ui| {
                    let current = s.source.clone().unwrap_or_else(|| "auto".into());
                    egui::ComboBox::new("segment-source", "from")
                        .selected_text(current.clone())
                        .show_ui(ui, |ui| {
                            let mut choice = current.clone();
                            let names =
                                std::iter::once("auto").chain(domains.iter().map(|e| e.name()));
                            for name in names {
                                ui.selectable_value(&mut choice, name.to_string(), name);
                            }
                            if choice != current {
                                s.source = (choice != "auto").then_some(choice);
                                changed = Some(("set source expression", false));
                            }
                        });
                });
                let intensity =
                    ui.add(egui::Slider::new(&mut s.intensity, 0.0..=1.0).text("intensity"));
                if intensity.changed() {
                    changed = Some(("set intensity", true));
                }
                let length = s.end - s.start;
                ui.horizontal(|ui| {
                    let a = ui.add(
                        egui::DragValue::new(&mut s.ease_in)
                            .range(0..=length / 2)
                            .prefix("ease in "),
                    );
                    let b = ui.add(
                        egui::DragValue::new(&mut s.ease_out)
                            .range(0..=length / 2)
                            .prefix("ease out "),
                    );
                    if a.changed() || b.changed() {
                        changed = Some(("set ease", true));
                    }
                });
                ui.horizontal(|ui| {
                    let a = ui.add(
                        egui::DragValue::new(&mut s.start)
                            .range(0..=frames.saturating_sub(1))
                            .prefix("in "),
                    );
                    let b = ui.add(
                        egui::DragValue::new(&mut s.end)
                            .range(1..=frames)
                            .prefix("out "),
                    );
                    if a.changed() || b.changed() {
                        fit_eases(&mut s);
                        changed = Some(("set in/out", true));
                    }
                });
                ui.weak(format!(
                    "frames {}–{} ({} frames; out is one past the last)",
                    s.start,
                    s.end,
                    s.end.saturating_sub(s.start)
                ));
                let colour = expression_colour(&s.expression);
                ui.colored_label(colour, "colour on the timeline");
                if ui.button("Delete segment").clicked() {
                    delete = true;
                }
                if let Some((label, coalesce)) = changed {
                    let mut all = segments.clone();
                    all[k] = s;
                    edit = Some((format!("{label} of segment {}", k + 1), all, coalesce));
                }
            });
        if let Some((label, all, coalesce)) = edit {
            if coalesce {
                self.apply_coalescing(&label, all);
            } else {
                self.apply(&label, all);
            }
        }
        if delete {
            self.delete_selected();
        }
        if track {
            self.start_track();
        }
    }

    fn dialogs(&mut self, ctx: &egui::Context) {
        if self.open_dialog {
            let mut open = true;
            let mut chosen = None;
            egui::Window::new("Open")
                .open(&mut open)
                .collapsible(false)
                .show(ctx, |ui| {
                    ui.label("A project file (.ron) or a video (a new project is made beside it):");
                    let edit = ui
                        .add(egui::TextEdit::singleline(&mut self.open_text).desired_width(420.0));
                    let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
                    if ui.button("Open").clicked() || enter {
                        chosen = Some(PathBuf::from(self.open_text.trim()));
                    }
                    if !self.recent.files.is_empty() {
                        ui.separator();
                        ui.label("Recent:");
                        for path in &self.recent.files {
                            if ui.link(path.display().to_string()).clicked() {
                                chosen = Some(path.clone());
                            }
                        }
                    }
                });
            self.open_dialog = open;
            if let Some(path) = chosen {
                self.open_dialog = false;
                self.open(ctx, &path);
            }
        }
        if self.save_as_dialog {
            let mut open = true;
            let mut chosen = None;
            egui::Window::new("Save as")
                .open(&mut open)
                .collapsible(false)
                .show(ctx, |ui| {
                    ui.add(egui::TextEdit::singleline(&mut self.save_as_text).desired_width(420.0));
                    if ui.button("Save").clicked() {
                        chosen = Some(PathBuf::from(self.save_as_text.trim()));
                    }
                });
            self.save_as_dialog = open;
            if let Some(path) = chosen {
                self.save_as(&path);
            }
        }
        if self.export.open {
            self.export_dialog(ctx);
        }
        if self.recovery_prompt {
            egui::Modal::new(egui::Id::unique("recovery")).show(ctx, |ui| {
                ui.heading("Recover unsaved changes?");
                ui.label("moodshift closed without saving this project; its autosave is newer than the file.");
                ui.horizontal(|ui| {
                    if ui.button("Recover").clicked() {
                        self.recovery_prompt = false;
                        if let Some(doc) = self.doc.as_mut() {
                            match doc.recover() {
                                Ok(()) => self.status = Some(("recovered the autosave (not saved yet)".into(), false)),
                                Err(e) => self.status = Some((format!("cannot recover: {e:#}"), true)),
                            }
                        }
                    }
                    if ui.button("Discard").clicked() {
                        self.recovery_prompt = false;
                        if let Some(doc) = &self.doc {
                            doc.discard_autosave();
                        }
                    }
                });
            });
        }
        if let Some(path) = self.pending_open.clone() {
            let name = self.doc.as_ref().map(Document::name).unwrap_or_default();
            egui::Modal::new(egui::Id::unique("unsaved-open")).show(ctx, |ui| {
                ui.heading(format!("{name} has unsaved changes"));
                ui.label(format!("Open {} anyway?", path.display()));
                ui.horizontal(|ui| {
                    if ui.button("Save and open").clicked() {
                        self.pending_open = None;
                        if self.save() {
                            self.open_now(ctx, &path);
                        }
                    }
                    if ui.button("Discard changes").clicked() {
                        self.pending_open = None;
                        if let Some(doc) = &self.doc {
                            doc.discard_autosave();
                        }
                        self.open_now(ctx, &path);
                    }
                    if ui.button("Cancel").clicked() {
                        self.pending_open = None;
                    }
                });
            });
        }
        if self.close_prompt {
            egui::Modal::new(egui::Id::unique("close")).show(ctx, |ui| {
                ui.heading("Quit moodshift?");
                if self.job.is_some() {
                    ui.label("A job is running; quitting cancels it.");
                }
                if self.doc.as_ref().is_some_and(Document::is_dirty) {
                    ui.label("The project has unsaved changes.");
                }
                ui.horizontal(|ui| {
                    if ui.button("Save and quit").clicked() && self.save() {
                        self.quit(ctx);
                    }
                    if ui.button("Quit without saving").clicked() {
                        if let Some(doc) = &self.doc {
                            doc.discard_autosave();
                        }
                        self.quit(ctx);
                    }
                    if ui.button("Cancel").clicked() {
                        self.close_prompt = false;
                    }
                });
            });
        }
    }

    fn quit(&mut self, ctx: &egui::Context) {
        if let Some(job) = self.job.as_mut() {
            job.cancel();
            job.wait();
        }
        self.allow_close = true;
        self.close_prompt = false;
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    fn export_dialog(&mut self, ctx: &egui::Context) {
        let mut open = true;
        let (mut video, mut curves, mut exr) = (false, false, false);
        let busy = self.job.is_some();
        egui::Window::new("Export")
            .open(&mut open)
            .collapsible(false)
            .show(ctx, |ui| {
                ui.heading("Video");
                ui.add(
                    egui::TextEdit::singleline(&mut self.export.video_path).desired_width(420.0),
                );
                egui::ComboBox::from_label("quality")
                    .selected_text(self.export.quality.label())
                    .show_ui(ui, |ui| {
                        for q in [Quality::Draft, Quality::Standard, Quality::High] {
                            ui.selectable_value(&mut self.export.quality, q, q.label());
                        }
                    });
                ui.horizontal(|ui| {
                    ui.label("face:");
                    ui.radio_value(
                        &mut self.export.appearance,
                        AppearanceKind::Warp,
                        "frame warp (default)",
                    );
                    ui.radio_value(
                        &mut self.export.appearance,
                        AppearanceKind::Albedo,
                        "static albedo",
                    );
                });
                ui.checkbox(&mut self.export.overwrite, "replace existing files");
                ui.weak("The project is saved first; the audio is copied untouched.");
                if ui
                    .add_enabled(!busy, egui::Button::new("Export video"))
                    .clicked()
                {
                    video = true;
                }
                ui.separator();
                ui.heading("Curves");
                ui.add(
                    egui::TextEdit::singleline(&mut self.export.curves_path).desired_width(420.0),
                );
                ui.horizontal(|ui| {
                    ui.radio_value(
                        &mut self.export.curves_format,
                        CurveFormat::Livelink,
                        "Live Link CSV",
                    );
                    ui.radio_value(&mut self.export.curves_format, CurveFormat::Csv, "CSV");
                    ui.radio_value(&mut self.export.curves_format, CurveFormat::Json, "JSON");
                });
                ui.checkbox(
                    &mut self.export.curves_transformed,
                    "with the timeline applied",
                );
                if ui
                    .add_enabled(!busy, egui::Button::new("Export curves"))
                    .clicked()
                {
                    curves = true;
                }
                ui.separator();
                ui.heading(format!("EXR passes of frame {}", self.playhead));
                ui.add(egui::TextEdit::singleline(&mut self.export.exr_path).desired_width(420.0));
                if ui
                    .add_enabled(!busy, egui::Button::new("Export passes"))
                    .clicked()
                {
                    exr = true;
                }
            });
        self.export.open = open;
        if video {
            self.start_export();
        }
        if curves {
            self.start_curves_export();
        }
        if exr {
            self.start_exr_export();
        }
    }
}

/// The last checked export's read-back of segment `k` (`moodshift export`): each cue it asked
/// for, what MediaPipe's blendshape network saw, and whether the edit shows.
fn readback_lines(ui: &mut egui::Ui, project: &moodshift::project::Project, k: usize) {
    let Some(record) = project.readback.as_ref() else {
        return;
    };
    let Some(span) = record.spans.get(k) else {
        return;
    };
    let current = project
        .transformed
        .as_ref()
        .is_some_and(|t| t.fingerprint == record.curves);
    ui.label(if current {
        "Read back in the last export:"
    } else {
        "Read back in the last export (of an earlier edit):"
    });
    for (cue, shows) in span.asked() {
        ui.label(format!(
            "  {} asked {:+.2}, seen {:+.2}{}",
            cue.cue,
            cue.asked.unwrap_or(0.0),
            cue.seen(),
            if shows { "" } else { " — not seen" }
        ));
    }
    match span.seen() {
        Some(true) => {
            ui.label("  the edit shows");
        }
        Some(false) => {
            ui.colored_label(
                egui::Color32::from_rgb(220, 120, 40),
                "  the edit does not show",
            );
        }
        None => {}
    }
}

/// Whether the export can calibrate `segment`'s strength: its target and its source (unless
/// detected at export) have a posed reference (`moodshift::mapping::posed`).
fn has_posed_reference(segment: &moodshift::project::Segment) -> bool {
    use moodshift::mapping::Expression;
    use moodshift::mapping::posed::has_reference;
    let known = |name: &str| name.parse::<Expression>().is_ok_and(has_reference);
    known(&segment.expression)
        && segment
            .source
            .as_deref()
            .is_none_or(|x| x == "auto" || known(x))
}

/// The inspector's lines on segment `k`'s strength calibration on this face (made by the
/// export, `moodshift::export::strength`).
fn strength_lines(ui: &mut egui::Ui, project: &moodshift::project::Project, k: usize) {
    let Some(segment) = project.segments.get(k) else {
        return;
    };
    let found = project.strength.iter().find(|s| {
        (s.start, s.end) == (segment.start, segment.end) && s.expression == segment.expression
    });
    match found {
        Some(s) if !s.cues.is_empty() => {
            ui.label(format!(
                "Strength on this face ({} frames read back):",
                s.frames
            ));
            // Spelled without arrows and multiplication signs (the editor's font has neither).
            for c in &s.cues {
                let lever = if c.offset != 0.0 {
                    format!("{:+.2} added", c.offset)
                } else {
                    format!("gain {:.2}", c.gain)
                };
                ui.label(format!(
                    "  {} {lever} (posed {:+.2}, read {:+.2}, now {:+.2})",
                    c.cue, c.goal, c.seen_before, c.seen_after
                ));
            }
        }
        Some(_) => {
            ui.label("Strength: nothing to calibrate for this change");
        }
        None if !has_posed_reference(segment) => {
            ui.label("Strength: the mapping's own (no posed reference for this change)");
        }
        None => {
            ui.label("Strength: calibrated at the next export");
        }
    }
}
