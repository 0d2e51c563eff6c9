//! The fit, the project file and the curve export on real clips.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use moodshift::export::curves::{self, CurveFormat, LIVELINK_ORDER};
use moodshift::face::rig;
use moodshift::fit::Presence;
use moodshift::project::{self, Project, ProjectError, landmarks, track_project};
use moodshift::track::TrackerSettings;

/// A new, untracked project `name.ron` for a copy of the carphone sample in `dir`.
fn carphone_project(dir: &Path, name: &str) -> PathBuf {
    let video = dir.join("carphone.mp4");
    std::fs::copy(moodshift::samples::carphone(), &video).unwrap();
    let path = dir.join(format!("{name}.ron"));
    Project::new(&video, &path, TrackerSettings::default())
        .unwrap()
        .save(&path)
        .unwrap();
    path
}

/// A tracked project of the carphone sample in its own folder (made once per test binary).
fn tracked() -> &'static (tempfile::TempDir, PathBuf) {
    static TRACKED: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    TRACKED.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = carphone_project(dir.path(), "carphone");
        let never = AtomicBool::new(false);
        track_project(&path, &|_, _| {}, &never).unwrap();
        (dir, path)
    })
}

fn copy_project(to: &Path) -> PathBuf {
    let (dir, path) = tracked();
    for name in ["carphone.mp4", "carphone.ron", "carphone.landmarks"] {
        std::fs::copy(dir.path().join(name), to.join(name)).unwrap();
    }
    to.join(path.file_name().unwrap())
}

#[test]
fn tracked_sample_fits_within_one_and_a_half_percent_of_the_interocular_distance() {
    let project = Project::load(&tracked().1).unwrap();
    let perf = project.performance.as_ref().expect("tracked");
    assert_eq!(perf.frames.len(), 120);
    assert!(perf.frames.iter().all(|f| f.presence == Presence::Tracked));
    eprintln!(
        "carphone: mean landmark error {:.3} px, {:.2} % of the interocular distance, focal {:.0} px",
        perf.mean_error_px,
        perf.mean_error_iod * 100.0,
        perf.camera.focal_px
    );
    assert!(perf.mean_error_iod <= 0.015, "{}", perf.mean_error_iod);
    for f in &perf.frames {
        assert_eq!(f.weights.len(), 52);
        assert!(f.weights.iter().all(|w| (0.0..=1.0).contains(w)));
        let pose = f.pose.expect("pose");
        // The head faces the camera within a few tens of degrees and sits in front of it.
        assert!(pose.rotation_deg.iter().all(|a| a.abs() < 45.0), "{pose:?}");
        assert!(pose.translation_cm[2] < -10.0, "{pose:?}");
    }
    // The iris model gives eye angles on every frame.
    assert!(perf.frames.iter().all(|f| f.eyes_deg.is_some()));
    assert_eq!(perf.identity.len(), 468);
}

#[test]
fn project_round_trips_and_keeps_a_backup() {
    let dir = tempfile::tempdir().unwrap();
    let path = copy_project(dir.path());
    let project = Project::load(&path).unwrap();
    let again = dir.path().join("again.ron");
    project.save(&again).unwrap();
    assert_eq!(Project::load(&again).unwrap(), project);
    // Saving over an existing project keeps the previous text as .bak.
    let before = std::fs::read_to_string(&again).unwrap();
    let mut changed = project.clone();
    changed.mapping_models.push("cyclegan-happy".into());
    changed.save(&again).unwrap();
    assert_eq!(
        std::fs::read_to_string(project::backup_path(&again)).unwrap(),
        before
    );
    assert_eq!(Project::load(&again).unwrap(), changed);
    // Human-readable: one line per frame of the performance.
    let text = std::fs::read_to_string(&again).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.contains("(presence:")).count(),
        120
    );
}

