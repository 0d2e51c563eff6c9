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
