//! Criterion benchmarks of the editor's frame preview on the bundled tracked sample
//! (`projects/carphone.ron`, 176×144, one keyframe for its 120 frames): frames inside a
//! neutral → happy segment, each transformed from the timeline and composited, (a) the next frame
//! after the previous one (playback: decode on), (b) frame 100 then a jump back to frame 60
//! (scrubbing: seek to the keyframe and decode forward) — both without the cache of decoded
//! frames — and (c) a frame seen before (from the cache). `moodshift bench --only export`
//! measures first visits at 640×480, 1280×720 and 1920×1080.

use criterion::{Criterion, criterion_group, criterion_main};
use moodshift::export::preview::Preview;
use moodshift::export::video::AppearanceKind;
use moodshift::mapping::ModelSet;
use moodshift::project::{Project, Segment};

fn preview_stage(c: &mut Criterion) {
    let path = moodshift::samples::carphone_project();
    let mut project = Project::load(&path).expect("the bundled project");
    project
        .segments
        .push(Segment::new(0, project.video.frames, "happy").from_source("neutral"));
    let models = ModelSet::bundled();
    let mut preview = Preview::open(&project, &path, AppearanceKind::Warp).expect("preview");
    let mut group = c.benchmark_group("preview");
    preview.set_cache_frames(0);
    let mut n = 0;
    group.bench_function("next_frame", |b| {
        b.iter(|| {
            n = (n + 1) % 120;
            preview.frame(&project, models, n).unwrap()
        })
    });
    group.bench_function("jump_back_40_frames", |b| {
        b.iter(|| {
            preview.frame(&project, models, 100).unwrap();
            preview.frame(&project, models, 60).unwrap()
        })
    });
    preview.set_cache_frames(16);
    preview.frame(&project, models, 60).unwrap();
    group.bench_function("cached_frame", |b| {
        b.iter(|| preview.frame(&project, models, 60).unwrap())
    });
    group.finish();
}

criterion_group!(benches, preview_stage);
criterion_main!(benches);