#[test]
fn moved_or_changed_video_is_detected() {
    let dir = tempfile::tempdir().unwrap();
    let path = copy_project(dir.path());
    let project = Project::load(&path).unwrap();
    assert!(project.verify_source(&path).is_ok());
    let video = dir.path().join("carphone.mp4");
    // Same size, new content and time stamp.
    let mut bytes = std::fs::read(&video).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&video, &bytes).unwrap();
    let err = project.verify_source(&path).unwrap_err().to_string();
    assert!(err.contains("not the video"), "{err}");
    assert!(err.contains("content differs"), "{err}");
    std::fs::write(&video, &bytes[..last]).unwrap();
    let err = project.verify_source(&path).unwrap_err().to_string();
    assert!(err.contains("bytes"), "{err}");
    std::fs::remove_file(&video).unwrap();
    let err = project.verify_source(&path).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
    // Tracking refuses too, and leaves the project as it was.
    let before = std::fs::read(&path).unwrap();
    let never = AtomicBool::new(false);
    assert!(track_project(&path, &|_, _| {}, &never).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn malformed_and_future_projects_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = copy_project(dir.path());
    let text = std::fs::read_to_string(&path).unwrap();
    // A broken value on line 5.
    let mut lines: Vec<&str> = text.lines().collect();
    assert!(lines[4].contains("path:"), "{}", lines[4]);
    lines[4] = "        path: 12 oops,";
    let broken = dir.path().join("broken.ron");
    std::fs::write(&broken, lines.join("\n")).unwrap();
    let err = Project::load(&broken).unwrap_err();
    assert!(matches!(err, ProjectError::Malformed { .. }), "{err}");
    assert!(err.to_string().contains("5:"), "{err}");
    // Not RON at all, empty, binary, cut off: said in words, not the parser's.
    let half = (0..=text.len() / 2)
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap();
    for (content, says) in [
        (
            b"this is not a project\n".to_vec(),
            "does not start like a moodshift project",
        ),
        (Vec::new(), "the file is empty"),
        (
            vec![0, 0, 0, 0x18, 0x66, 0x74, 0x79, 0x70, 0xff, 0xfe],
            "it is not text",
        ),
        (text.as_bytes()[..half].to_vec(), "the file ends early"),
    ] {
        std::fs::write(&broken, &content).unwrap();
        let err = Project::load(&broken).unwrap_err();
        assert!(matches!(err, ProjectError::Malformed { .. }), "{err}");
        assert!(err.to_string().contains(says), "{err}");
        assert!(!err.to_string().contains("Expected"), "{err}");
    }
    // Saved with a UTF-8 byte-order mark: loads as the same project.
    std::fs::write(&broken, format!("\u{feff}{text}")).unwrap();
    assert_eq!(
        Project::load(&broken).unwrap(),
        Project::load(&path).unwrap()
    );
    // A newer schema, even with fields this build does not know.
    let future = text.replacen("schema: 1,", "schema: 7,\n    wrinkles: [1, 2],", 1);
    std::fs::write(&broken, future).unwrap();
    let err = Project::load(&broken).unwrap_err();
    assert!(
        matches!(err, ProjectError::NewerSchema { found: 7, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("newer moodshift"), "{err}");
}

#[test]
fn curves_export_one_row_per_frame_in_each_format() {
    let project = Project::load(&tracked().1).unwrap();
    let perf = project.performance.as_ref().unwrap();
    let ll = curves::render(&project, CurveFormat::Livelink).unwrap();
    let mut lines = ll.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 2 + 52 + 9);
    assert_eq!(
        &header[..3],
        ["Timecode", "BlendShapeCount", "EyeBlinkLeft"]
    );
    assert_eq!(header[2 + 52], "HeadYaw");
    assert_eq!(header[62], "RightEyeRoll");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 120);
    let jaw = 2 + LIVELINK_ORDER.iter().position(|n| *n == "jawOpen").unwrap();
    let k = rig::index("jawOpen").unwrap();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len());
        assert_eq!(r[1], "61");
        let v: f32 = r[jaw].parse().unwrap();
        assert!((v - perf.frames[i].weights[k]).abs() < 1e-5);
    }
    // 29.97 fps, non-drop-frame counting at the nominal 30: frame 30 starts second 1.
    assert_eq!(rows[0][0], "00:00:00:00.000");
    assert_eq!(rows[29][0], "00:00:00:29.000");
    assert_eq!(rows[30][0], "00:00:01:00.000");
    assert_eq!(curves::timecode(3724.0 / 25.0, 25.0), "00:02:28:24.000");
    assert_eq!(curves::timecode(0.5 / 25.0, 25.0), "00:00:00:00.500");
    assert_eq!(
        curves::timecode(3600.0 * 2.0 + 61.0, 25.0),
        "02:01:01:00.000"
    );
    let csv = curves::render(&project, CurveFormat::Csv).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(&header[..3], ["frame", "time_s", "presence"]);
    assert_eq!(header[3], rig::ARKIT[0]);
    assert_eq!(csv.lines().count(), 121);
    let json: serde_json::Value =
        serde_json::from_str(&curves::render(&project, CurveFormat::Json).unwrap()).unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 120);
    assert_eq!(json["names"].as_array().unwrap().len(), 52);
    assert!((json["frames"][30]["time_s"].as_f64().unwrap() - 1.001).abs() < 1e-9);
}

