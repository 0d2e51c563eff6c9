//! Criterion benchmarks of the transformation stage on the bundled tracked sample
//! (`projects/carphone.ron`, 120 frames): one frame's lip-correction QP (Eq. 6, 52 weights, four
//! key vertices, clarabel; the paper's and the articulation term's with its dear and held
//! shapes), and a whole 120-frame neutral → happy segment (mapping, window,
//! QP for every frame, on the machine's threads) — divide by 120 for ms per frame.

use criterion::{Criterion, criterion_group, criterion_main};
use moodshift::face::rig::Rig;
use moodshift::face::topology::Template;
use moodshift::mapping::ModelSet;
use moodshift::project::{Project, Segment};
use moodshift::transform::{self, LipQp, key_rows};

fn transform_stage(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron");
    let mut project = Project::load(&path).expect("the bundled project");
    let perf = project.performance.clone().expect("tracked");
    let rig = Rig::for_subject(&Template::bundled(), &perf.identity);
    let rows = key_rows(&rig, &project.transform.key_vertices);
    let qp = LipQp::new(rows.clone(), 1000.0);
    let articulation = transform::lip_problem(
        rows,
        &moodshift::project::TransformSettings {
            lip: moodshift::project::LipTerm::Articulation,
            ..project.transform.clone()
        },
    );
    let models = ModelSet::bundled();
    let route = models
        .route(
            moodshift::mapping::Expression::Neutral,
            moodshift::mapping::Expression::Happy,
        )
        .unwrap();
    let v = &perf.frames[60].weights;
    let a: Vec<f64> = route.map(v).iter().map(|&x| f64::from(x)).collect();
    let s: Vec<f64> = v.iter().map(|&x| f64::from(x)).collect();
    let mut group = c.benchmark_group("transform");
    group.bench_function("lip_qp_frame", |b| b.iter(|| qp.solve(&a, &s).unwrap()));
    group.bench_function("lip_qp_articulation_frame", |b| {
        b.iter(|| articulation.solve(&a, &s).unwrap())
    });
    project
        .segments
        .push(Segment::new(0, project.video.frames, "happy").from_source("neutral"));
    group.sample_size(20);
    group.bench_function("segment_120_frames", |b| {
        b.iter(|| transform::transform(&project, models).unwrap())
    });
    group.finish();
}

criterion_group!(benches, transform_stage);
criterion_main!(benches);
