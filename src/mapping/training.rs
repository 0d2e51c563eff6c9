//! What `moodshift train` trains on: tracked projects, videos and dataset folders resolved into
//! projects (tracking those not yet tracked), and the frames of the two domains gathered from
//! them; or samples of the EMFACS prototypes.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::{Context, bail};

use super::Expression;
use super::dataset::{self, ClipLabel};
use super::model::{DataSummary, TrainData};
use super::prototypes;
use crate::project::{Project, track_project_with_identity};
use crate::track::TrackerSettings;

/// One training input after resolving the command line.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// A project file (tracked or not).
    Project(PathBuf),
    /// A video labelled by its file name; `name` is a project name unique within the run.
    Video {
        /// The video.
        path: PathBuf,
        /// Its label.
        label: ClipLabel,
        /// The project's file name (without folder).
        name: String,
    },
}

/// Resolves the DATA arguments: `.ron` files are projects; videos must carry a dataset label;
/// folders are scanned for labelled videos. Only videos labelled `from` or `to` are kept.
pub fn resolve(data: &[PathBuf], from: Expression, to: Expression) -> anyhow::Result<Vec<Input>> {
    let mut inputs = Vec::new();
    for arg in data {
        if arg.is_dir() {
            let found = dataset::scan(arg).with_context(|| format!("reading {}", arg.display()))?;
            let total = found.len();
            let before = inputs.len();
            for (path, label) in found {
                if label.expression == from || label.expression == to {
                    let rel = path.strip_prefix(arg).unwrap_or(&path);
                    inputs.push(Input::Video {
                        name: project_name(rel),
                        path,
                        label,
                    });
                }
            }
            if inputs.len() == before {
                bail!(
                    "{}: none of its {total} labelled videos (RAVDESS, MEAD or SAVEE names) \
                     shows {from} or {to}",
                    arg.display()
                );
            }
        } else if arg.extension().is_some_and(|e| e == "ron") {
            inputs.push(Input::Project(arg.clone()));
        } else if arg.is_file() {
            let label = dataset::label(arg).with_context(|| {
                format!(
                    "{}: its name follows no dataset convention (RAVDESS, MEAD, SAVEE), so its \
                     expression is unknown; make a project, label segments with `source`, and \
                     pass the project",
                    arg.display()
                )
            })?;
            if label.expression == from || label.expression == to {
                inputs.push(Input::Video {
                    name: project_name(Path::new(arg.file_name().unwrap_or_default())),
                    path: arg.clone(),
                    label,
                });
            }
        } else {
            bail!("{}: no such file or folder", arg.display());
        }
    }
    Ok(inputs)
}

/// A project file name from a video's path inside a dataset: its components joined by `_`.
fn project_name(rel: &Path) -> String {
    let stem = rel.with_extension("");
    let joined: Vec<String> = stem
        .iter()
        .map(|c| {
            c.to_string_lossy()
                .replace(|ch: char| !ch.is_ascii_alphanumeric() && ch != '-', "_")
        })
        .collect();
    format!("{}.ron", joined.join("_"))
}

/// The project files of the inputs (in their order), tracked: videos get a project in
/// `projects_dir` (reused when it already exists for the same video, continued when its tracking
/// was interrupted); projects not yet tracked are tracked. Videos of one actor share one
/// identity: the actor's first neutral video is tracked first and lends its neutral face to the
/// actor's other videos (`track --identity-from`), so that an expression an actor holds through
/// a whole clip is measured in its weights instead of being absorbed into the face; a video
/// already fitted with another identity is refitted from its landmarks. `progress` gets (input
/// index, inputs, frames done, frames).
pub fn prepare(
    inputs: &[Input],
    projects_dir: &Path,
    progress: &dyn Fn(usize, usize, usize, usize),
    cancel: &AtomicBool,
) -> anyhow::Result<Vec<PathBuf>> {
    let is_neutral = |input: &Input| matches!(input, Input::Video { label, .. } if label.expression == Expression::Neutral);
    // Neutral videos first (a stable sort keeps the rest in order).
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    order.sort_by_key(|&i| !is_neutral(&inputs[i]));
    let mut lenders: std::collections::HashMap<String, PathBuf> = Default::default();
    let mut projects: Vec<Option<PathBuf>> = vec![None; inputs.len()];
    for i in order {
        let input = &inputs[i];
        let path = match input {
            Input::Project(p) => p.clone(),
            Input::Video { path, name, .. } => {
                std::fs::create_dir_all(projects_dir)
                    .with_context(|| format!("creating {}", projects_dir.display()))?;
                let project = projects_dir.join(name);
                let reusable = Project::load(&project)
                    .ok()
                    .is_some_and(|p| p.verify_source(&project).is_ok());
                if !reusable {
                    Project::new(path, &project, TrackerSettings::default())?.save(&project)?;
                }
                project
            }
        };
        let lender = match input {
            Input::Video { label, .. } if label.expression != Expression::Neutral => {
                lenders.get(&label.actor).cloned()
            }
            _ => None,
        };
        let loaded = Project::load(&path)?;
        let fitted_as_wanted = loaded
            .performance
            .as_ref()
            .is_some_and(|p| lender.is_none() || p.identity_from == lender);
        if !fitted_as_wanted {
            track_project_with_identity(
                &path,
                lender.as_deref(),
                &|done, total| progress(i, inputs.len(), done, total),
                cancel,
            )?;
        }
        if let Input::Video { label, .. } = input
            && is_neutral(input)
            && !lenders.contains_key(&label.actor)
            && Project::load(&path)?.performance.is_some()
        {
            lenders.insert(label.actor.clone(), path.clone());
        }
        projects[i] = Some(path);
    }
    Ok(projects.into_iter().flatten().collect())
}

