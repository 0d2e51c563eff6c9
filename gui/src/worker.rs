//! The frame workers: a thread that decodes, transforms and composites the frame the viewer asks
//! for (the newest request wins while scrubbing), one that computes the whole timeline's
//! transformed curves for the curves panel, and one that decodes the thumbnail strip — so the UI
//! never waits.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Instant;

use eframe::egui;
use moodshift::export::preview::Preview;
use moodshift::export::video::AppearanceKind;
use moodshift::mapping::ModelSet;
use moodshift::media::FrameReader;
use moodshift::project::{Project, Segment};

/// A frame ready to show.
pub struct Shown {
    /// Frame index.
    pub index: usize,
    /// The decoded frame.
    pub source: egui::ColorImage,
    /// The frame with the timeline applied; none before the project is tracked.
    pub result: Option<egui::ColorImage>,
    /// Whether the result differs from the source.
    pub edited: bool,
    /// Tracked mesh, image pixels.
    pub tracked_mesh: Option<Vec<[f32; 3]>>,
    /// Mesh with the output weights, image pixels.
    pub target_mesh: Option<Vec<[f32; 3]>>,
    /// Seek + transform + composite, ms.
    pub latency_ms: f64,
}

/// What the worker sends back.
pub enum Reply {
    /// A frame.
    Frame(Box<Shown>),
    /// The output weights of every frame for this timeline revision (empty where no face).
    Curves(u64, Vec<Vec<f32>>),
    /// A thumbnail of one frame.
    Thumbnail(usize, egui::ColorImage),
    /// A frame request overtaken by a newer one (not answered).
    Skipped,
    /// A curves request overtaken by a newer one.
    CurvesSkipped,
    /// Something failed; the message says what.
    Error(String),
}

/// The UI's handle on the worker threads: one for frames, one for the curves (a long clip's
/// curves never hold up the frame on screen).
pub struct Worker {
    frames: Sender<(usize, Vec<Segment>)>,
    curves: Sender<(u64, Vec<Segment>)>,
    replies: Receiver<Reply>,
    pending_frames: usize,
    pending_curves: usize,
}

impl Worker {
    /// Starts a worker for `project` saved (or to be saved) at `path`; `ctx` is repainted when a
    /// reply arrives.
    pub fn start(project: &Project, path: &Path, ctx: &egui::Context) -> Worker {
        let (frames, frame_inbox) = channel();
        let (curves, curves_inbox) = channel();
        let (outbox, replies) = channel();
        let send = {
            let repaint = ctx.clone();
            move |reply: Reply| {
                let _ = outbox.send(reply);
                repaint.request_repaint();
            }
        };
        {
            let (project, path, send) = (project.clone(), path.to_path_buf(), send.clone());
            std::thread::spawn(move || serve_frames(project, path, frame_inbox, send));
        }
        let project = project.clone();
        std::thread::spawn(move || serve_curves(project, curves_inbox, send));
        Worker {
            frames,
            curves,
            replies,
            pending_frames: 0,
            pending_curves: 0,
        }
    }

    /// Asks for frame `n` under `segments`.
    pub fn request_frame(&mut self, n: usize, segments: &[Segment]) {
        if self.frames.send((n, segments.to_vec())).is_ok() {
            self.pending_frames += 1;
        }
    }

    /// Asks for the output curves of timeline revision `revision`.
    pub fn request_curves(&mut self, revision: u64, segments: &[Segment]) {
        if self.curves.send((revision, segments.to_vec())).is_ok() {
            self.pending_curves += 1;
        }
    }

    /// Replies that have arrived.
    pub fn poll(&mut self) -> Vec<Reply> {
        let replies: Vec<Reply> = self.replies.try_iter().collect();
        for r in &replies {
            match r {
                Reply::Frame(_) | Reply::Skipped => {
                    self.pending_frames = self.pending_frames.saturating_sub(1);
                }
                Reply::Curves(..) | Reply::CurvesSkipped => {
                    self.pending_curves = self.pending_curves.saturating_sub(1);
                }
                _ => {}
            }
        }
        replies
    }

    /// Whether a request is still being worked on.
    pub fn is_busy(&self) -> bool {
        self.pending_frames > 0 || self.pending_curves > 0
    }
}

