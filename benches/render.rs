//! Criterion benchmarks of the renderer: the canonical face (about 45 % of the frame height)
//! rasterised into its passes, and the passes shaded with SH lighting and an albedo texture and
//! composited into a frame in place, at 640×480, 1280×720 and 1920×1080.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use moodshift::appearance::frames::composite_into;
use moodshift::appearance::texture::TextureMap;
use moodshift::face::Template;
use moodshift::fit::{Camera, Pose};
use moodshift::render::{Lighting, render_face};

fn rendering(c: &mut Criterion) {
    let template = Template::bundled();
    let mut group = c.benchmark_group("render");
    let albedo = TextureMap {
        size: 512,
        texels: vec![[0.9, 0.8, 0.7]; 512 * 512],
    };
    let lighting = Lighting::ambient(0.8);
    for (w, h) in [(640u32, 480u32), (1280, 720), (1920, 1080)] {
        // The face is about 20 cm tall: at depth d it spans 20 f / d pixels.
        let focal = f64::from(w);
        let depth = 20.0 * focal / (0.45 * f64::from(h));
        let camera = Camera::centred(focal, w, h);
        let pose = Pose {
            rotation_deg: [15.0, -5.0, 0.0],
            translation_cm: [0.0, 0.0, -depth],
        };
        let size = format!("{w}x{h}");
        group.bench_function(BenchmarkId::new("passes", &size), |b| {
            b.iter(|| render_face(&template, &template.mesh.positions, &pose, &camera, w, h))
        });
        let passes = render_face(&template, &template.mesh.positions, &pose, &camera, w, h);
        // The export pipeline composites into the decoded frame in place.
        let mut frame = image::RgbImage::from_pixel(w, h, image::Rgb([90, 90, 90]));
        group.bench_function(BenchmarkId::new("shade_composite", &size), |b| {
            b.iter(|| composite_into(&mut frame, &passes, &lighting, &albedo))
        });
        group.bench_function(BenchmarkId::new("frame_total", &size), |b| {
            b.iter(|| {
                let p = render_face(&template, &template.mesh.positions, &pose, &camera, w, h);
                composite_into(&mut frame, &p, &lighting, &albedo)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, rendering);
criterion_main!(benches);
