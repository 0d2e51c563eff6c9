//! A tracked project's appearance: lighting and static albedo from its first frames, and the
//! re-rendering of one frame (`moodshift render`).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, bail};
use image::RgbImage;

use super::EstimateSettings;
use super::frames::{Appearance, composite, dynamic_texture, estimate, face_psnr};
use crate::face::Template;
use crate::face::rig::Rig;
use crate::fit::{FrameFit, Presence};
use crate::media::FrameReader;
use crate::project::Project;
use crate::render::{Passes, render_face};

/// How the appearance is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppearanceSettings {
    /// Tracked frames used, taken from the start of the clip.
    pub frames: usize,
    /// Take every n-th tracked frame among the first ones.
    pub frame_stride: usize,
    /// Pixel subsampling of the lighting fit.
    pub pixel_step: usize,
    /// Albedo texture side, texels.
    pub texture_size: usize,
}

impl Default for AppearanceSettings {
    fn default() -> Self {
        AppearanceSettings {
            frames: 20,
            frame_stride: 3,
            pixel_step: 2,
            texture_size: 512,
        }
    }
}

/// One frame re-rendered with its tracked expression.
pub struct FrameRender {
    /// The video frame.
    pub frame: RgbImage,
    /// The face re-rendered with the static albedo, over the frame.
    pub with_albedo: RgbImage,
    /// The face re-rendered with the frame's dynamic texture, over the frame.
    pub with_dynamic: RgbImage,
    /// The frame's passes.
    pub passes: Passes,
    /// PSNR inside the face mask, static albedo, dB.
    pub psnr_albedo: f64,
    /// PSNR inside the face mask, dynamic texture, dB.
    pub psnr_dynamic: f64,
}

fn passes_for(
    template: &Template,
    rig: &Rig,
    fit: &FrameFit,
    camera: &crate::fit::Camera,
    w: u32,
    h: u32,
) -> Option<Passes> {
    let pose = fit.pose?;
    let shape = rig.shape(&fit.weights);
    Some(render_face(template, &shape, &pose, camera, w, h))
}

/// A tracked project ready to re-render: its rig, its video and its estimated appearance.
pub struct ProjectRenderer {
    template: Template,
    rig: Rig,
    frames: Vec<FrameFit>,
    camera: crate::fit::Camera,
    size: (u32, u32),
    reader: FrameReader,
    /// The clip's appearance.
    pub appearance: Appearance,
    /// Frames the appearance was estimated from.
    pub estimated_from: Vec<usize>,
    /// Time of the appearance estimate (decoding, rendering and solving), ms.
    pub estimate_ms: f64,
}

impl ProjectRenderer {
    /// Loads a tracked project and estimates its lighting and albedo.
    pub fn open(project_path: &Path, settings: &AppearanceSettings) -> anyhow::Result<Self> {
        Self::new(&Project::load(project_path)?, project_path, settings)
    }