#[test]
fn interrupted_tracking_resumes_with_the_same_landmarks() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_project(dir.path(), "resume");
    let cancel = AtomicBool::new(false);
    let stop_at_50 = |done: usize, _| {
        if done >= 50 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let err = track_project(&path, &stop_at_50, &cancel).unwrap_err();
    assert!(err.to_string().contains("cancel"), "{err}");
    assert!(Project::load(&path).unwrap().performance.is_none());
    let sidecar = landmarks::sidecar_path(&path);
    let sha = &Project::load(&path).unwrap().source.fingerprint.sha256;
    let partial = landmarks::open(&sidecar, 478, 120, sha)
        .unwrap()
        .frames
        .len();
    assert!((50..120).contains(&partial), "{partial}");
    // A crash in the middle of a record: the torn record is dropped on the next open.
    let len = std::fs::metadata(&sidecar).unwrap().len();
    std::fs::OpenOptions::new()
        .append(true)
        .open(&sidecar)
        .unwrap()
        .set_len(len + 100)
        .unwrap();
    let never = AtomicBool::new(false);
    let report = track_project(&path, &|_, _| {}, &never).unwrap();
    assert_eq!(report.resumed_at, partial);
    let resumed = landmarks::open(&sidecar, 478, 120, sha).unwrap().frames;
    let (full_dir, full_path) = tracked();
    let full_sha = &Project::load(full_path).unwrap().source.fingerprint.sha256;
    let full = landmarks::open(
        &full_dir.path().join("carphone.landmarks"),
        478,
        120,
        full_sha,
    )
    .unwrap()
    .frames;
    assert_eq!(resumed.len(), 120);
    assert_eq!(
        resumed, full,
        "resumed tracking differs from an uninterrupted run"
    );
}

