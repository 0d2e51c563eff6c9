//! Criterion benchmarks of the fitting stage on the bundled 640×480 sample: one frame fitted
//! warm (from the previous frame, the steady state of a clip) and cold, and the whole clip fit
//! (focal search, identity, every frame).

use criterion::{Criterion, criterion_group, criterion_main};
use moodshift::face::Template;
use moodshift::face::rig::Rig;
use moodshift::fit::{Camera, FitModel, FitSettings, fit_clip};
use moodshift::track::{TrackerSettings, track_video};

fn fitting(c: &mut Criterion) {
    let never = std::sync::atomic::AtomicBool::new(false);
    let clip = moodshift::samples::demo_clip();
    let track = track_video(&clip, TrackerSettings::default(), &|_, _| {}, &never).expect("track");
    let (w, h) = (track.info.video.width, track.info.video.height);
    let frames: Vec<Option<&[[f32; 3]]>> = moodshift::track::point_sets(&track.frames);
    let template = Template::bundled();
    let fit = fit_clip(&template, &frames, w, h, FitSettings::default()).expect("fit");
    let model = FitModel::new(
        &Rig::for_subject(&template, &fit.neutral),
        FitSettings::default(),
    );
    let camera: Camera = fit.camera;
    let (a, b) = (frames[10].expect("face"), frames[11].expect("face"));
    let previous = model.fit(&camera, a, None, None);
    let mut group = c.benchmark_group("fit");
    group.bench_function("frame_warm", |bench| {
        bench.iter(|| model.fit(&camera, b, Some(&previous), Some(&previous.weights)))
    });
    group.bench_function("frame_cold", |bench| {
        bench.iter(|| model.fit(&camera, b, None, None))
    });
    group.sample_size(10);
    group.bench_function("clip_120_frames", |bench| {
        bench.iter(|| fit_clip(&template, &frames, w, h, FitSettings::default()))
    });
    group.finish();
}

criterion_group!(benches, fitting);
criterion_main!(benches);
