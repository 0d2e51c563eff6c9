//! `detect`, `map` and `curves`: the tracked weights read, mapped and exported.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use moodshift::export::curves::CurveFormat;
use moodshift::mapping::Expression;
use moodshift::project::Project;

/// The tracked frames `start..=end` of a project (52 weights each).
pub(super) fn tracked_frames(
    project: &Project,
    start: Option<usize>,
    end: Option<usize>,
) -> anyhow::Result<Vec<Vec<f32>>> {
    let perf = project
        .performance
        .as_ref()
        .context("the project is not tracked yet (run `moodshift track` first)")?;
    let last = perf.frames.len().saturating_sub(1);
    let (a, b) = (start.unwrap_or(0), end.unwrap_or(last).min(last));
    if a > b {
        bail!(
            "the range {a}..={b} holds no frames (the clip has {} frames)",
            perf.frames.len()
        );
    }
    let frames: Vec<Vec<f32>> = perf.frames[a..=b]
        .iter()
        .filter(|f| f.presence == moodshift::fit::Presence::Tracked)
        .map(|f| f.weights.clone())
        .collect();
    if frames.is_empty() {
        bail!("no face was tracked in frames {a}..={b}");
    }
    Ok(frames)
}

pub(super) fn run_detect(
    project: &Path,
    start: Option<usize>,
    end: Option<usize>,
    models: &[PathBuf],
) -> anyhow::Result<()> {
    let set = moodshift::mapping::ModelSet::with_user_models(models)?;
    let loaded = Project::load(project)?;
    let frames = tracked_frames(&loaded, start, end)?;
    let detection = set.detect(&frames);
    println!("{} frames; discriminator scores:", frames.len());
    for (e, score) in &detection.scores {
        println!("  {:10} {score:.3}", e.name());
    }
    if let Some(best) = detection.best() {
        println!("most likely: {best}");
    }
    Ok(())
}

pub(super) fn run_map(
    project: &Path,
    from: &str,
    to: Expression,
    output: &Path,
    format: CurveFormat,
    models: &[PathBuf],
    overwrite: bool,
) -> anyhow::Result<()> {
    let set = moodshift::mapping::ModelSet::with_user_models(models)?;
    let mut loaded = Project::load(project)?;
    let from = if from == "auto" {
        let detected = set
            .detect(&tracked_frames(&loaded, None, None)?)
            .best()
            .context("no models")?;
        println!("detected source expression: {detected}");
        detected
    } else {
        from.parse::<Expression>().map_err(anyhow::Error::msg)?
    };
    let route = set.route(from, to).map_err(anyhow::Error::msg)?;
    let out = moodshift::media::OutputFile::create(output, &[project], overwrite)?;
    let perf = loaded
        .performance
        .as_mut()
        .context("the project is not tracked yet")?;
    for f in &mut perf.frames {
        if f.presence != moodshift::fit::Presence::Absent {
            f.weights = route.map(&f.weights);
        }
    }
    let text = moodshift::export::curves::render(&loaded, format).map_err(anyhow::Error::msg)?;
    std::fs::write(out.temp_path(), text)
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    let via: Vec<String> = std::iter::once(from.to_string())
        .chain(route.legs.iter().map(|l| l.target().to_string()))
        .collect();
    println!("{}: curves mapped {}", output.display(), via.join(" → "));
    Ok(())
}

pub(super) fn run_curves(
    project: &Path,
    output: &Path,
    format: CurveFormat,
    transformed_with: Option<&[PathBuf]>,
    overwrite: bool,
) -> anyhow::Result<()> {
    let mut loaded = Project::load(project)?;
    if let Some(models) = transformed_with {
        let set = moodshift::mapping::ModelSet::with_user_models(models)?;
        if loaded.segments.is_empty() {
            bail!(
                "{}: no segments to transform (add one with `moodshift segment add`)",
                project.display()
            );
        }
        let started = std::time::Instant::now();
        if moodshift::transform::ensure_transformed(&mut loaded, &set)? {
            loaded.save(project)?;
            println!(
                "transformed {} segment(s) in {:.2} s (cached in {})",
                loaded.segments.len(),
                started.elapsed().as_secs_f64(),
                project.display()
            );
        }
        let curves = loaded.transformed.clone().expect("just ensured");
        for (n, (segment, source)) in loaded.segments.iter().zip(&curves.sources).enumerate() {
            println!(
                "segment {}: {source} → {} at {:.2}",
                n + 1,
                segment.expression,
                segment.intensity
            );
        }
        loaded =
            moodshift::export::curves::with_transformed_weights(&loaded).expect("just ensured");
    }
    let frames = moodshift::export::curves::save(&loaded, format, output, &[project], overwrite)?;
    println!("{}: {frames} frames of curves", output.display());
    Ok(())
}