/// Fits the shared clip `rel` (skipped when absent): per-frame weights and the network's scores.
fn fit_shared(rel: &str) -> Option<(Project, Vec<Option<[f32; 52]>>)> {
    let Some(video) = common::shared_media(rel) else {
        eprintln!("skipped: ../shared/media/{rel} is absent");
        return None;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.ron");
    Project::new(&video, &path, TrackerSettings::default())
        .unwrap()
        .save(&path)
        .unwrap();
    let never = AtomicBool::new(false);
    track_project(&path, &|_, _| {}, &never).unwrap();
    let project = Project::load(&path).unwrap();
    let sha = &project.source.fingerprint.sha256;
    let frames = landmarks::open(
        &landmarks::sidecar_path(&path),
        478,
        project.video.frames,
        sha,
    )
    .unwrap()
    .frames;
    let net = moodshift::face::blendshapes::BlendshapeNet::load().unwrap();
    let scores = frames
        .iter()
        .map(|f| {
            f.as_ref().map(|f| {
                moodshift::face::check::reindex(&net.scores_for_landmarks(&f.points).unwrap())
            })
        })
        .collect();
    Some((project, scores))
}

fn mean_weight(p: &Project, name: &str) -> f64 {
    let k = rig::index(name).unwrap();
    let frames = &p.performance.as_ref().unwrap().frames;
    let tracked: Vec<f64> = frames
        .iter()
        .filter(|f| f.weights.len() == 52)
        .map(|f| f64::from(f.weights[k]))
        .collect();
    tracked.iter().sum::<f64>() / tracked.len() as f64
}

#[test]
fn shared_clips_fit_smile_blink_and_agree_with_the_network() {
    let Some((happy, happy_scores)) = fit_shared("mead/W009_front_happy_level3_001.mp4") else {
        return;
    };
    let Some((neutral, _)) = fit_shared("mead/W009_front_neutral_level1_001.mp4") else {
        return;
    };
    for (name, p) in [("happy", &happy), ("neutral", &neutral)] {
        let perf = p.performance.as_ref().unwrap();
        eprintln!(
            "{name}: error {:.2} px = {:.2} % IOD; smile L {:.3} R {:.3}",
            perf.mean_error_px,
            perf.mean_error_iod * 100.0,
            mean_weight(p, "mouthSmileLeft"),
            mean_weight(p, "mouthSmileRight")
        );
        assert!(perf.mean_error_iod <= 0.015);
    }
    for side in ["mouthSmileLeft", "mouthSmileRight"] {
        assert!(
            mean_weight(&happy, side) > mean_weight(&neutral, side) + 0.1,
            "{side}"
        );
    }
    // The contempt clip has a blink (the network reads eyeBlink ≈ 0.85 there).
    let Some((blink, _)) = fit_shared("mead/W009_front_contempt_level3_001.mp4") else {
        return;
    };
    let frames = &blink.performance.as_ref().unwrap().frames;
    for name in ["eyeBlinkLeft", "eyeBlinkRight"] {
        let k = rig::index(name).unwrap();
        let max = frames.iter().map(|f| f.weights[k]).fold(0.0, f32::max);
        let median = {
            let mut v: Vec<f32> = frames.iter().map(|f| f.weights[k]).collect();
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        eprintln!("contempt {name}: max {max:.2}, median {median:.2}");
        assert!(
            max > 0.6 && median < 0.3,
            "{name}: max {max}, median {median}"
        );
    }
    // Correlation with the network for its 10 most active outputs on the happy clip.
    let frames = &happy.performance.as_ref().unwrap().frames;
    let both: Vec<(&[f32], [f32; 52])> = frames
        .iter()
        .zip(&happy_scores)
        .filter_map(|(f, s)| Some((&f.weights[..], (*s)?)))
        .collect();
    let series = |k: usize| -> (Vec<f64>, Vec<f64>) {
        both.iter()
            .map(|(w, s)| (f64::from(w[k]), f64::from(s[k])))
            .unzip()
    };
    let mut active: Vec<(usize, f64)> = (0..52)
        .map(|k| {
            let (_, net) = series(k);
            let m = net.iter().sum::<f64>() / net.len() as f64;
            (k, net.iter().map(|x| (x - m).powi(2)).sum::<f64>())
        })
        .collect();
    active.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut total = 0.0;
    for &(k, _) in &active[..10] {
        let (ours, net) = series(k);
        let r = common::pearson(&ours, &net);
        eprintln!("happy {}: r = {r:.2}", rig::ARKIT[k]);
        total += r;
    }
    eprintln!(
        "happy: mean r over the 10 most active outputs {:.2}",
        total / 10.0
    );
    assert!(total / 10.0 > 0.5);
}

#[test]
fn example_project_loads_and_matches_its_video() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron");
    let project = Project::load(&path).unwrap();
    // On a fresh clone the time stamp differs, so this hashes the sample again.
    let video = project.verify_source(&path).unwrap();
    assert_eq!(
        std::fs::canonicalize(video).unwrap(),
        std::fs::canonicalize(moodshift::samples::carphone()).unwrap()
    );
    let perf = project
        .performance
        .as_ref()
        .expect("the example is tracked");
    assert_eq!(perf.frames.len(), project.video.frames);
    assert!(perf.mean_error_iod <= 0.015);
    let csv = curves::render(&project, CurveFormat::Livelink).unwrap();
    assert_eq!(csv.lines().count(), 121);
}

/// Issue 19's "removing an expression": a smile held in every frame must not stay in the
/// estimated neutral. On carphone's tracked neutral (a real face, which the blendshape network
/// reads at mouthSmile 0.01) with 0.7 of the subject rig's smile added — a neutral that smiles,
/// as the astronaut photo's estimate did (0.64–0.68) — the smile is read, taken out until the
/// network reads none, and the face comes most of the way back to the real one; the real neutral
/// itself is left alone.
#[test]
fn a_smile_absorbed_into_the_estimated_neutral_is_taken_out_and_a_real_neutral_is_kept() {
    use moodshift::face::Template;
    use moodshift::face::blendshapes::BlendshapeNet;
    use moodshift::face::check::scores;
    use moodshift::fit::{NEUTRAL_SMILE, unsmiling_neutral};
    let (_, path) = tracked();
    let neutral = Project::load(path).unwrap().performance.unwrap().identity;
    let template = Template::bundled();
    let generic = rig::Rig::canonical(&template);
    let net = BlendshapeNet::load().unwrap();
    let smiles = [
        rig::index("mouthSmileLeft").unwrap(),
        rig::index("mouthSmileRight").unwrap(),
    ];
    let smile_of = |face: &[[f32; 3]]| {
        let rig = rig::Rig::for_subject(&template, face);
        let s = scores(&net, &rig, &[0.0; 52]).unwrap();
        smiles.map(|k| s[k])
    };
    assert!(smile_of(&neutral).iter().all(|&s| s < NEUTRAL_SMILE));
    assert!(unsmiling_neutral(&template, &generic, &neutral).is_none());
    let subject = rig::Rig::for_subject(&template, &neutral);
    let mut smiling = neutral.clone();
    for &k in &smiles {
        for (p, d) in smiling.iter_mut().zip(&subject.deltas[k]) {
            for a in 0..3 {
                p[a] += 0.7 * d[a];
            }
        }
    }
    let before = smile_of(&smiling);
    assert!(
        before.iter().all(|&s| s > 0.4),
        "smiling neutral reads {before:?}"
    );
    let fixed = unsmiling_neutral(&template, &generic, &smiling).expect("a smile to take out");
    let after = smile_of(&fixed);
    eprintln!("neutral with a smile: mouthSmile {before:?} -> {after:?}");
    assert!(after.iter().all(|&s| s < NEUTRAL_SMILE), "{after:?}");
    let distances = |face: &[[f32; 3]]| -> Vec<f32> {
        face.iter()
            .zip(&neutral)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt())
            .collect()
    };
    let worst = |face: &[[f32; 3]]| distances(face).into_iter().fold(0.0f32, f32::max);
    let mean = |face: &[[f32; 3]]| distances(face).iter().sum::<f32>() / face.len() as f32;
    let width = |face: &[[f32; 3]]| (face[61][0] - face[291][0]).abs();
    eprintln!(
        "distance to the real neutral: largest {:.3} / {:.3} cm, mean {:.3} / {:.3} cm (smiling / after); mouth width {:.3} real, {:.3} smiling, {:.3} after",
        worst(&smiling),
        worst(&fixed),
        mean(&smiling),
        mean(&fixed),
        width(&neutral),
        width(&smiling),
        width(&fixed)
    );
    // Measured: mean distance 0.274 → 0.070 cm, 88 % of the mouth's widening taken back (the
    // network stops reading a smile a little before all of it is gone).
    assert!(mean(&fixed) < 0.35 * mean(&smiling));
    let widening = width(&smiling) - width(&neutral);
    assert!(width(&smiling) - width(&fixed) >= 0.8 * widening);
    assert!(worst(&fixed) < worst(&smiling) / 3.0);
}