/// Training frames of both domains from tracked projects (and of any other expression their
/// labels name), with the data summary.
pub fn gather(projects: &[PathBuf], from: Expression, to: Expression) -> anyhow::Result<TrainData> {
    let (mut xs, mut ys, mut others, mut items) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for path in projects {
        let project = Project::load(path)?;
        if project.performance.is_none() {
            bail!(
                "{}: not tracked (run `moodshift track` on it)",
                path.display()
            );
        }
        let x = dataset::frames_showing(&project, path, from);
        let y = dataset::frames_showing(&project, path, to);
        if !x.is_empty() || !y.is_empty() {
            items.push(format!(
                "{}: {} {from}, {} {to} frames",
                path.display(),
                x.len(),
                y.len()
            ));
        }
        xs.extend(x);
        ys.extend(y);
        for e in Expression::ALL {
            if e != from && e != to {
                others.extend(dataset::frames_showing(&project, path, e));
            }
        }
    }
    for (e, v) in [(from, &xs), (to, &ys)] {
        if v.is_empty() {
            bail!(
                "no tracked frames show {e}: label segments with `source: Some(\"{e}\")` in the \
                 projects, or pass videos named by the RAVDESS, MEAD or SAVEE conventions"
            );
        }
    }
    let summary = DataSummary::of(
        format!("{} tracked projects", projects.len()),
        items,
        &xs,
        &ys,
    );
    // Every tenth frame of each domain is held out to measure the mapping on.
    let (xs, held_x) = split_every_tenth(xs);
    let (ys, held_y) = split_every_tenth(ys);
    Ok(TrainData {
        xs,
        ys,
        others,
        held_x,
        held_y,
        summary,
    })
}

/// (kept, held out): every tenth sample held out.
fn split_every_tenth(v: Vec<Vec<f32>>) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let (mut kept, mut held) = (Vec::new(), Vec::new());
    for (k, s) in v.into_iter().enumerate() {
        if k % 10 == 9 {
            held.push(s);
        } else {
            kept.push(s);
        }
    }
    (kept, held)
}

/// `n` prototype samples of each domain, `n` of the other prototype domains together and `n / 4`
/// held-out samples of each domain (seeds derived from `seed`), with the data summary.
pub fn prototype_data(from: Expression, to: Expression, n: usize, seed: u64) -> TrainData {
    let base = seed.wrapping_mul(16);
    let xs = prototypes::samples(from, n, base.wrapping_add(1));
    let ys = prototypes::samples(to, n, base.wrapping_add(2));
    let rest: Vec<Expression> = [Expression::Neutral]
        .into_iter()
        .chain(Expression::BUNDLED)
        .chain([Expression::Contempt])
        .filter(|e| *e != from && *e != to)
        .collect();
    let others: Vec<Vec<f32>> = rest
        .iter()
        .enumerate()
        .flat_map(|(k, &e)| {
            prototypes::samples(e, n.div_ceil(rest.len()), base.wrapping_add(3 + k as u64))
        })
        .collect();
    let describe = |e: Expression| match prototypes::prototype(e) {
        Some(units) => format!(
            "{e}: neutral speech-like weights + EMFACS {}",
            units
                .iter()
                .map(|(au, letter, side)| format!(
                    "{}{au}{}",
                    if *side == prototypes::Side::Right {
                        "R"
                    } else {
                        ""
                    },
                    letter.map(String::from).unwrap_or_default()
                ))
                .collect::<Vec<_>>()
                .join("+")
        ),
        None => format!("{e}: neutral speech-like weights"),
    };
    let mut items = vec![describe(from), describe(to)];
    items.push(format!(
        "rejected by the discriminators: {} samples of {}",
        others.len(),
        rest.iter().map(|e| e.name()).collect::<Vec<_>>().join(", ")
    ));
    let summary = DataSummary::of(
        format!("EMFACS prototypes, {n} samples per domain, seed {seed} (docs/MAPPING.md)"),
        items,
        &xs,
        &ys,
    );
    TrainData {
        xs,
        ys,
        others,
        held_x: prototypes::samples(from, n / 4, base.wrapping_add(14)),
        held_y: prototypes::samples(to, n / 4, base.wrapping_add(15)),
        summary,
    }
}
