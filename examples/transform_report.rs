//! Measures the transformation (Eq. 6) on real tracked clips — the bundled sample
//! `projects/carphone.ron`, and with `../shared/media` also LivePortrait d20 and MEAD W009's
//! neutral clip (tracked into `/tmp/moodshift-mapping-report/`) — mapped neutral → happy and
//! neutral → sad: how far the four key lip vertices move from the tracked expression with and
//! without the lip term, the second-difference energy of the mouth curves per variant (the
//! paper's Figure 8: cg, lip+cg, lip+smooth), and a plot of jawOpen on the sample as
//! `docs/transform_figure8.png` (green tracking, blue cg, cyan lip+cg, red lip+smooth).
//! The numbers in docs/TRANSFORM.md come from here.
//!
//! `cargo run --release --example transform_report`

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use image::{Rgb, RgbImage};
use moodshift::face::rig::{self, Rig};
use moodshift::face::topology::Template;
use moodshift::mapping::ModelSet;
use moodshift::project::{Project, Segment, TransformSettings, track_project};
use moodshift::transform;

const MOUTH: [&str; 8] = [
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLowerDownLeft",
    "mouthUpperUpLeft",
    "mouthSmileLeft",
    "mouthStretchLeft",
];

fn energy(curves: &[Vec<f32>], k: usize) -> f64 {
    let c: Vec<f32> = curves
        .iter()
        .filter(|v| !v.is_empty())
        .map(|v| v[k])
        .collect();
    c.windows(3)
        .map(|w| f64::from(w[2] - 2.0 * w[1] + w[0]).powi(2))
        .sum::<f64>()
        / c.len().max(1) as f64
}

fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), colour: Rgb<u8>) {
    let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) * 2.0)
        .ceil()
        .max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (px, py) = (x as i64 + dx, y as i64 + dy);
            if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                img.put_pixel(px as u32, py as u32, colour);
            }
        }
    }
}

fn plot(curves: &[(&[Vec<f32>], Rgb<u8>)], k: usize, path: &Path) -> anyhow::Result<()> {
    let (w, h, margin) = (900u32, 300u32, 20f32);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let n = curves[0].0.len().max(2);
    let x = |i: usize| margin + (w as f32 - 2.0 * margin) * i as f32 / (n - 1) as f32;
    let y = |v: f32| h as f32 - margin - (h as f32 - 2.0 * margin) * v.clamp(0.0, 1.0);
    // Axes and gridlines at 0, 0.25 … 1.
    for g in 0..=4 {
        let v = g as f32 / 4.0;
        line(
            &mut img,
            (margin, y(v)),
            (w as f32 - margin, y(v)),
            Rgb([225, 225, 225]),
        );
    }
    line(&mut img, (margin, y(0.0)), (margin, y(1.0)), Rgb([0, 0, 0]));
    for (c, colour) in curves {
        for i in 1..c.len() {
            if c[i - 1].is_empty() || c[i].is_empty() {
                continue;
            }
            line(
                &mut img,
                (x(i - 1), y(c[i - 1][k])),
                (x(i), y(c[i][k])),
                *colour,
            );
        }
    }
    img.save(path)?;
    Ok(())
}

fn report(name: &str, project: &Project, plot_to: Option<&Path>) -> anyhow::Result<()> {
    let models = ModelSet::bundled();
    let perf = project.performance.as_ref().unwrap();
    let rig = Rig::for_subject(&Template::bundled(), &perf.identity);
    let keys = TransformSettings::default().key_vertices;
    let tracked: Vec<Vec<f32>> = perf.frames.iter().map(|f| f.weights.clone()).collect();
    for to in ["happy", "sad"] {
        let mut p = project.clone();
        p.segments = vec![Segment {
            start: 0,
            end: p.video.frames,
            expression: to.into(),
            intensity: 1.0,
            ease_in: 0,
            ease_out: 0,
            source: Some("neutral".into()),
        }];
        let run = |window: usize, alpha: f64| {
            let s = TransformSettings {
                window,
                alpha,
                ..Default::default()
            };
            transform::transform_with(&p, models, &s).unwrap().frames
        };
        let variants = [
            ("cg", run(0, 0.0)),
            ("lip+cg", run(0, 1000.0)),
            ("lip+smooth", run(1, 1000.0)),
        ];
        println!("\n{name} → {to} ({} frames)", tracked.len());
        println!(
            "| variant | key lips moved, mean mm | max mm | mouth 2nd-diff energy ×1e3 | smile L | jawOpen |"
        );
        println!("|---|---|---|---|---|---|");
        let mouth: Vec<usize> = MOUTH.iter().map(|n| rig::index(n).unwrap()).collect();
        let (smile, jaw) = (
            rig::index("mouthSmileLeft").unwrap(),
            rig::index("jawOpen").unwrap(),
        );
        let mean = |c: &[Vec<f32>], k: usize| {
            let v: Vec<f32> = c.iter().filter(|v| !v.is_empty()).map(|v| v[k]).collect();
            v.iter().sum::<f32>() / v.len().max(1) as f32
        };
        let rows = std::iter::once(("tracking", tracked.clone())).chain(variants.iter().cloned());
        for (label, curves) in rows {
            let (mut sum, mut count, mut worst) = (0.0f64, 0usize, 0.0f64);
            for (a, b) in tracked.iter().zip(&curves) {
                if a.is_empty() {
                    continue;
                }
                let (sa, sb) = (rig.linear_shape(a), rig.linear_shape(b));
                for &k in &keys {
                    let d = (0..3)
                        .map(|c| (sa[k][c] - sb[k][c]).powi(2))
                        .sum::<f32>()
                        .sqrt();
                    sum += f64::from(d) * 10.0;
                    worst = worst.max(f64::from(d) * 10.0);
                    count += 1;
                }
            }
            let e: f64 = mouth.iter().map(|&k| energy(&curves, k)).sum();
            println!(
                "| {label} | {:.3} | {worst:.3} | {:.2} | {:.3} | {:.3} |",
                sum / count.max(1) as f64,
                e * 1e3,
                mean(&curves, smile),
                mean(&curves, jaw)
            );
        }
        if let (Some(path), "happy") = (plot_to, to) {
            let series = [
                (&tracked[..], Rgb([0, 160, 0])),
                (&variants[0].1[..], Rgb([0, 0, 230])),
                (&variants[1].1[..], Rgb([0, 200, 220])),
                (&variants[2].1[..], Rgb([220, 0, 0])),
            ];
            plot(&series, jaw, path)?;
            println!("plot of jawOpen: {}", path.display());
        }
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sample = Project::load(&root.join("projects/carphone.ron"))?;
    report(
        "carphone (bundled sample)",
        &sample,
        Some(&root.join("docs/transform_figure8.png")),
    )?;
    let media = root.join("../shared/media");
    if !media.exists() {
        println!("\n../shared/media absent: only the sample");
        return Ok(());
    }
    let work = PathBuf::from("/tmp/moodshift-mapping-report");
    std::fs::create_dir_all(&work)?;
    let never = AtomicBool::new(false);
    for rel in [
        "talking/liveportrait_d20.mp4",
        "mead/W009_front_neutral_level1_001.mp4",
    ] {
        let stem = Path::new(rel)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .to_string();
        let path = work.join(format!("{stem}.ron"));
        if Project::load(&path).map_or(true, |p| p.performance.is_none()) {
            Project::new(&media.join(rel), &path, Default::default())?.save(&path)?;
            track_project(&path, &|_, _| {}, &never)?;
        }
        report(rel, &Project::load(&path)?, None)?;
    }
    Ok(())
}
