//! `render`: one frame re-rendered from the fitted model, with its passes.

use std::path::Path;

use anyhow::Context;

pub(super) fn run_render(
    project: &Path,
    frame: usize,
    output: &Path,
    settings: &moodshift::appearance::clip::AppearanceSettings,
    passes: Option<&Path>,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::appearance::clip::{ProjectRenderer, save_appearance, side_by_side};
    let out = moodshift::media::OutputFile::create(output, &[project], overwrite)?;
    if let Some(p) = passes {
        // Refuse a bad passes path before spending time on the render.
        moodshift::media::OutputFile::create(p, &[project], overwrite)?;
    }
    let mut renderer = ProjectRenderer::open(project, settings)?;
    let r = renderer.render(frame)?;
    side_by_side(&r)
        .save_with_format(out.temp_path(), image::ImageFormat::Png)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    if let Some(exr_out) = passes {
        let path = moodshift::appearance::clip::write_frame_passes(
            &mut renderer,
            frame,
            exr_out,
            &[project],
            overwrite,
        )?;
        println!("{}: colour, depth, normal and uv layers", path.display());
    }
    save_appearance(project, &renderer)?;
    println!(
        "{}: frame {frame}: face PSNR {:.2} dB with the static albedo, {:.2} dB with the dynamic \
         texture ({} face pixels); lighting and albedo from {} frames in {:.0} ms",
        output.display(),
        r.psnr_albedo,
        r.psnr_dynamic,
        r.passes.coverage.iter().filter(|&&c| c >= 1.0).count(),
        renderer.estimated_from.len(),
        renderer.estimate_ms
    );
    Ok(())
}
