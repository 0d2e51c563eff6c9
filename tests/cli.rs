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
        &["new", "--help"],
        &["track", "--help"],
        &["curves", "--help"],
        &["render", "--help"],
        &["train", "--help"],
        &["detect", "--help"],
        &["map", "--help"],
        &["export", "--help"],
        &["transform", "--help"],
        &["preview", "--help"],
        &["check", "--help"],
        &["segment", "--help"],
        &["segment", "add", "--help"],
        &["segment", "set", "--help"],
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
        vec![
            "check".into(),
            junk.display().to_string(),
            "--against".into(),
            sample.display().to_string(),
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

/// `transform` checks its output, its encoder settings and its numbers before tracking (issue
/// 20): a bad CRF, a container it cannot write, the input as output, a negative intensity fail
/// at once with a one-line message in the user's words, and nothing is left in the folder.
#[test]
fn transform_checks_its_output_before_it_tracks_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let carphone = moodshift::samples::carphone();
    let out = |name: &str| dir.path().join(name).display().to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--crf".into(), "-5".into(), "-o".into(), out("a.mp4")],
            "--crf -5: give a value from 0",
        ),
        (
            vec!["-o".into(), out("a.avi")],
            "unsupported output container '.avi'",
        ),
        (
            vec!["-o".into(), carphone.display().to_string()],
            "never overwrites its input",
        ),
        (
            vec!["--intensity".into(), "-1".into(), "-o".into(), out("a.mp4")],
            "intensity -1 is outside 0–1",
        ),
    ];
    for (extra, message) in cases {
        let mut args: Vec<String> = vec![
            "transform".into(),
            carphone.display().to_string(),
            "--to".into(),
            "happy".into(),
        ];
        args.extend(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = moodshift(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = stderr(&o);
        assert!(
            err.starts_with("error: ") && err.contains(message),
            "{args:?}: {err}"
        );
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        // Tracking would have left the project, its backup and the landmark cache.
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert!(left.is_empty(), "{args:?} left {left:?}");
    }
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
    // An unedited re-encode reads as no change: no cue moves by 0.03 over the whole clip.
    let o = moodshift(&[
        "check",
        out.to_str().unwrap(),
        "--against",
        carphone.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let checks: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(checks[0]["label"], "whole clip");
    assert_eq!(checks[0]["frames_read"], 120);
    for cue in checks[0]["cues"].as_array().unwrap() {
        let seen = cue["output"].as_f64().unwrap() - cue["input"].as_f64().unwrap();
        assert!(seen.abs() < 0.03, "{cue}");
        assert!(cue["asked"].is_null(), "{cue}");
    }

    let demo = dir.path().join("out/demo.mp4");
    let o = moodshift(&["demo", "-o", demo.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The demo makes the bundled talking clip (carphone, 176×144, 120 frames) happy.
    assert_eq!(common::ffprobe_frame_count(&demo), 120);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("120 frames (120 with the new expression)"),
        "{out}"
    );
    let project = moodshift::project::Project::load(&demo.with_extension("ron")).unwrap();
    assert_eq!(project.performance.as_ref().unwrap().frames.len(), 120);
    assert_eq!(project.segments.len(), 1);
    assert!(
        project.transformed.is_some(),
        "the transformation is cached"
    );
    for curves in ["livelink.csv", "happy.livelink.csv"] {
        let text = std::fs::read_to_string(demo.with_extension(curves)).unwrap();
        assert_eq!(text.lines().count(), 121, "{curves}");
    }
    let sheet = image::open(demo.with_extension("sheet.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (4 * 352, 2 * 288));
    let render = image::open(demo.with_extension("render.png")).unwrap();
    assert_eq!((render.width(), render.height()), (4 * 176, 144));
    // The export reads its output back: the smile it asked for is seen, and the project keeps
    // the read-back of the curves it exported.
    assert!(out.contains("the edit shows"), "{out}");
    let project = moodshift::project::Project::load(&demo.with_extension("ron")).unwrap();
    let record = project.readback.as_ref().expect("the read-back is kept");
    assert_eq!(
        record.curves,
        project.transformed.as_ref().unwrap().fingerprint
    );
    assert_eq!(record.spans.len(), 1);
    assert_eq!(record.spans[0].seen(), Some(true));

    // `moodshift check` on the same pair, as JSON: the network sees the carphone clip's smile
    // rise by at least half of what the edit asked for (measured +0.48 of +0.49), and its
    // input read as it was tracked.
    let o = moodshift(&[
        "check",
        demo.to_str().unwrap(),
        "--against",
        carphone.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let checks: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let segment = &checks[0];
    assert_eq!(segment["label"], "segment 1: happy");
    assert_eq!(segment["frames_read"], 120);
    let smile = segment["cues"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["cue"] == "mouthSmile")
        .unwrap();
    let (input, output, asked) = (
        smile["input"].as_f64().unwrap(),
        smile["output"].as_f64().unwrap(),
        smile["asked"].as_f64().unwrap(),
    );
    assert!(input < 0.1, "carphone does not smile: {input}");
    assert!(asked > 0.3, "the happy edit asks for a smile: {asked}");
    assert!(
        output - input >= 0.5 * asked,
        "{input} → {output}, asked {asked}"
    );
}

#[test]
/// Ctrl-C, `kill` (SIGTERM) and a closing terminal (SIGHUP) stop an export the same way: exit
/// 130, the partial file removed, nothing under the final name (issue 20).
fn ctrl_c_term_and_hup_stop_cleanly_without_a_half_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.mp4");
    common::ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=640x480:rate=30 -f lavfi -i sine -t 30 -c:v libx264 \
         -preset ultrafast -c:a aac {}",
        input.display()
    ));
    let out = dir.path().join("out.mp4");
    for signal in ["-INT", "-TERM", "-HUP"] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_moodshift"))
            .args([
                "transcode",
                input.to_str().unwrap(),
                out.to_str().unwrap(),
                "--preset",
                "slow",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let partial = |d: &std::path::Path| {
            std::fs::read_dir(d)
                .unwrap()
                .filter_map(|e| e.ok())
                .any(|e| {
                    e.file_name()
                        .to_string_lossy()
                        .contains("moodshift-partial")
                })
        };
        let start = std::time::Instant::now();
        while !partial(dir.path()) {
            assert!(start.elapsed().as_secs() < 60, "the export never started");
            assert!(
                child.try_wait().unwrap().is_none(),
                "finished before it could be interrupted"
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
        let killed = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(stderr(&o).contains("cancelled"), "{signal}: {}", stderr(&o));
        assert!(!out.exists(), "{signal}: no file under the final name");
        assert!(
            !partial(dir.path()),
            "{signal}: the partial file is removed"
        );
    }
}

#[test]
fn landmarks_overlay_keeps_frames_and_audio() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("overlay.mp4");
    let demo = moodshift::samples::demo_clip();
    let o = moodshift(&[
        "landmarks",
        demo.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--preset",
        "veryfast",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("face found in 120 of 120 frames"), "{text}");
    assert_eq!(common::ffprobe_frame_count(&out), 120);
    let (audio, _) = common::ffprobe_packets(&out, "a", 0);
    let (original, _) = common::ffprobe_packets(&demo, "a", 0);
    assert_eq!(audio, original);
    // The overlay changed the face region and left the corners alone.
    let mut a = moodshift::media::FrameReader::open(&demo).unwrap();
    let mut b = moodshift::media::FrameReader::open(&out).unwrap();
    let (fa, fb) = (a.frame(60).unwrap(), b.frame(60).unwrap());
    let diff = |x: u32, y: u32| {
        let (p, q) = (fa.image.get_pixel(x, y), fb.image.get_pixel(x, y));
        (0..3)
            .map(|c| (i32::from(p[c]) - i32::from(q[c])).abs())
            .max()
            .unwrap()
    };
    assert!(diff(5, 470) <= 6, "corner unchanged up to coding noise");
    let face_changed = (150..330)
        .step_by(4)
        .flat_map(|x| (60..260).step_by(4).map(move |y| (x, y)));
    assert!(
        face_changed.filter(|&(x, y)| diff(x, y) > 40).count() > 50,
        "mesh drawn on the face"
    );
}

#[test]
fn new_track_and_curves_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("carphone.mp4");
    std::fs::copy(moodshift::samples::carphone(), &video).unwrap();
    let v = video.to_str().unwrap();
    let project = dir.path().join("carphone.ron");
    let p = project.to_str().unwrap();
    // Curves of a project that does not exist yet, and tracking of a missing file: clear errors.
    let o = moodshift(&["track", p]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).starts_with("error: "), "{}", stderr(&o));
    let o = moodshift(&["new", v]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        project.exists(),
        "default project name is the video's with .ron"
    );
    // An existing project is only replaced with --overwrite; the video is never a target.
    let o = moodshift(&["new", v, "-o", p]);
    assert_eq!(o.status.code(), Some(1));
    let o = moodshift(&["new", v, "-o", v, "--overwrite"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        std::fs::read(&video).unwrap(),
        std::fs::read(moodshift::samples::carphone()).unwrap()
    );
    let csv = dir.path().join("c.csv");
    let o = moodshift(&["curves", p, "-o", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("moodshift track"), "{}", stderr(&o));
    let o = moodshift(&["track", p]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("face in 120 of 120 frames"), "{out}");
    assert!(out.contains("% of the interocular distance"), "{out}");
    for format in ["livelink", "csv", "json"] {
        let o = moodshift(&[
            "curves",
            p,
            "-o",
            csv.to_str().unwrap(),
            "--format",
            format,
            "--overwrite",
        ]);
        assert!(o.status.success(), "{format}: {}", stderr(&o));
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&csv).unwrap()).unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 120);
    // A second project of the same person borrows the first one's identity.
    let second = dir.path().join("second.ron");
    let q = second.to_str().unwrap();
    let o = moodshift(&["new", v, "-o", q]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = moodshift(&["track", q, "--identity-from", q]);
    assert_eq!(o.status.code(), Some(1), "an untracked lender is refused");
    assert!(stderr(&o).contains("not tracked"), "{}", stderr(&o));
    let o = moodshift(&["track", q, "--identity-from", p]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read_to_string(&second)
            .unwrap()
            .contains("identity_from")
    );
    // A malformed project names the problem.
    std::fs::write(&project, "(schema: 1, source: oops)").unwrap();
    let o = moodshift(&["track", p]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("not a valid moodshift project"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn train_detect_and_map_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("happy.model");
    let o = moodshift(&[
        "train",
        "--prototypes",
        "--from",
        "neutral",
        "--to",
        "happy",
        "--samples",
        "64",
        "--epochs",
        "2",
        "--min-steps",
        "20",
        "-o",
        model.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("mean change G makes"), "{text}");
    let m = moodshift::mapping::ExpressionModel::load(&model).unwrap();
    assert_eq!((m.from.name(), m.to.name()), ("neutral", "happy"));
    assert_eq!(m.data.from_samples, 64);

    let project = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron");
    let o = moodshift(&["detect", project.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("most likely: "));

    // Mapping the tracked curves to happy raises the smile in every tracked frame's average.
    let curves = dir.path().join("tracked.csv");
    let mapped = dir.path().join("happy.csv");
    let o = moodshift(&[
        "curves",
        project.to_str().unwrap(),
        "-o",
        curves.to_str().unwrap(),
        "--format",
        "csv",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = moodshift(&[
        "map",
        project.to_str().unwrap(),
        "--from",
        "neutral",
        "--to",
        "happy",
        "-o",
        mapped.to_str().unwrap(),
        "--format",
        "csv",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let column_mean = |path: &std::path::Path, name: &str| {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let k = header.iter().position(|h| *h == name).unwrap();
        let values: Vec<f64> = lines
            .filter_map(|l| l.split(',').nth(k)?.parse().ok())
            .collect();
        assert_eq!(values.len(), 120);
        values.iter().sum::<f64>() / values.len() as f64
    };
    for side in ["Left", "Right"] {
        let name = format!("mouthSmile{side}");
        let rise = column_mean(&mapped, &name) - column_mean(&curves, &name);
        assert!(rise > 0.2, "{name}: {rise}");
    }

    // Mistakes are reported in one line and write nothing.
    let junk = dir.path().join("junk.model");
    std::fs::write(&junk, b"moodshift-expression-model 1\n{}\n").unwrap();
    let carphone = moodshift::samples::carphone();
    let bad_out = dir.path().join("never.model");
    for (args, says) in [
        (
            vec![
                "train",
                "--prototypes",
                "--from",
                "sad",
                "--to",
                "sad",
                "-o",
                bad_out.to_str().unwrap(),
            ],
            "both sad",
        ),
        (
            vec![
                "train",
                "--from",
                "neutral",
                "--to",
                "happy",
                carphone.to_str().unwrap(),
                "-o",
                bad_out.to_str().unwrap(),
            ],
            "convention",
        ),
        (
            vec![
                "map",
                project.to_str().unwrap(),
                "--to",
                "sad",
                "--model",
                junk.to_str().unwrap(),
                "-o",
                bad_out.to_str().unwrap(),
            ],
            "not a usable",
        ),
        (
            vec![
                "map",
                project.to_str().unwrap(),
                "--from",
                "contempt",
                "--to",
                "sad",
                "-o",
                bad_out.to_str().unwrap(),
            ],
            "no model maps contempt",
        ),
    ] {
        let o = moodshift(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = stderr(&o);
        assert!(
            err.starts_with("error: ") && err.contains(says),
            "{args:?}: {err}"
        );
    }
    assert!(!bad_out.exists());
}

#[test]
fn segments_and_transformed_curves_from_the_command_line() {
    // The bundled tracked project, beside a copy of its video.
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("projects/carphone.ron")).unwrap();
    std::fs::create_dir(dir.path().join("projects")).unwrap();
    std::fs::create_dir(dir.path().join("samples")).unwrap();
    std::fs::copy(
        moodshift::samples::carphone(),
        dir.path().join("samples/carphone_pristine.mp4"),
    )
    .unwrap();
    let project = dir.path().join("projects/carphone.ron");
    std::fs::write(&project, &text).unwrap();
    let p = project.to_str().unwrap();
    let o = moodshift(&[
        "segment",
        "add",
        p,
        "--start",
        "0.5s",
        "--end",
        "3s",
        "--to",
        "happy",
        "--ease-in",
        "0.3s",
        "--ease-out",
        "8",
        "--intensity",
        "0.9",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("frames 15–90"));
    // Overlaps are refused and the file is left as it was.
    let before = std::fs::read(&project).unwrap();
    let o = moodshift(&[
        "segment", "add", p, "--start", "80", "--end", "100", "--to", "sad",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("overlaps"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&project).unwrap(), before);
    let o = moodshift(&[
        "segment",
        "add",
        p,
        "--start",
        "00:00:03:00",
        "--end",
        "120",
        "--to",
        "sad",
        "--from",
        "neutral",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = moodshift(&["segment", "set", p, "2", "--intensity", "0.5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = moodshift(&["segment", "list", p]);
    let listed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        listed.contains("happy at 0.90, ease 9 / 8 frames"),
        "{listed}"
    );
    assert!(listed.contains("sad at 0.50"), "{listed}");
    let o = moodshift(&["segment", "remove", p, "3"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no segment 3"), "{}", stderr(&o));
    // The transformed curves: computed once, cached, the tracked ones outside the segments.
    let csv = dir.path().join("t.csv");
    let c = csv.to_str().unwrap();
    let o = moodshift(&["curves", p, "--transformed", "--format", "csv", "-o", c]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("transformed 2 segment(s)"));
    let o = moodshift(&[
        "curves",
        p,
        "--transformed",
        "--format",
        "csv",
        "-o",
        c,
        "--overwrite",
    ]);
    assert!(
        !String::from_utf8_lossy(&o.stdout).contains("transformed 2"),
        "the cache is reused"
    );
    let plain = dir.path().join("plain.csv");
    let o = moodshift(&[
        "curves",
        p,
        "--format",
        "csv",
        "-o",
        plain.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let rows = |f: &std::path::Path| -> Vec<String> {
        std::fs::read_to_string(f)
            .unwrap()
            .lines()
            .map(String::from)
            .collect()
    };
    let (t, u) = (rows(&csv), rows(&plain));
    assert_eq!(t.len(), 121);
    assert_eq!(
        t[1..16],
        u[1..16],
        "frames before the first segment are the tracked ones"
    );
    assert_ne!(t[50], u[50], "frames inside a segment change");
    // Editing the timeline drops the cache.
    let o = moodshift(&["segment", "remove", p, "2"]);
    assert!(o.status.success());
    assert!(
        !std::fs::read_to_string(&project)
            .unwrap()
            .contains("transformed:")
    );
}

#[test]
fn transform_preview_and_export_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sad.mp4");
    let carphone = moodshift::samples::carphone();
    let c = carphone.to_str().unwrap();
    let o = moodshift(&[
        "transform",
        c,
        "--to",
        "sad",
        "--from",
        "neutral",
        "--segment",
        "10..60",
        "--ease",
        "5",
        "-o",
        out.to_str().unwrap(),
        "--preset",
        "veryfast",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        text.contains("120 frames (50 with the new expression)"),
        "{text}"
    );
    assert_eq!(common::ffprobe_frame_count(&out), 120);
    // The project is kept beside the output; running again without --overwrite is refused.
    let project = out.with_extension("ron");
    let p = project.to_str().unwrap();
    let o = moodshift(&["transform", c, "--to", "sad", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    // Preview: source | result | mesh, three frames wide.
    let png = dir.path().join("p.png");
    let o = moodshift(&["preview", p, "--frame", "30", "-o", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), (3 * 176, 144));
    let o = moodshift(&[
        "preview",
        p,
        "--frame",
        "500",
        "-o",
        png.to_str().unwrap(),
        "--overwrite",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("out of range"), "{}", stderr(&o));
    // Export of a project without segments says what to do.
    let o = moodshift(&["segment", "remove", p, "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let again = dir.path().join("again.mp4");
    let o = moodshift(&["export", p, "-o", again.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("segment add"), "{}", stderr(&o));
    assert!(!again.exists());
    // A video without a face: a clear message, no output.
    let noface = dir.path().join("noface.mp4");
    common::make_av_clip(&noface, 1);
    let none = dir.path().join("none.mp4");
    let o = moodshift(&[
        "transform",
        noface.to_str().unwrap(),
        "--to",
        "happy",
        "-o",
        none.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("no face was found"), "{}", stderr(&o));
    assert!(!none.exists());
}

#[test]
fn the_export_bench_measures_the_sizes_asked_for() {
    let o = moodshift(&[
        "bench", "--only", "export", "--sizes", "320x240", "--repeat", "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| {
            w.first()
                .is_some_and(|c| c.contains('x') && c.ends_with(char::is_numeric))
        })
        .collect();
    assert_eq!(rows.len(), 1, "one row, the size asked for: {text}");
    let row = &rows[0];
    assert_eq!(row[0], "320x240", "{text}");
    // Frames, then track, transform and composite ms per frame, export fps and ffmpeg's, each
    // measured (positive) on the demo clip's 120 frames.
    assert_eq!(row[1], "120", "{text}");
    for (k, name) in [(5, "export fps"), (6, "ffmpeg fps")] {
        let v: f64 = row[k].parse().unwrap_or_else(|_| panic!("{name}: {text}"));
        assert!(v > 0.0, "{name} {v}: {text}");
    }
}
