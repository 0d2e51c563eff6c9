//! Developer tool: mean face PSNR of re-rendering every tracked frame of projects, with the
//! static albedo and with the dynamic texture, for several estimation settings.
//! Usage: cargo run --release --example render_report -- PROJECT.ron...

use moodshift::appearance::clip::{AppearanceSettings, ProjectRenderer};

fn main() -> anyhow::Result<()> {
    for path in std::env::args().skip(1) {
        for (frames, stride) in [(10, 3), (20, 3)] {
            let settings = AppearanceSettings {
                frames,
                frame_stride: stride,
                ..AppearanceSettings::default()
            };
            let mut r = ProjectRenderer::open(path.as_ref(), &settings)?;
            let (mut a, mut d, mut worst, mut n) = (0.0, 0.0, f64::MAX, 0.0);
            for i in 0..r.frame_count() {
                if !r.is_tracked(i) {
                    continue;
                }
                let f = r.render(i)?;
                a += f.psnr_albedo;
                d += f.psnr_dynamic;
                worst = worst.min(f.psnr_albedo);
                n += 1.0;
            }
            println!(
                "{path}: {frames} frames every {stride}: albedo {:.2} dB (worst {worst:.2}), dynamic {:.2} dB, estimate {:.0} ms",
                a / n,
                d / n,
                r.estimate_ms
            );
        }
    }
    Ok(())
}
