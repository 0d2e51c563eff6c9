//! The tracking stage: MediaPipe face detection and 468/478-point face-mesh landmarks, run with
//! tract, frame to frame (paper §3, first step).
//!
//! Per frame the tracker crops the face ROI predicted from the previous frame's landmarks, runs the
//! mesh model, and keeps the face while its presence score stays ≥ 0.5 and the face is large
//! enough to be one ([`MIN_EYE_SPAN_PX`]); otherwise (and on the first frame) it runs the
//! detector on the same frame and starts again from the detection.

mod detect;
mod mesh;
mod models;
pub mod ops;
pub mod overlay;
mod warp;

use image::RgbImage;

pub use models::{ASSETS, asset_sha256};
pub use warp::Border;

use models::{Model, Models};

/// The least distance between the outer eye corners, in pixels, of a face the tracker keeps.
/// The mesh model finds "faces" of 5–8 px in noise-like pictures (a 64×64 test pattern: 351 of
/// 600 frames); a real face that small (about 25 px wide) has too few pixels to track or edit.
pub const MIN_EYE_SPAN_PX: f32 = 10.0;

/// Whether the landmarks are those of a face large enough to be one.
fn large_enough(points: &[[f32; 3]]) -> bool {
    let (a, b) = crate::face::topology::OUTER_EYE_CORNERS;
    match (points.get(a), points.get(b)) {
        (Some(p), Some(q)) => (p[0] - q[0]).hypot(p[1] - q[1]) >= MIN_EYE_SPAN_PX,
        _ => false,
    }
}

/// A rotated rectangle in image pixels; rotation in radians, positive = clockwise on screen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Roi {
    /// Centre x.
    pub cx: f32,
    /// Centre y.
    pub cy: f32,
    /// Width.
    pub width: f32,
    /// Height.
    pub height: f32,
    /// Rotation.
    pub rotation: f32,
}

/// One detected face in image pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Confidence in [0, 1].
    pub score: f32,
    /// Box left edge.
    pub xmin: f32,
    /// Box top edge.
    pub ymin: f32,
    /// Box width.
    pub width: f32,
    /// Box height.
    pub height: f32,
    /// The subject's right eye, left eye, nose tip, mouth centre, right and left ear tragion.
    pub keypoints: [(f32, f32); 6],
}

impl Detection {
    /// Box area in square pixels.
    pub fn area(&self) -> f32 {
        self.width * self.height
    }
}

/// Which face-mesh network to run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum MeshModel {
    /// `face_landmark.tflite`: 468 points.
    #[value(name = "468")]
    Mesh468,
    /// `face_landmark_with_attention.tflite`: 478 points with refined lips, eyes and irises.
    #[default]
    #[value(name = "478")]
    Mesh478,
}

impl MeshModel {
    /// Number of landmarks the model gives.
    pub fn points(self) -> usize {
        match self {
            MeshModel::Mesh468 => 468,
            MeshModel::Mesh478 => 478,
        }
    }
}

/// The landmarks of one face in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FaceLandmarks {
    /// 468 or 478 points: x, y in image pixels; z relative depth in pixels (more negative =
    /// closer to the camera; origin near the mesh's centre).
    pub points: Vec<[f32; 3]>,
    /// Face presence score in [0, 1].
    pub presence: f32,
    /// The crop the landmarks were computed in.
    pub roi: Roi,
    /// True when this frame's ROI came from the detector (first frame or re-acquisition).
    pub detected: bool,
}

/// Tracker settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerSettings {
    /// Mesh network.
    pub model: MeshModel,
    /// Which face to follow when tracking starts: 0 = the largest, 1 = the next, …
    pub face_index: usize,
    /// Minimum presence score to keep a face (MediaPipe's `min_tracking_confidence`).
    pub min_presence: f32,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            model: MeshModel::Mesh478,
            face_index: 0,
            min_presence: 0.5,
        }
    }
}

