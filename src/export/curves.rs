//! Blendshape curves of a project as Live Link Face CSV, plain CSV or JSON.
//!
//! - `livelink`: the layout of Epic's Live Link Face app: `Timecode`, `BlendShapeCount` (61), the
//!   52 ARKit curves in the app's order and PascalCase names, then `HeadYaw`, `HeadPitch`,
//!   `HeadRoll`, `LeftEyeYaw`, `LeftEyePitch`, `LeftEyeRoll`, `RightEyeYaw`, `RightEyePitch`,
//!   `RightEyeRoll` in radians. The timecode is `HH:MM:SS:FF.mmm` from the frame's presentation
//!   time: FF the frame within the second at the nominal rate, mmm the thousandths of a frame.
//!   Frames without a face are written with zero weights (the app's convention for no data).
//! - `csv`: `frame,time_s,presence,` the 52 ARKit names, `head_yaw_deg,head_pitch_deg,
//!   head_roll_deg,tx_cm,ty_cm,tz_cm`; absent frames have empty cells.
//! - `json`: `{ "fps", "names", "frames": [{ "frame", "time_s", "presence", "weights", "head_deg",
//!   "translation_cm", "eyes_deg" }] }`, `null` where a frame has no value.

use std::fmt::Write as _;

use crate::face::rig::ARKIT;
use crate::fit::Presence;
use crate::project::Project;

/// The curve formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CurveFormat {
    /// Live Link Face CSV.
    Livelink,
    /// Plain CSV with frame numbers, times and presence.
    Csv,
    /// JSON.
    Json,
}

/// Live Link Face's column order of the 52 ARKit curves.
pub const LIVELINK_ORDER: [&str; 52] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawRight",
    "jawLeft",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthRight",
    "mouthLeft",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

const LIVELINK_TAIL: [&str; 9] = [
    "HeadYaw",
    "HeadPitch",
    "HeadRoll",
    "LeftEyeYaw",
    "LeftEyePitch",
    "LeftEyeRoll",
    "RightEyeYaw",
    "RightEyePitch",
    "RightEyeRoll",
];

fn pascal(name: &str) -> String {
    let mut c = name.chars();
    c.next()
        .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
        .unwrap_or_default()
}

/// `HH:MM:SS:FF.mmm` for a time in seconds at a nominal frame rate.
pub fn timecode(seconds: f64, fps: f64) -> String {
    let fps_whole = fps.round().max(1.0);
    let total = (seconds * fps).max(0.0);
    // Round to thousandths of a frame first so 0.9999… does not print as frame .1000.
    let thousandths = (total * 1000.0).round() as u64;
    let (frames, sub) = (thousandths / 1000, thousandths % 1000);
    let per_second = fps_whole as u64;
    let (secs, ff) = (frames / per_second, frames % per_second);
    format!(
        "{:02}:{:02}:{:02}:{:02}.{:03}",
        secs / 3600,
        (secs / 60) % 60,
        secs % 60,
        ff,
        sub
    )
}

fn nominal_fps(project: &Project) -> f64 {
    let (n, d) = project.video.frame_rate;
    if n > 0 && d > 0 {
        f64::from(n) / f64::from(d)
    } else {
        let t = &project.video.frame_times;
        if t.len() > 1 {
            (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]).max(1e-9)
        } else {
            25.0
        }
    }
}