/// The frame thread: answers the newest frame request (older ones are skipped).
fn serve_frames(
    project: Project,
    path: PathBuf,
    inbox: Receiver<(usize, Vec<Segment>)>,
    send: impl Fn(Reply),
) {
    let models = ModelSet::bundled();
    // Why frames cannot be shown, when they cannot.
    let mut broken = None;
    let mut preview = None;
    let has_face = project.performance.as_ref().is_some_and(|p| {
        p.frames
            .iter()
            .any(|f| f.presence == moodshift::fit::Presence::Tracked)
    });
    if has_face {
        match Preview::open(&project, &path, AppearanceKind::Warp) {
            Ok(p) => preview = Some(p),
            Err(e) => broken = Some(format!("{e:#}")),
        }
    }
    let mut plain = None;
    if preview.is_none() && broken.is_none() {
        match project
            .verify_source(&path)
            .map_err(anyhow::Error::from)
            .and_then(|video| Ok(FrameReader::open(&video)?))
        {
            Ok(r) => plain = Some(r),
            Err(e) => broken = Some(format!("{e:#}")),
        }
    }
    if let Some(message) = &broken {
        send(Reply::Error(message.clone()));
    }
    let mut project = project;
    while let Ok(first) = inbox.recv() {
        let mut newest = first;
        for later in inbox.try_iter() {
            send(Reply::Skipped);
            newest = later;
        }
        let (n, segments) = newest;
        let started = Instant::now();
        let reply = match (&mut preview, &mut plain) {
            (Some(p), _) => {
                project.segments = segments;
                p.frame(&project, models, n).map(|f| Shown {
                    index: n,
                    source: color_image(&f.source),
                    result: Some(color_image(&f.result)),
                    edited: f.edited,
                    tracked_mesh: f.tracked_mesh,
                    target_mesh: f.target_mesh,
                    latency_ms: started.elapsed().as_secs_f64() * 1e3,
                })
            }
            (None, Some(reader)) => reader
                .frame(n)
                .map(|f| Shown {
                    index: n,
                    source: color_image(&f.image),
                    result: None,
                    edited: false,
                    tracked_mesh: None,
                    target_mesh: None,
                    latency_ms: started.elapsed().as_secs_f64() * 1e3,
                })
                .map_err(anyhow::Error::from),
            (None, None) => Err(anyhow::anyhow!(
                "{}",
                broken.as_deref().unwrap_or("the video cannot be read")
            )),
        };
        match reply {
            Ok(shown) => send(Reply::Frame(Box::new(shown))),
            Err(e) => {
                send(Reply::Skipped);
                send(Reply::Error(if broken.is_some() {
                    format!("{e:#}")
                } else {
                    format!("frame {n}: {e:#}")
                }));
            }
        }
    }
}

/// The curves thread: the whole timeline's output weights for the newest request.
fn serve_curves(mut project: Project, inbox: Receiver<(u64, Vec<Segment>)>, send: impl Fn(Reply)) {
    let models = ModelSet::bundled();
    while let Ok(first) = inbox.recv() {
        let mut newest = first;
        for later in inbox.try_iter() {
            send(Reply::CurvesSkipped);
            newest = later;
        }
        let (revision, segments) = newest;
        if project.performance.is_none() {
            send(Reply::Curves(revision, Vec::new()));
            continue;
        }
        project.segments = segments;
        match moodshift::transform::transform(&project, models) {
            Ok(c) => send(Reply::Curves(revision, c.frames)),
            Err(e) => {
                send(Reply::Curves(revision, Vec::new()));
                send(Reply::Error(e.to_string()));
            }
        }
    }
}

/// Thumbnails of every `step`-th frame of the project's video (once it is checked to be the
/// project's), `height` pixels high, decoded in one sequential pass on a thread of their own;
/// each arrives as a [`Reply::Thumbnail`] on the returned channel.
pub fn thumbnails(
    project: &Project,
    path: &Path,
    step: usize,
    height: u32,
    ctx: &egui::Context,
) -> Receiver<Reply> {
    let (project, path) = (project.clone(), path.to_path_buf());
    let (outbox, replies) = channel();
    let repaint = ctx.clone();
    std::thread::spawn(move || {
        crate::jobs::lower_priority();
        let video = project.verify_source(&path).map_err(anyhow::Error::from);
        let frames = match video.and_then(|v| Ok(moodshift::media::Frames::open(&v)?)) {
            Ok(f) => f,
            Err(e) => {
                let _ = outbox.send(Reply::Error(e.to_string()));
                return;
            }
        };
        for frame in frames {
            let Ok(frame) = frame else { break };
            if frame.index % step.max(1) != 0 {
                continue;
            }
            let (w, h) = frame.image.dimensions();
            let width = (w * height / h.max(1)).max(1);
            let small = image::imageops::thumbnail(&frame.image, width, height);
            if outbox
                .send(Reply::Thumbnail(frame.index, color_image(&small)))
                .is_err()
            {
                return;
            }
            repaint.request_repaint();
        }
    });
    replies
}

fn color_image(img: &image::RgbImage) -> egui::ColorImage {
    let (w, h) = img.dimensions();
    egui::ColorImage::from_rgb([w as usize, h as usize], img.as_raw())
}
