//! The `moodshift` binary: help, one-line errors with non-zero exit, and the demo.

mod common;

use std::process::{Command, Output};

fn moodshift(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_moodshift"))
        .args(args)
        .output()
        .expect("the moodshift binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn every_command_has_help() {
    for cmd in [
        &["--help"][..],
        &["probe", "--help"],
        &["transcode", "--help"],
        &["demo", "--help"],
        &["bench", "--help"],
    ] {
        let o = moodshift(cmd);
        assert!(o.status.success(), "{cmd:?}");
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("Usage"),
            "{cmd:?}"
        );
    }
}

#[test]
fn probe_reports_the_sample() {
    let sample = moodshift::samples::demo_clip();
    let o = moodshift(&["probe", sample.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("480x480"), "{text}");
    assert!(text.contains("frames:     120"), "{text}");
    assert!(
        text.contains("audio:      stream 1 aac 48000 Hz 1 ch"),
        "{text}"
    );
}

#[test]
fn errors_are_one_line_with_a_failure_exit() {
    let dir = tempfile::tempdir().unwrap();
    let sample = moodshift::samples::demo_clip();
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"\0\0\0 definitely not a video").unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec!["probe".into(), junk.display().to_string()],
        vec![
            "probe".into(),
            dir.path().join("missing.mov").display().to_string(),
        ],
        vec![
            "transcode".into(),
            sample.display().to_string(),
            sample.display().to_string(),
            "--overwrite".into(),
        ],
        vec![
            "transcode".into(),
            junk.display().to_string(),
            dir.path().join("o.mp4").display().to_string(),
        ],
    ];
    for args in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = moodshift(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = stderr(&o);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
    assert!(!dir.path().join("o.mp4").exists());
}

#[test]
fn transcode_and_demo_write_their_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("carphone.mkv");
    let carphone = moodshift::samples::carphone();
    let o = moodshift(&[
        "transcode",
        carphone.to_str().unwrap(),
        out.to_str().unwrap(),
        "--preset",
        "veryfast",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(common::ffprobe_frame_count(&out), 120);
    // A second run without --overwrite keeps the first file.
    let o = moodshift(&[
        "transcode",
        carphone.to_str().unwrap(),
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--overwrite"));

    let demo = dir.path().join("out/demo.mp4");
    let o = moodshift(&["demo", "-o", demo.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(common::ffprobe_frame_count(&demo), 120);
    let (audio, _) = common::ffprobe_packets(&demo, "a", 0);
    let (original, _) = common::ffprobe_packets(&moodshift::samples::demo_clip(), "a", 0);
    assert_eq!(audio, original, "demo audio copied packet for packet");
}