/// Errors of the tracking stage.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// A model asset is damaged or does not match its recorded hash.
    #[error(
        "face model '{0}' is damaged (sha256 mismatch); rebuild moodshift from a clean checkout"
    )]
    Asset(&'static str),
    /// tract failed to load or run a model.
    #[error("running the face model failed: {0}")]
    Inference(String),
    /// Reading the video failed.
    #[error(transparent)]
    Media(#[from] crate::media::MediaError),
}

/// The landmarks of the followed face in every frame of a video.
#[derive(Clone, Debug)]
pub struct VideoTrack {
    /// The probed video.
    pub info: crate::media::MediaInfo,
    /// Frame `n`'s landmarks, `None` where the face is not in the frame.
    pub frames: Vec<Option<FaceLandmarks>>,
    /// Frames the decoder could not give (a damaged stream), tracked as no face.
    pub damaged: Vec<usize>,
}

impl VideoTrack {
    /// Frames in which the face was found.
    pub fn found(&self) -> usize {
        self.frames.iter().filter(|f| f.is_some()).count()
    }

    /// Frames whose ROI came from the detector (start and re-acquisitions).
    pub fn detections(&self) -> usize {
        self.frames.iter().flatten().filter(|f| f.detected).count()
    }
}

/// Each frame's landmark points (`None` where no face was found), the form the fit reads.
pub fn point_sets(frames: &[Option<FaceLandmarks>]) -> Vec<Option<&[[f32; 3]]>> {
    frames
        .iter()
        .map(|f| f.as_ref().map(|f| &f.points[..]))
        .collect()
}

/// Tracks the face through a whole video: decoding on its own thread, tracking in this one.
/// `progress` is called with (frames done, frames total); setting `cancel` stops the pass.
pub fn track_video(
    path: &std::path::Path,
    settings: TrackerSettings,
    progress: &dyn Fn(usize, usize),
    cancel: &std::sync::atomic::AtomicBool,
) -> Result<VideoTrack, TrackError> {
    let mut out: Vec<Option<FaceLandmarks>> = Vec::new();
    let pass = track_frames(
        path,
        settings,
        &Resume::default(),
        &mut |index, face| {
            if out.len() <= index {
                out.resize(index + 1, None);
            }
            out[index] = face;
            Ok(())
        },
        progress,
        cancel,
    )?;
    out.resize(pass.info.frame_count().max(out.len()), None);
    Ok(VideoTrack {
        info: pass.info,
        frames: out,
        damaged: pass.damaged,
    })
}

/// Where a tracking pass starts: the first frame to track and the tracker's memory of the
/// frames before it, so that a resumed pass gives the same landmarks as an uninterrupted one.
#[derive(Clone, Debug, Default)]
pub struct Resume {
    /// First frame to track (earlier frames are decoded and skipped).
    pub frame: usize,
    /// The last face seen before `frame` (coded-frame pixels), and whether it was in the frame
    /// just before `frame`.
    pub last_seen: Option<(Vec<[f32; 3]>, bool)>,
}

/// What a tracking pass went through.
#[derive(Clone, Debug)]
pub struct TrackPass {
    /// The probed video.
    pub info: crate::media::MediaInfo,
    /// Frames the decoder could not give (a damaged stream: a packet it had to drop), handed
    /// to `on_frame` as no face so that the frame numbers stay those of the video.
    pub damaged: Vec<usize>,
}

/// Tracks the face from `resume.frame` to the end, handing each frame's landmarks (coded-frame
/// pixels) to `on_frame` in order, every frame number once (one the decoder could not give as
/// no face, listed in the pass's `damaged`); returns the probed video. `progress` gets (frames
/// done, total); setting `cancel` stops the pass with [`crate::media::MediaError::Cancelled`].
pub fn track_frames(
    path: &std::path::Path,
    settings: TrackerSettings,
    resume: &Resume,
    on_frame: &mut dyn FnMut(usize, Option<FaceLandmarks>) -> Result<(), TrackError>,
    progress: &dyn Fn(usize, usize),
    cancel: &std::sync::atomic::AtomicBool,
) -> Result<TrackPass, TrackError> {
    use std::sync::atomic::Ordering;
    let frames = crate::media::Frames::open(path)?;
    let info = frames.info().clone();
    let total = info.frame_count();
    let mut tracker = FaceTracker::new(settings)?;
    let turn = DisplayTurn::from_rotation(info.video.rotation);
    if let Some((points, just_before)) = &resume.last_seen {
        let (w, h) = (info.video.width, info.video.height);
        tracker.resume(&turn.to_upright_points(points, w, h), *just_before);
    }
    let (tx, rx) = std::sync::mpsc::sync_channel(4);
    std::thread::scope(|s| {
        let decode = s.spawn(move || {
            for frame in frames {
                if tx.send(frame).is_err() {
                    break;
                }
            }
        });
        let mut result = Ok(());
        let mut next = resume.frame;
        let mut damaged = Vec::new();
        for frame in rx.iter() {
            if cancel.load(Ordering::Relaxed) {
                result = Err(TrackError::Media(crate::media::MediaError::Cancelled));
                break;
            }
            let frame = match frame {
                Ok(f) => f,
                Err(e) => {
                    result = Err(e.into());
                    break;
                }
            };
            if frame.index < next {
                if frame.index >= resume.frame {
                    tracing::debug!("frame {} decoded twice; the second is ignored", frame.index);
                }
                continue;
            }
            // Frames the decoder skipped (damaged packets) are no face.
            if let Err(e) = skip_damaged(next..frame.index, &mut damaged, on_frame) {
                result = Err(e);
                break;
            }
            next = frame.index + 1;
            let upright = turn.upright(&frame.image);
            let face = match tracker.track(upright.as_ref().unwrap_or(&frame.image)) {
                Ok(face) => {
                    face.map(|f| turn.to_coded(f, frame.image.width(), frame.image.height()))
                }
                Err(e) => {
                    result = Err(e);
                    break;
                }
            };
            if let Err(e) = on_frame(frame.index, face) {
                result = Err(e);
                break;
            }
            progress(frame.index + 1, total);
        }
        drop(rx);
        let _ = decode.join();
        // The end of the stream short of the frame count: the last frames were damaged.
        if result.is_ok() && next < total && !cancel.load(Ordering::Relaxed) {
            result = skip_damaged(next..total, &mut damaged, on_frame);
        }
        result.map(|()| TrackPass { info, damaged })
    })
}

/// Hands the frames of `missing` to `on_frame` as no face and lists them in `damaged`.
fn skip_damaged(
    missing: std::ops::Range<usize>,
    damaged: &mut Vec<usize>,
    on_frame: &mut dyn FnMut(usize, Option<FaceLandmarks>) -> Result<(), TrackError>,
) -> Result<(), TrackError> {
    for index in missing {
        tracing::debug!("frame {index} could not be decoded; tracked as no face");
        on_frame(index, None)?;
        damaged.push(index);
    }
    Ok(())
}

/// Follows one face through a video, frame by frame.
pub struct FaceTracker {
    models: Models,
    settings: TrackerSettings,
    anchors: Vec<(f32, f32)>,
    /// The ROI for the next frame, from this frame's landmarks.
    next_roi: Option<Roi>,
    /// Where the followed face was last seen (centre and ROI side), for re-acquisition.
    last_seen: Option<(f32, f32, f32)>,
}

impl FaceTracker {
    /// Loads the detector and the chosen mesh model.
    pub fn new(settings: TrackerSettings) -> Result<Self, TrackError> {
        Ok(FaceTracker {
            models: Models::load(settings.model)?,
            settings,
            anchors: detect::anchors(),
            next_roi: None,
            last_seen: None,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &TrackerSettings {
        &self.settings
    }

    /// Forgets the followed face (the next frame starts with a detection).
    pub fn reset(&mut self) {
        self.next_roi = None;
        self.last_seen = None;
    }

    /// Continues from an earlier pass: `points` (upright-picture pixels) are the last face seen;
    /// `just_before` says it was in the previous frame, so the next frame reuses its ROI.
    pub fn resume(&mut self, points: &[[f32; 3]], just_before: bool) {
        let next = roi_from_landmarks(points);
        self.next_roi = just_before.then_some(next);
        self.last_seen = Some((next.cx, next.cy, next.width));
    }

    /// All faces the detector finds in an image, strongest first.
    pub fn detect(&self, image: &RgbImage) -> Result<Vec<Detection>, TrackError> {
        let (input, letterbox) = detect::input_tensor(image);
        let out = self
            .models
            .run(Model::Detector, input, [1, detect::INPUT, detect::INPUT, 3])?;
        Ok(detect::decode(&out[0], &out[1], &self.anchors, &letterbox))
    }

    /// Runs the mesh on one ROI of an image.
    pub fn landmarks_in(&self, image: &RgbImage, roi: &Roi) -> Result<FaceLandmarks, TrackError> {
        let input = warp::roi_to_tensor(
            image,
            roi,
            mesh::INPUT,
            mesh::INPUT,
            Border::Replicate,
            (0.0, 1.0),
        );
        let out = self.models.run(
            Model::Mesh(self.settings.model),
            input,
            [1, mesh::INPUT, mesh::INPUT, 3],
        )?;
        let raw = models::mesh_output(self.settings.model, &out);
        let presence = 1.0 / (1.0 + (-raw.presence_logit).exp());
        let points = mesh::project(&mesh::refine(&raw), roi);
        Ok(FaceLandmarks {
            points,
            presence,
            roi: *roi,
            detected: false,
        })
    }

    /// Landmarks of the followed face in the next frame of a video, or `None` when it is not in
    /// the frame. Frames must come in presentation order.
    pub fn track(&mut self, image: &RgbImage) -> Result<Option<FaceLandmarks>, TrackError> {
        if let Some(roi) = self.next_roi {
            let face = self.landmarks_in(image, &roi)?;
            if face.presence >= self.settings.min_presence && large_enough(&face.points) {
                return Ok(Some(self.follow(face)));
            }
        }
        // Lost, or not found yet: detect on this very frame.
        self.next_roi = None;
        let detections = self.detect(image)?;
        let Some(det) = self.choose(&detections) else {
            return Ok(None);
        };
        let roi = roi_from_detection(&det);
        let mut face = self.landmarks_in(image, &roi)?;
        if face.presence < self.settings.min_presence || !large_enough(&face.points) {
            return Ok(None);
        }
        face.detected = true;
        Ok(Some(self.follow(face)))
    }

    fn follow(&mut self, face: FaceLandmarks) -> FaceLandmarks {
        let next = roi_from_landmarks(&face.points);
        self.next_roi = Some(next);
        self.last_seen = Some((next.cx, next.cy, next.width));
        face
    }

    /// The detection to follow: near where the face was last seen, else by size rank.
    fn choose(&self, detections: &[Detection]) -> Option<Detection> {
        if let Some((x, y, side)) = self.last_seen {
            let near = detections
                .iter()
                .map(|d| {
                    let (cx, cy) = (d.xmin + d.width / 2.0, d.ymin + d.height / 2.0);
                    (((cx - x).powi(2) + (cy - y).powi(2)).sqrt(), d)
                })
                .filter(|(dist, _)| *dist <= 1.5 * side)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, d)) = near {
                return Some(*d);
            }
        }
        let mut by_size: Vec<&Detection> = detections.iter().collect();
        by_size.sort_by(|a, b| b.area().total_cmp(&a.area()));
        by_size.get(self.settings.face_index).map(|d| **d)
    }
}

/// The quarter turn a player applies to show coded frames upright (from the display matrix).
/// The face detector expects upright faces, so phone videos are tracked upright and the
/// landmarks mapped back into coded-frame pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisplayTurn {
    /// Shown as coded.
    None,
    /// Turned 90° clockwise.
    Clockwise,
    /// Turned 180°.
    Half,
    /// Turned 90° counter-clockwise.
    CounterClockwise,
}

impl DisplayTurn {
    /// From FFmpeg's display-matrix rotation (degrees counter-clockwise); the nearest quarter.
    pub fn from_rotation(rotation: f64) -> Self {
        // FFmpeg's autorotate turns the picture by −rotation.
        match (-rotation / 90.0).round().rem_euclid(4.0) as i32 {
            1 => DisplayTurn::Clockwise,
            2 => DisplayTurn::Half,
            3 => DisplayTurn::CounterClockwise,
            _ => DisplayTurn::None,
        }
    }

    /// The frame as a viewer sees it (`None` when no turn is needed).
    pub fn upright(self, image: &RgbImage) -> Option<RgbImage> {
        match self {
            DisplayTurn::None => None,
            DisplayTurn::Clockwise => Some(image::imageops::rotate90(image)),
            DisplayTurn::Half => Some(image::imageops::rotate180(image)),
            DisplayTurn::CounterClockwise => Some(image::imageops::rotate270(image)),
        }
    }

    /// Maps a point of the upright picture back into the coded `w` × `h` frame.
    fn coded_point(self, x: f32, y: f32, w: f32, h: f32) -> (f32, f32) {
        match self {
            DisplayTurn::None => (x, y),
            DisplayTurn::Clockwise => (y, h - x),
            DisplayTurn::Half => (w - x, h - y),
            DisplayTurn::CounterClockwise => (w - y, x),
        }
    }

    /// Maps coded-frame points (of a `width` × `height` frame) into the upright picture.
    pub fn to_upright_points(self, points: &[[f32; 3]], width: u32, height: u32) -> Vec<[f32; 3]> {
        let (w, h) = (width as f32, height as f32);
        points
            .iter()
            .map(|p| {
                let (x, y) = match self {
                    DisplayTurn::None => (p[0], p[1]),
                    DisplayTurn::Clockwise => (h - p[1], p[0]),
                    DisplayTurn::Half => (w - p[0], h - p[1]),
                    DisplayTurn::CounterClockwise => (p[1], w - p[0]),
                };
                [x, y, p[2]]
            })
            .collect()
    }

    /// Maps landmarks found in the upright picture back to the coded `width` × `height` frame.
    pub fn to_coded(self, mut face: FaceLandmarks, width: u32, height: u32) -> FaceLandmarks {
        use std::f32::consts::{FRAC_PI_2, PI};
        let (w, h) = (width as f32, height as f32);
        for p in &mut face.points {
            (p[0], p[1]) = self.coded_point(p[0], p[1], w, h);
        }
        (face.roi.cx, face.roi.cy) = self.coded_point(face.roi.cx, face.roi.cy, w, h);
        let turn = match self {
            DisplayTurn::None => 0.0,
            DisplayTurn::Clockwise => -FRAC_PI_2,
            DisplayTurn::Half => PI,
            DisplayTurn::CounterClockwise => FRAC_PI_2,
        };
        face.roi.rotation = normalize_radians(face.roi.rotation + turn);
        face
    }
}

fn normalize_radians(a: f32) -> f32 {
    use std::f32::consts::PI;
    a - 2.0 * PI * ((a + PI) / (2.0 * PI)).floor()
}

/// Eye-line rotation (target 0) from two points, MediaPipe's DetectionsToRects formula.
fn rotation_from(p0: (f32, f32), p1: (f32, f32)) -> f32 {
    normalize_radians(-(-(p1.1 - p0.1)).atan2(p1.0 - p0.0))
}

/// MediaPipe's face ROI from a detection: box centre, eye-line rotation, square of 1.5× the long
/// side.
pub fn roi_from_detection(d: &Detection) -> Roi {
    let side = 1.5 * d.width.max(d.height);
    Roi {
        cx: d.xmin + d.width / 2.0,
        cy: d.ymin + d.height / 2.0,
        width: side,
        height: side,
        rotation: rotation_from(d.keypoints[0], d.keypoints[1]),
    }
}

/// MediaPipe's ROI for the next frame: bounding box of all landmarks, rotation from the outer eye
/// corners (33 → 263), square of 1.5× the long side.
pub fn roi_from_landmarks(points: &[[f32; 3]]) -> Roi {
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for p in points {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let side = 1.5 * (x1 - x0).max(y1 - y0);
    Roi {
        cx: (x0 + x1) / 2.0,
        cy: (y0 + y1) / 2.0,
        width: side,
        height: side,
        rotation: rotation_from(
            (points[33][0], points[33][1]),
            (points[263][0], points[263][1]),
        ),
    }
}
