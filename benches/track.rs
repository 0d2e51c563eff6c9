//! Criterion benchmarks of the tracking stage: detector, each mesh network and the whole
//! per-frame tracking step, on the astronaut photo placed in 640×480 and 1280×720 frames.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use moodshift::track::{FaceTracker, MeshModel, TrackerSettings, roi_from_detection};

fn frame(width: u32, height: u32) -> image::RgbImage {
    let photo = image::open(moodshift::samples::astronaut())
        .expect("sample")
        .to_rgb8();
    let scale = height as f32 / 512.0;
    let side = (512.0 * scale) as u32;
    let photo = image::imageops::resize(&photo, side, side, image::imageops::FilterType::Triangle);
    let mut canvas = image::RgbImage::new(width, height);
    image::imageops::overlay(&mut canvas, &photo, i64::from((width - side) / 2), 0);
    canvas
}

fn tracking(c: &mut Criterion) {
    let mut group = c.benchmark_group("track");
    for (w, h) in [(640u32, 480u32), (1280, 720)] {
        let img = frame(w, h);
        let size = format!("{w}x{h}");
        for model in [MeshModel::Mesh468, MeshModel::Mesh478] {
            let mut tracker = FaceTracker::new(TrackerSettings {
                model,
                ..Default::default()
            })
            .expect("models load");
            let det = tracker.detect(&img).expect("detect")[0];
            let roi = roi_from_detection(&det);
            if model == MeshModel::Mesh478 {
                group.bench_function(BenchmarkId::new("detector", &size), |b| {
                    b.iter(|| tracker.detect(&img).expect("detect"))
                });
            }
            let name = format!("mesh{}", model.points());
            group.bench_function(BenchmarkId::new(name.as_str(), &size), |b| {
                b.iter(|| tracker.landmarks_in(&img, &roi).expect("mesh"))
            });
            // The steady state of a video: ROI from the previous frame's landmarks, no detector.
            tracker.track(&img).expect("start").expect("face");
            let step = format!("tracking_step_{}", model.points());
            group.bench_function(BenchmarkId::new(step.as_str(), &size), |b| {
                b.iter(|| tracker.track(&img).expect("track").expect("face"))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, tracking);
criterion_main!(benches);