#[test]
fn identity_can_be_lent_by_another_project_of_the_same_person() {
    let dir = tempfile::tempdir().unwrap();
    let lender = copy_project(dir.path());
    // A second project of the same video, tracked with the first one's identity.
    let borrower = dir.path().join("borrower.ron");
    Project::new(
        &dir.path().join("carphone.mp4"),
        &borrower,
        TrackerSettings::default(),
    )
    .unwrap()
    .save(&borrower)
    .unwrap();
    let never = AtomicBool::new(false);
    // An untracked lender is refused with a message.
    let untracked = carphone_project(&dir.path().join("."), "untracked");
    let e = project::track_project_with_identity(&borrower, Some(&untracked), &|_, _| {}, &never)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not tracked"), "{e}");
    project::track_project_with_identity(&borrower, Some(&lender), &|_, _| {}, &never).unwrap();
    let (a, b) = (
        Project::load(&lender).unwrap(),
        Project::load(&borrower).unwrap(),
    );
    let (pa, pb) = (a.performance.unwrap(), b.performance.unwrap());
    assert_eq!(pb.identity, pa.identity, "the identity is taken as it is");
    assert_eq!(pb.identity_from.as_deref(), Some(lender.as_path()));
    assert!(pa.identity_from.is_none());
    // Same person, same clip: the weights agree closely with the clip's own fit.
    let mut worst = 0.0f32;
    for (x, y) in pa.frames.iter().zip(&pb.frames) {
        for (u, v) in x.weights.iter().zip(&y.weights) {
            worst = worst.max((u - v).abs());
        }
    }
    assert!(worst < 0.02, "largest weight difference {worst}");
    assert!(pb.mean_error_iod < 0.015, "{}", pb.mean_error_iod);
}

