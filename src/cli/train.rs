//! `train`: a mapping model learned from tracked clips or from prototypes.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};

use moodshift::mapping::Expression;

use super::progress::{cancel_flag, progress_bar};

/// What `moodshift train` learns from.
pub(super) enum TrainSource {
    /// Projects, videos and dataset folders.
    Data(Vec<PathBuf>),
    /// This many EMFACS prototype samples per domain.
    Prototypes(usize),
}

pub(super) fn run_train(
    from: Expression,
    to: Expression,
    source: TrainSource,
    output: &Path,
    projects_dir: &Path,
    settings: &moodshift::mapping::cyclegan::TrainSettings,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::mapping::{ExpressionModel, training};
    if from == to {
        bail!("--from and --to are both {from}; a model maps between two different expressions");
    }
    let inputs = match &source {
        TrainSource::Data(data) => training::resolve(data, from, to)?,
        TrainSource::Prototypes(_) => Vec::new(),
    };
    let sources: Vec<&Path> = inputs
        .iter()
        .map(|i| match i {
            training::Input::Project(p) => p.as_path(),
            training::Input::Video { path, .. } => path.as_path(),
        })
        .collect();
    let out = moodshift::media::OutputFile::create(output, &sources, overwrite)?;
    let cancel = cancel_flag();
    let data = match source {
        TrainSource::Prototypes(n) => training::prototype_data(from, to, n, settings.seed),
        TrainSource::Data(_) => {
            let bar = progress_bar("tracking");
            let projects = training::prepare(
                &inputs,
                projects_dir,
                &|i, n, done, total| {
                    bar.set_message(format!("clip {} of {n}", i + 1));
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                },
                &cancel,
            );
            bar.finish_and_clear();
            training::gather(&projects?, from, to)?
        }
    };
    println!(
        "training {from} → {to} on {} {from} and {} {to} frames, {} frames of other \
         expressions ({})",
        data.xs.len(),
        data.ys.len(),
        data.others.len(),
        data.summary.source
    );
    let epochs = settings.effective_epochs(data.xs.len().max(data.ys.len()));
    let bar = ProgressBar::new(epochs as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} epoch {pos}/{len} {msg} ({eta} left)")
            .expect("a valid template"),
    );
    let started = std::time::Instant::now();
    let model = ExpressionModel::train(from, to, &data, settings, &mut |_, l| {
        if cancel.load(Ordering::Relaxed) {
            bar.finish_and_clear();
            let _ = std::fs::remove_file(out.temp_path());
            eprintln!("stopped: training interrupted; no model was written");
            std::process::exit(130);
        }
        bar.inc(1);
        bar.set_message(format!(
            "G {:.3}  D {:.3}  cycle {:.4}{}",
            l.generators,
            l.discriminators,
            l.cycle,
            l.held_out
                .map_or(String::new(), |d| format!("  held-out distance {d:.4}"))
        ));
    })
    .context("no training samples")?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    std::fs::write(out.temp_path(), model.to_bytes())
        .with_context(|| format!("writing {}", output.display()))?;
    out.commit()?;
    println!(
        "{}: trained in {seconds:.0} s; final losses: generators {:.3}, discriminators {:.3}, \
         cycle L1 {:.4} per weight{}",
        output.display(),
        model.losses.generators,
        model.losses.discriminators,
        model.losses.cycle,
        model.losses.held_out.map_or(String::new(), |d| format!(
            "; held-out distance to the other domain {d:.4}"
        ))
    );
    println!("mean change G makes on the {from} frames (largest first):");
    for (name, change) in model.mean_change(&data.xs).iter().take(12) {
        println!("  {name:20} {change:+.3}");
    }
    Ok(())
}
