//! Re-rendering tracked frames: the face region reproduces the video frame (PSNR inside the face
//! mask) with the static albedo and with the dynamic texture; the CLI writes its outputs.

mod common;

use std::path::Path;
use std::process::Command;

use moodshift::appearance::clip::{AppearanceSettings, ProjectRenderer};

/// Mean face PSNR over every tracked frame: (static albedo, dynamic texture, worst static).
fn mean_psnr(project: &Path) -> (f64, f64, f64) {
    // Its speed is a benchmark's (`examples/render_report.rs`, docs/BENCHMARKS.md), not a
    // test's: it depends on the machine.
    let mut r = ProjectRenderer::open(project, &AppearanceSettings::default()).unwrap();
    let (mut a, mut d, mut worst, mut n) = (0.0, 0.0, f64::MAX, 0.0);
    for i in 0..r.frame_count() {
        if !r.is_tracked(i) {
            continue;
        }
        let f = r.render(i).unwrap();
        a += f.psnr_albedo;
        d += f.psnr_dynamic;
        worst = worst.min(f.psnr_albedo);
        n += 1.0;
    }
    (a / n, d / n, worst)
}

#[test]
fn the_example_project_re_renders_its_frames() {
    let project = Path::new(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron");
    let (albedo, dynamic, worst) = mean_psnr(&project);
    eprintln!(
        "carphone: face PSNR {albedo:.2} dB static albedo (worst frame {worst:.2}), {dynamic:.2} dB dynamic texture"
    );
    assert!(albedo >= 24.0, "{albedo}");
    assert!(dynamic >= 28.0, "{dynamic}");
    assert!(dynamic > albedo, "per-frame detail should help");
}

#[test]
fn shared_clips_re_render_their_frames() {
    for rel in [
        "mead/W009_front_happy_level3_001.mp4",
        "talking/liveportrait_d12.mp4",
    ] {
        let Some(video) = common::shared_media(rel) else {
            eprintln!("skipped: ../shared/media/{rel} is absent");
            continue;
        };
        let dir = tempfile::tempdir().unwrap();
        let project = dir.path().join("clip.ron");
        moodshift::project::Project::new(&video, &project, Default::default())
            .unwrap()
            .save(&project)
            .unwrap();
        let never = std::sync::atomic::AtomicBool::new(false);
        moodshift::project::track_project(&project, &|_, _| {}, &never).unwrap();
        let (albedo, dynamic, worst) = mean_psnr(&project);
        eprintln!(
            "{rel}: face PSNR {albedo:.2} dB static albedo (worst frame {worst:.2}), {dynamic:.2} dB dynamic texture"
        );
        assert!(albedo >= 24.0 && dynamic >= 28.0, "{rel}");
    }
}

#[test]
fn render_command_writes_the_comparison_the_passes_and_the_albedo() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("carphone.mp4");
    std::fs::copy(moodshift::samples::carphone(), &video).unwrap();
    let project = dir.path().join("carphone.ron");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_moodshift"))
            .args(args)
            .output()
            .unwrap()
    };
    let p = project.to_str().unwrap();
    assert!(run(&["new", video.to_str().unwrap()]).status.success());
    // Before tracking: a clear error, no output.
    let png = dir.path().join("r.png");
    let o = run(&["render", p, "--frame", "5", "-o", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("moodshift track"));
    assert!(!png.exists());
    assert!(run(&["track", p]).status.success());
    let exr = dir.path().join("p.exr");
    let o = run(&[
        "render",
        p,
        "--frame",
        "5",
        "-o",
        png.to_str().unwrap(),
        "--passes",
        exr.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("face PSNR"), "{out}");
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (4 * 176, 144));
    let layers = moodshift::render::exr_passes::read_layers(&exr).unwrap();
    let names: Vec<String> = layers.iter().map(|(l, c, _)| format!("{l}.{c}")).collect();
    for want in ["colour.R", "colour.A", "depth.Z", "normal.X", "uv.U"] {
        assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
    }
    assert!(layers.iter().all(|(_, _, v)| v.len() == 176 * 144));
    // The appearance is kept beside the project and recorded in it.
    assert!(dir.path().join("carphone.albedo.exr").exists());
    assert!(dir.path().join("carphone.albedo.png").exists());
    let loaded = moodshift::project::Project::load(&project).unwrap();
    let record = loaded.appearance.expect("appearance recorded");
    assert_eq!(record.texture_size, 512);
    assert_eq!(record.estimated_from.len(), 20);
    // Frames out of range give a clear error.
    let o = run(&[
        "render",
        p,
        "--frame",
        "999",
        "-o",
        png.to_str().unwrap(),
        "--overwrite",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("out of range"));
}