/// Issue 20: a save never destroys the last good state. A read-only project is refused before
/// anything is written; a backup that cannot be written (here its temporary file's place is
/// taken by a folder, as a full disk would fail the copy) keeps the old backup and the project
/// as they were, and the message names the backup.
#[test]
fn a_failed_save_keeps_the_project_and_its_backup() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = copy_project(dir.path());
    let mut p = Project::load(&path).unwrap();
    p.save(&path).unwrap();
    let backup = moodshift::project::backup_path(&path);
    let (text, old_backup) = (
        std::fs::read(&path).unwrap(),
        std::fs::read(&backup).unwrap(),
    );
    p.segments.push(project::Segment::new(0, 10, "happy"));

    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
    let err = p.save(&path).unwrap_err();
    assert!(matches!(err, ProjectError::ReadOnly { .. }), "{err}");
    assert!(err.to_string().contains("read-only"), "{err}");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), text);
    assert_eq!(std::fs::read(&backup).unwrap(), old_backup);

    let mut blocked = backup.as_os_str().to_owned();
    blocked.push(".partial");
    std::fs::create_dir(&blocked).unwrap();
    let err = p.save(&path).unwrap_err();
    assert!(err.to_string().contains(".bak"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), text);
    assert_eq!(std::fs::read(&backup).unwrap(), old_backup);
    std::fs::remove_dir(&blocked).unwrap();

    // Nothing in the way: saved, the backup is the version before, no temporary file left.
    p.save(&path).unwrap();
    assert_eq!(std::fs::read(&backup).unwrap(), text);
    assert_eq!(
        Project::load(&path).unwrap().segments.len(),
        p.segments.len()
    );
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("partial")), "{names:?}");
}
