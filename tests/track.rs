//! The tracking stage against MediaPipe itself (fixtures from
//! tests/fixtures/make_mediapipe_reference.py) and on real clips.

mod common;

use std::path::Path;

use moodshift::track::{
    self, FaceTracker, MeshModel, Roi, TrackerSettings, roi_from_detection, roi_from_landmarks,
};

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/mediapipe_reference.json"),
    )
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &serde_json::Value) -> f32 {
    v.as_f64().unwrap() as f32
}

fn load(name: &str) -> image::RgbImage {
    let path = match name {
        "astronaut" => moodshift::samples::astronaut(),
        _ => Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/{name}.png")),
    };
    image::open(path).unwrap().to_rgb8()
}

fn check_roi(ours: &Roi, rect: &serde_json::Value, w: f32, h: f32, tol_px: f32, what: &str) {
    let want = [
        f(&rect["x_center"]) * w,
        f(&rect["y_center"]) * h,
        f(&rect["width"]) * w,
        f(&rect["height"]) * h,
    ];
    let got = [ours.cx, ours.cy, ours.width, ours.height];
    for (g, e) in got.iter().zip(&want) {
        assert!((g - e).abs() <= tol_px, "{what}: {got:?} vs {want:?}");
    }
    let dr = (ours.rotation - f(&rect["rotation"])).abs();
    assert!(
        dr <= 1e-3,
        "{what}: rotation {} vs {}",
        ours.rotation,
        f(&rect["rotation"])
    );
}

#[test]
fn assets_match_their_recorded_hashes() {
    let sums = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/SHA256SUMS"),
    )
    .unwrap();
    for asset in &track::ASSETS {
        let hash = track::asset_sha256(asset.bytes);
        assert_eq!(hash, asset.sha256, "{}", asset.name);
        let line = format!("{hash}  {}", asset.name);
        assert!(sums.lines().any(|l| l == line), "SHA256SUMS lists {line}");
    }
}

#[test]
fn matches_mediapipe_on_the_astronaut_and_a_rotated_crop() {
    let reference = reference();
    for image_name in ["astronaut", "astronaut_rot28"] {
        let img = load(image_name);
        let (w, h) = (img.width() as f32, img.height() as f32);
        for (model, key) in [
            (MeshModel::Mesh468, "mesh468"),
            (MeshModel::Mesh478, "mesh478"),
        ] {
            let what = format!("{image_name} {key}");
            let r = &reference[image_name][key];
            let tracker = FaceTracker::new(TrackerSettings {
                model,
                ..Default::default()
            })
            .unwrap();
            let dets = tracker.detect(&img).unwrap();
            assert_eq!(dets.len(), 1, "{what}: one face");
            let d = &dets[0];
            let rd = &r["detection"];
            assert!(
                (d.score - f(&rd["score"])).abs() < 1e-3,
                "{what}: score {}",
                d.score
            );
            let want = [
                f(&rd["xmin"]) * w,
                f(&rd["ymin"]) * h,
                f(&rd["width"]) * w,
                f(&rd["height"]) * h,
            ];
            let got = [d.xmin, d.ymin, d.width, d.height];
            for (g, e) in got.iter().zip(&want) {
                assert!((g - e).abs() <= 0.5, "{what}: box {got:?} vs {want:?}");
            }
            for (k, kp) in d.keypoints.iter().enumerate() {
                let e = &rd["keypoints"][k];
                let (ex, ey) = (f(&e[0]) * w, f(&e[1]) * h);
                assert!(
                    (kp.0 - ex).abs() <= 0.5 && (kp.1 - ey).abs() <= 0.5,
                    "{what}: keypoint {k}"
                );
            }
            let roi = roi_from_detection(d);
            check_roi(
                &roi,
                &r["roi_from_detection"],
                w,
                h,
                0.5,
                &format!("{what} roi from detection"),
            );

            let face = tracker.landmarks_in(&img, &roi).unwrap();
            assert!(face.presence > 0.9, "{what}: presence {}", face.presence);
            let pts = r["landmarks"].as_array().unwrap();
            assert_eq!(face.points.len(), pts.len(), "{what}: point count");
            assert_eq!(face.points.len(), model.points());
            let (mut max_xy, mut max_z, mut sum) = (0f32, 0f32, 0f32);
            for (p, e) in face.points.iter().zip(pts) {
                let (ex, ey, ez) = (f(&e[0]) * w, f(&e[1]) * h, f(&e[2]) * w);
                let dxy = (p[0] - ex).abs().max((p[1] - ey).abs());
                max_xy = max_xy.max(dxy);
                max_z = max_z.max((p[2] - ez).abs());
                sum += dxy;
            }
            eprintln!(
                "{what}: landmarks max {max_xy:.4} px (mean {:.4}), z max {max_z:.4} px",
                sum / pts.len() as f32
            );
            assert!(max_xy <= 0.1, "{what}: landmark error {max_xy} px");
            assert!(max_z <= 0.1, "{what}: depth error {max_z} px");
            check_roi(
                &roi_from_landmarks(&face.points),
                &r["roi_from_landmarks"],
                w,
                h,
                0.1,
                &format!("{what} roi from landmarks"),
            );
        }
    }
}

fn track(path: &Path, model: MeshModel) -> track::VideoTrack {
    let never = std::sync::atomic::AtomicBool::new(false);
    let settings = TrackerSettings {
        model,
        ..Default::default()
    };
    track::track_video(path, settings, &|_, _| {}, &never).unwrap()
}