/// The curves of a tracked project in `format`; an error when it has not been tracked yet.
pub fn render(project: &Project, format: CurveFormat) -> Result<String, String> {
    let perf = project
        .performance
        .as_ref()
        .ok_or("the project has no tracking yet; run `moodshift track` first")?;
    let fps = nominal_fps(project);
    let time = |i: usize| {
        project
            .video
            .frame_times
            .get(i)
            .copied()
            .unwrap_or(i as f64 / fps)
    };
    let mut out = String::new();
    match format {
        CurveFormat::Livelink => {
            let mut header = vec!["Timecode".to_string(), "BlendShapeCount".to_string()];
            header.extend(LIVELINK_ORDER.iter().map(|n| pascal(n)));
            header.extend(LIVELINK_TAIL.iter().map(|s| s.to_string()));
            out.push_str(&header.join(","));
            out.push('\n');
            let order: Vec<usize> = LIVELINK_ORDER
                .iter()
                .map(|n| ARKIT.iter().position(|a| a == n).expect("ARKit name"))
                .collect();
            for (i, f) in perf.frames.iter().enumerate() {
                let _ = write!(out, "{},61", timecode(time(i), fps));
                for &k in &order {
                    let _ = write!(out, ",{:.6}", f.weights.get(k).copied().unwrap_or(0.0));
                }
                let head = f.pose.map(|p| p.rotation_deg).unwrap_or([0.0; 3]);
                let eyes = f.eyes_deg.unwrap_or([0.0; 4]);
                let rad = |d: f64| d.to_radians();
                let tail = [
                    rad(head[0]),
                    rad(head[1]),
                    rad(head[2]),
                    rad(f64::from(eyes[0])),
                    rad(f64::from(eyes[1])),
                    0.0,
                    rad(f64::from(eyes[2])),
                    rad(f64::from(eyes[3])),
                    0.0,
                ];
                for v in tail {
                    let _ = write!(out, ",{v:.6}");
                }
                out.push('\n');
            }
        }
        CurveFormat::Csv => {
            out.push_str("frame,time_s,presence,");
            out.push_str(&ARKIT.join(","));
            out.push_str(",head_yaw_deg,head_pitch_deg,head_roll_deg,tx_cm,ty_cm,tz_cm\n");
            for (i, f) in perf.frames.iter().enumerate() {
                let _ = write!(out, "{i},{:.6},{}", time(i), presence_name(f.presence));
                for k in 0..52 {
                    match f.weights.get(k) {
                        Some(w) => {
                            let _ = write!(out, ",{w:.6}");
                        }
                        None => out.push(','),
                    }
                }
                match f.pose {
                    Some(p) => {
                        for v in p.rotation_deg.iter().chain(&p.translation_cm) {
                            let _ = write!(out, ",{v:.4}");
                        }
                    }
                    None => out.push_str(",,,,,,"),
                }
                out.push('\n');
            }
        }
        CurveFormat::Json => {
            let frames: Vec<serde_json::Value> = perf
                .frames
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    serde_json::json!({
                        "frame": i,
                        "time_s": time(i),
                        "presence": presence_name(f.presence),
                        "weights": (!f.weights.is_empty()).then_some(&f.weights),
                        "head_deg": f.pose.map(|p| p.rotation_deg),
                        "translation_cm": f.pose.map(|p| p.translation_cm),
                        "eyes_deg": f.eyes_deg,
                    })
                })
                .collect();
            let doc = serde_json::json!({
                "fps": fps,
                "names": ARKIT.to_vec(),
                "frames": frames,
            });
            out = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())? + "\n";
        }
    }
    Ok(out)
}

fn presence_name(p: Presence) -> &'static str {
    match p {
        Presence::Tracked => "tracked",
        Presence::Interpolated => "interpolated",
        Presence::Absent => "absent",
    }
}

/// `project` with the transformed curves (which must be current, see
/// [`crate::transform::ensure_transformed`]) in place of the tracked weights; none when they
/// have not been computed.
pub fn with_transformed_weights(project: &Project) -> Option<Project> {
    let curves = project.transformed.as_ref()?;
    let mut out = project.clone();
    let perf = out.performance.as_mut()?;
    for (frame, weights) in perf.frames.iter_mut().zip(&curves.frames) {
        frame.weights = weights.clone();
    }
    Some(out)
}

/// Writes the curves of `project` in `format` to `output` atomically (never over one of
/// `inputs`; over an existing file only with `overwrite`). Returns the frames written.
pub fn save(
    project: &Project,
    format: CurveFormat,
    output: &std::path::Path,
    inputs: &[&std::path::Path],
    overwrite: bool,
) -> anyhow::Result<usize> {
    use anyhow::Context;
    let text = render(project, format).map_err(anyhow::Error::msg)?;
    let out = crate::media::OutputFile::create(output, inputs, overwrite)?;
    std::fs::write(out.temp_path(), text)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    Ok(project.performance.as_ref().map_or(0, |p| p.frames.len()))
}