    /// [`ProjectRenderer::open`] for a project already in memory (saved or not) at
    /// `project_path`.
    pub fn new(
        project: &Project,
        project_path: &Path,
        settings: &AppearanceSettings,
    ) -> anyhow::Result<Self> {
        let video = project.verify_source(project_path)?;
        let perf = project
            .performance
            .clone()
            .context("the project has no tracking yet; run `moodshift track` first")?;
        let template = Template::bundled();
        let rig = Rig::for_subject(&template, &perf.identity);
        let size = (project.video.width, project.video.height);
        let mut reader = FrameReader::open(&video)?;
        let start = Instant::now();
        let chosen: Vec<usize> = perf
            .frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.presence == Presence::Tracked)
            .map(|(i, _)| i)
            .step_by(settings.frame_stride.max(1))
            .take(settings.frames.max(1))
            .collect();
        let mut used = Vec::new();
        for &i in &chosen {
            let image = reader.frame(i)?.image;
            if let Some(p) = passes_for(
                &template,
                &rig,
                &perf.frames[i],
                &perf.camera,
                size.0,
                size.1,
            ) {
                used.push((image, p));
            }
        }
        let views: Vec<(&RgbImage, &Passes)> = used.iter().map(|(i, p)| (i, p)).collect();
        let appearance = estimate(
            &views,
            settings.texture_size,
            settings.pixel_step,
            &EstimateSettings::default(),
        )
        .context("too few face pixels to estimate the lighting")?;
        Ok(ProjectRenderer {
            template,
            rig,
            frames: perf.frames,
            camera: perf.camera,
            size,
            reader,
            appearance,
            estimated_from: chosen,
            estimate_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Frames of the video.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Whether frame `n` has a tracked face.
    pub fn is_tracked(&self, n: usize) -> bool {
        self.frames
            .get(n)
            .is_some_and(|f| f.presence == Presence::Tracked)
    }

    /// Frame `n` of the video, decoded.
    pub fn decode(&mut self, n: usize) -> anyhow::Result<RgbImage> {
        Ok(self.reader.frame(n)?.image)
    }

    /// Re-renders frame `n` with its tracked expression.
    pub fn render(&mut self, n: usize) -> anyhow::Result<FrameRender> {
        let Some(target) = self.frames.get(n) else {
            bail!(
                "frame {n} is out of range (the video has {} frames)",
                self.frames.len()
            );
        };
        if target.presence != Presence::Tracked {
            bail!("frame {n} has no tracked face to re-render");
        }
        let (w, h) = self.size;
        let passes =
            passes_for(&self.template, &self.rig, target, &self.camera, w, h).context("no pose")?;
        let frame = self.reader.frame(n)?.image;
        let a = &self.appearance;
        let with_albedo = composite(&frame, &passes, &a.lighting, &a.albedo);
        let dynamic = dynamic_texture(&frame, &passes, &a.lighting, &a.albedo);
        let with_dynamic = composite(&frame, &passes, &a.lighting, &dynamic);
        let psnr_albedo = face_psnr(&frame, &with_albedo, &passes).context("empty face mask")?;
        let psnr_dynamic = face_psnr(&frame, &with_dynamic, &passes).context("empty face mask")?;
        Ok(FrameRender {
            frame,
            with_albedo,
            with_dynamic,
            passes,
            psnr_albedo,
            psnr_dynamic,
        })
    }
}

/// Writes frame `n`'s render passes (colour under the clip's lighting and albedo, depth, normal,
/// uv) to the EXR file `output` atomically; `inputs` are never written over.
pub fn write_frame_passes(
    renderer: &mut ProjectRenderer,
    n: usize,
    output: &Path,
    inputs: &[&Path],
    overwrite: bool,
) -> anyhow::Result<std::path::PathBuf> {
    let out = crate::media::OutputFile::create(output, inputs, overwrite)?;
    let r = renderer.render(n)?;
    let a = &renderer.appearance;
    let colour = crate::appearance::frames::shade_passes(&r.passes, &a.lighting, &a.albedo);
    crate::render::exr_passes::write_passes(out.temp_path(), &r.passes, &colour)
        .map_err(anyhow::Error::msg)?;
    Ok(out.commit()?)
}

/// Saves the appearance beside the project (`NAME.albedo.exr` and a PNG preview) and records the
/// lighting in the project file.
pub fn save_appearance(project_path: &Path, renderer: &ProjectRenderer) -> anyhow::Result<()> {
    let mut project = Project::load(project_path)?;
    let exr_path = project_path.with_extension("albedo.exr");
    let png_path = project_path.with_extension("albedo.png");
    let albedo = &renderer.appearance.albedo;
    let n = albedo.size;
    let write = |path: &Path, f: &dyn Fn(&Path) -> anyhow::Result<()>| -> anyhow::Result<()> {
        let out = crate::media::OutputFile::create(path, &[project_path], true)?;
        f(out.temp_path())?;
        out.commit()?;
        Ok(())
    };
    write(&exr_path, &|p| {
        exr::prelude::write_rgb_file(p, n, n, |x, y| {
            let t = albedo.texels[y * n + x];
            (t[0], t[1], t[2])
        })
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", exr_path.display()))
    })?;
    // The preview shows the albedo as a frontal light would: relative albedo times the shading
    // of a normal facing the camera.
    let front = renderer.appearance.lighting.shading([0.0, 0.0, 1.0]);
    let preview = super::texture::TextureMap {
        size: n,
        texels: albedo
            .texels
            .iter()
            .map(|t| std::array::from_fn(|k| t[k] * front[k]))
            .collect(),
    };
    write(&png_path, &|p| {
        preview
            .to_image()
            .save_with_format(p, image::ImageFormat::Png)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", png_path.display()))
    })?;
    project.appearance = Some(crate::project::AppearanceRecord {
        lighting: renderer.appearance.lighting.coefficients,
        albedo: exr_path
            .file_name()
            .map(std::path::PathBuf::from)
            .unwrap_or_default(),
        texture_size: n,
        estimated_from: renderer.estimated_from.clone(),
    });
    project.save(project_path)?;
    Ok(())
}

/// Frame | static-albedo render | dynamic-texture render | difference of the static render × 4.
pub fn side_by_side(r: &FrameRender) -> RgbImage {
    let (w, h) = r.frame.dimensions();
    let mut out = RgbImage::new(4 * w, h);
    image::imageops::overlay(&mut out, &r.frame, 0, 0);
    image::imageops::overlay(&mut out, &r.with_albedo, i64::from(w), 0);
    image::imageops::overlay(&mut out, &r.with_dynamic, i64::from(2 * w), 0);
    let diff = RgbImage::from_fn(w, h, |x, y| {
        let (a, b) = (r.frame.get_pixel(x, y).0, r.with_albedo.get_pixel(x, y).0);
        image::Rgb(std::array::from_fn(|k| {
            ((i32::from(a[k]) - i32::from(b[k])).unsigned_abs() * 4).min(255) as u8
        }))
    });
    image::imageops::overlay(&mut out, &diff, i64::from(3 * w), 0);
    out
}