fn assert_found_on_nearly_all(path: &Path, model: MeshModel) {
    let t = track(path, model);
    let n = t.frames.len();
    assert_eq!(n, t.info.frame_count());
    let found = t.found();
    eprintln!(
        "{}: face on {found}/{n} frames, {} detector starts",
        path.display(),
        t.detections()
    );
    assert!(
        found as f64 >= 0.99 * n as f64,
        "{}: face on {found}/{n}",
        path.display()
    );
    for face in t.frames.iter().flatten() {
        assert_eq!(face.points.len(), model.points());
        assert!(face.presence >= 0.5);
    }
}

#[test]
fn face_found_on_the_sample_clips() {
    assert_found_on_nearly_all(&moodshift::samples::demo_clip(), MeshModel::Mesh478);
    assert_found_on_nearly_all(&moodshift::samples::carphone(), MeshModel::Mesh478);
    assert_found_on_nearly_all(&moodshift::samples::carphone(), MeshModel::Mesh468);
}

#[test]
fn face_found_on_shared_media_clips_when_present() {
    let clips = [
        "talking/liveportrait_d12.mp4",
        "talking/liveportrait_d20.mp4",
        "expressive/liveportrait_d0_smile.mp4",
        "mead/W009_front_neutral_level1_001.mp4",
        "mead/W009_front_happy_level3_001.mp4",
        "mead/W009_front_surprised_level3_001.mp4",
    ];
    let present: Vec<_> = clips
        .iter()
        .filter_map(|c| common::shared_media(c))
        .collect();
    if present.is_empty() {
        eprintln!("skipped: ../shared/media is absent");
        return;
    }
    for clip in present {
        assert_found_on_nearly_all(&clip, MeshModel::Mesh478);
    }
}

#[test]
fn a_face_that_leaves_is_absent_and_reacquired() {
    // The demo clip on a black canvas, moved fully out of the picture from 1.3 s to 2.6 s.
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("leaves.mp4");
    common::ffmpeg(&format!(
        "-f lavfi -i color=black:size=480x480:rate=30 -i {} -filter_complex \
         [0][1]overlay=x=if(between(t\\,1.3\\,2.6)\\,-700\\,0):shortest=1 -c:v libx264 \
         -preset veryfast -an {}",
        moodshift::samples::demo_clip().display(),
        clip.display()
    ));
    let t = track(&clip, MeshModel::Mesh478);
    let info = &t.info;
    let gone = |i: usize| {
        let time = info.frame_time(i).unwrap();
        (1.3..=2.6).contains(&time)
    };
    let mut reacquired = false;
    for (i, face) in t.frames.iter().enumerate() {
        if gone(i) {
            assert!(face.is_none(), "frame {i}: the face is out of the picture");
        } else {
            let face = face
                .as_ref()
                .unwrap_or_else(|| panic!("frame {i}: face missing"));
            if i > 0 && gone(i - 1) {
                assert!(face.detected, "frame {i}: re-acquired by the detector");
                reacquired = true;
            }
        }
    }
    assert!(reacquired);
    assert_eq!(t.detections(), 2, "one start, one re-acquisition");
}

#[test]
fn several_faces_follow_the_chosen_one() {
    // The astronaut's head twice: full size on the left, 0.8× on the right.
    let photo = load("astronaut");
    let head = image::imageops::crop_imm(&photo, 110, 0, 250, 260).to_image();
    let small = image::imageops::resize(&head, 200, 208, image::imageops::FilterType::Triangle);
    let mut canvas = image::RgbImage::new(512, 512);
    image::imageops::overlay(&mut canvas, &head, 0, 40);
    image::imageops::overlay(&mut canvas, &small, 290, 150);
    let probe = FaceTracker::new(TrackerSettings::default()).unwrap();
    let dets = probe.detect(&canvas).unwrap();
    assert_eq!(dets.len(), 2, "{dets:?}");
    for (index, left_side) in [(0usize, true), (1, false)] {
        let mut tracker = FaceTracker::new(TrackerSettings {
            face_index: index,
            ..Default::default()
        })
        .unwrap();
        for frame in 0..3 {
            let face = tracker.track(&canvas).unwrap().expect("a face");
            assert_eq!(face.detected, frame == 0, "detector only at the start");
            assert_eq!(
                face.roi.cx < 256.0,
                left_side,
                "face {index} stays the chosen one"
            );
        }
    }
}

#[test]
fn phone_videos_are_tracked_upright() {
    // Coded sideways (turned 90° counter-clockwise) with a display matrix that turns it back.
    let dir = tempfile::tempdir().unwrap();
    let sideways = dir.path().join("sideways.mp4");
    let demo = moodshift::samples::demo_clip();
    common::ffmpeg(&format!(
        "-i {} -vf transpose=cclock -c:v libx264 -crf 12 -preset veryfast -an {}",
        demo.display(),
        sideways.display()
    ));
    common::set_mp4_rotation(&sideways, 90);
    assert_eq!(
        moodshift::media::probe(&sideways).unwrap().video.rotation,
        -90.0
    );
    let upright = track(&demo, MeshModel::Mesh478);
    let turned = track(&sideways, MeshModel::Mesh478);
    assert_eq!(turned.found(), turned.frames.len(), "found on every frame");
    let h = turned.info.video.height as f32;
    let mut worst_mean = 0f32;
    for (a, b) in upright.frames.iter().zip(&turned.frames) {
        let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
        // Coded sideways pixels back to the upright view: (x, y) → (H − y, x).
        let mean = a
            .points
            .iter()
            .zip(&b.points)
            .map(|(p, q)| ((h - q[1] - p[0]).powi(2) + (q[0] - p[1]).powi(2)).sqrt())
            .sum::<f32>()
            / a.points.len() as f32;
        worst_mean = worst_mean.max(mean);
    }
    eprintln!("sideways vs upright: worst per-frame mean landmark distance {worst_mean:.3} px");
    assert!(
        worst_mean < 1.0,
        "landmarks in coded pixels: {worst_mean} px"
    );
}
