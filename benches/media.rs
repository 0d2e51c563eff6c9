//! Criterion benchmarks of the media stage: colour conversion per frame, frame-exact seeking and
//! sequential decoding of the bundled demo clip.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use moodshift::media::FrameReader;
use moodshift::media::color::{self, Chroma, ColorSpec, Matrix, Planes, PlanesMut, Range, Rect};

const SPEC: ColorSpec = ColorSpec {
    matrix: Matrix::Bt709,
    range: Range::Limited,
};

fn conversion(c: &mut Criterion) {
    let mut group = c.benchmark_group("color");
    for (w, h) in [(640usize, 480usize), (1280, 720), (1920, 1080)] {
        let (cw, ch) = Chroma::Yuv420.plane_size(w, h);
        let y: Vec<u8> = (0..w * h).map(|i| (i * 7 % 200 + 20) as u8).collect();
        let u: Vec<u8> = (0..cw * ch).map(|i| (i * 3 % 60 + 100) as u8).collect();
        let v: Vec<u8> = (0..cw * ch).map(|i| (i * 5 % 60 + 100) as u8).collect();
        let mut rgb = vec![0u8; w * h * 3];
        let size = format!("{w}x{h}");
        group.bench_function(BenchmarkId::new("yuv420_to_rgb", &size), |b| {
            b.iter(|| {
                color::yuv_to_rgb(
                    &Planes {
                        data: [&y, &u, &v],
                        stride: [w, cw, cw],
                    },
                    Chroma::Yuv420,
                    SPEC,
                    w,
                    h,
                    &mut rgb,
                )
            })
        });
        let (mut y2, mut u2, mut v2) = (y.clone(), u.clone(), v.clone());
        group.bench_function(BenchmarkId::new("rgb_to_yuv420", &size), |b| {
            b.iter(|| {
                color::rgb_to_yuv(
                    &rgb,
                    w,
                    h,
                    Rect::full(w, h),
                    Chroma::Yuv420,
                    SPEC,
                    &mut PlanesMut {
                        data: [&mut y2, &mut u2, &mut v2],
                        stride: [w, cw, cw],
                    },
                )
            })
        });
    }
    group.finish();
}

fn seeking(c: &mut Criterion) {
    let clip = moodshift::samples::demo_clip();
    let mut reader = FrameReader::open(&clip).expect("demo clip");
    let n = reader.info().frame_count();
    let mut state = 12345u64;
    c.bench_function("seek_random_frame_480x480_gop30", |b| {
        b.iter(|| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            reader.frame((state >> 33) as usize % n).expect("frame")
        })
    });
    c.bench_function("decode_next_frame_480x480", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % n;
            reader.frame(i).expect("frame")
        })
    });
}

criterion_group!(benches, conversion, seeking);
criterion_main!(benches);
