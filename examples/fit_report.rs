//! Developer tool: tracks and fits clips and reports, per clip, the landmark reprojection error,
//! the focal length, the fit time, the mean smile and largest blink weights, and the correlation
//! of our curves with MediaPipe's blendshape network for its 10 most active outputs (the figures
//! of docs/BENCHMARKS.md and docs/RIG.md). Usage:
//!
//!   cargo run --release --example fit_report -- CLIP...

use std::time::Instant;

use moodshift::face::Template;
use moodshift::face::blendshapes::BlendshapeNet;
use moodshift::face::check;
use moodshift::face::rig::{self, ARKIT};
use moodshift::fit::{FitSettings, fit_clip};
use moodshift::track::{self, TrackerSettings};

/// The shapes an expression edit relies on, reported on every clip (docs/RIG.md).
const MAIN_SHAPES: [&str; 14] = [
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthUpperUpLeft",
    "mouthStretchLeft",
    "mouthPressLeft",
    "jawOpen",
    "browDownLeft",
    "browInnerUp",
    "browOuterUpLeft",
    "eyeBlinkLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "mouthPucker",
];

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt().max(1e-12)
}

fn std_dev(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt()
}

fn main() -> anyhow::Result<()> {
    let template = Template::bundled();
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let never = std::sync::atomic::AtomicBool::new(false);
    for clip in std::env::args().skip(1) {
        let t = track::track_video(
            clip.as_ref(),
            TrackerSettings::default(),
            &|_, _| {},
            &never,
        )?;
        let frames: Vec<Option<&[[f32; 3]]>> = moodshift::track::point_sets(&t.frames);
        let (w, h) = (t.info.video.width, t.info.video.height);
        let start = Instant::now();
        let Some(fit) = fit_clip(&template, &frames, w, h, FitSettings::default()) else {
            println!("{clip}: no face");
            continue;
        };
        let ms = start.elapsed().as_secs_f64() * 1e3 / frames.len().max(1) as f64;
        let (px, iod) = fit.mean_error().unwrap_or_default();
        // Our weights and the network's scores on the same tracked frames.
        let mut ours: Vec<Vec<f64>> = vec![Vec::new(); 52];
        let mut theirs: Vec<Vec<f64>> = vec![Vec::new(); 52];
        for (f, lm) in fit.frames.iter().zip(&t.frames) {
            let Some(lm) = lm else { continue };
            let s = check::reindex(
                &net.scores_for_landmarks(&lm.points)
                    .map_err(anyhow::Error::msg)?,
            );
            for k in 0..52 {
                ours[k].push(f64::from(f.weights[k]));
                theirs[k].push(f64::from(s[k]));
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let k = |n: &str| rig::index(n).expect("ARKit name");
        println!(
            "{clip}: {} frames, focal {:.0} px, error {px:.2} px = {:.2} % IOD, clip fit {ms:.1} ms/frame",
            frames.len(),
            fit.camera.focal_px,
            iod * 100.0
        );
        println!(
            "  smile mean L/R ours {:.2}/{:.2} net {:.2}/{:.2}; blink max L/R ours {:.2}/{:.2} net {:.2}/{:.2}",
            mean(&ours[k("mouthSmileLeft")]),
            mean(&ours[k("mouthSmileRight")]),
            mean(&theirs[k("mouthSmileLeft")]),
            mean(&theirs[k("mouthSmileRight")]),
            max(&ours[k("eyeBlinkLeft")]),
            max(&ours[k("eyeBlinkRight")]),
            max(&theirs[k("eyeBlinkLeft")]),
            max(&theirs[k("eyeBlinkRight")]),
        );
        let mut active: Vec<(usize, f64)> = (0..52).map(|k| (k, std_dev(&theirs[k]))).collect();
        active.sort_by(|a, b| b.1.total_cmp(&a.1));
        let r: Vec<(usize, f64)> = active[..10]
            .iter()
            .map(|&(k, _)| (k, pearson(&ours[k], &theirs[k])))
            .collect();
        let listed: Vec<String> = r
            .iter()
            .map(|(k, r)| format!("{} {r:.2}", ARKIT[*k]))
            .collect();
        println!(
            "  correlation with the network, 10 most active outputs (mean {:.2}): {}",
            r.iter().map(|x| x.1).sum::<f64>() / 10.0,
            listed.join(", ")
        );
        let main_r: Vec<String> = MAIN_SHAPES
            .iter()
            .map(|n| {
                let (a, b) = (&ours[k(n)], &theirs[k(n)]);
                // A curve the network never moves has no meaningful correlation.
                if std_dev(b) < 0.02 {
                    format!("{n} –")
                } else {
                    format!("{n} {:.2}", pearson(a, b))
                }
            })
            .collect();
        println!("  correlation, main shapes: {}", main_r.join(", "));
    }
    Ok(())
}
