//! Long work off the UI thread: tracking and exporting, with progress, an ETA and cancel.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use moodshift::export::video::{AppearanceKind, ExportOptions, export_project};
use moodshift::mapping::ModelSet;
use moodshift::media::EncodeSettings;
use moodshift::project::track_project;

/// What a job is doing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobKind {
    /// Tracking the project's video (landmarks, then the clip fit).
    Track,
    /// Exporting the edited video to this file.
    Export(PathBuf),
    /// Writing another output (curves, EXR passes) to this file.
    Write(PathBuf),
}

/// How a finished job ended.
#[derive(Debug)]
pub enum JobEnd {
    /// Done; a one-line summary.
    Done(String),
    /// Stopped by the user; nothing half-written is left under the final name.
    Cancelled,
    /// Failed with this message.
    Failed(String),
}

/// A job's progress: frames done and frames in all.
#[derive(Default)]
pub struct Counter {
    done: AtomicUsize,
    total: AtomicUsize,
}

/// A job running on its own thread.
pub struct Job {
    /// What it does.
    pub kind: JobKind,
    counter: Arc<Counter>,
    cancel: Arc<AtomicBool>,
    handle: Option<JoinHandle<anyhow::Result<String>>>,
    started: Instant,
}

impl Job {
    /// Tracks the (saved) project at `project`.
    pub fn track(project: &Path) -> Job {
        let project = project.to_path_buf();
        Job::spawn(JobKind::Track, move |counter, cancel| {
            let report = track_project(
                &project,
                &|done, total| {
                    counter.total.store(total, Ordering::Relaxed);
                    counter.done.store(done, Ordering::Relaxed);
                },
                cancel,
            )?;
            if report.found == 0 {
                anyhow::bail!(
                    "no face was found in any of the {} frames; there is nothing to edit in this \
                     video",
                    report.frames
                );
            }
            let mut done = format!(
                "tracked {} frames, a face in {}",
                report.frames, report.found
            );
            if let Some(line) = report.damaged_summary() {
                done = format!("{done}; {line}");
            }
            Ok(done)
        })
    }

    /// Exports the (saved) project at `project` to `output`.
    pub fn export(
        project: &Path,
        output: &Path,
        settings: EncodeSettings,
        appearance: AppearanceKind,
        overwrite: bool,
    ) -> Job {
        let project = project.to_path_buf();
        let target = output.to_path_buf();
        Job::spawn(JobKind::Export(target.clone()), move |counter, cancel| {
            let progress = |p: moodshift::media::pipeline::Progress| {
                counter.total.store(p.total, Ordering::Relaxed);
                counter.done.store(p.done, Ordering::Relaxed);
            };
            let report = export_project(
                &project,
                &target,
                ModelSet::bundled(),
                &ExportOptions {
                    settings,
                    appearance,
                    overwrite,
                    cancel: Some(cancel),
                    progress: Some(&progress),
                    calibrate: true,
                },
            )?;
            Ok(format!(
                "{}: {} frames ({} with the new expression), {} audio packets copied, {:.1} fps",
                target.display(),
                report.transcode.frames,
                report.edited,
                report.transcode.audio_packets,
                report.transcode.fps()
            ))
        })
    }

    /// Runs `work` on its own thread; it may report progress and should stop when asked.
    pub fn spawn(
        kind: JobKind,
        work: impl FnOnce(&Counter, &AtomicBool) -> anyhow::Result<String> + Send + 'static,
    ) -> Job {
        let counter = Arc::new(Counter::default());
        let cancel = Arc::new(AtomicBool::new(false));
        let handle = {
            let (counter, cancel) = (counter.clone(), cancel.clone());
            std::thread::spawn(move || {
                // The job and every thread it starts (its own rayon pool, the decoder's
                // threads) run below the UI's priority, so the window stays responsive.
                lower_priority();
                let pool = rayon::ThreadPoolBuilder::new().build()?;
                pool.install(|| work(&counter, &cancel))
            })
        };
        Job {
            kind,
            counter,
            cancel,
            handle: Some(handle),
            started: Instant::now(),
        }
    }

    /// (frames done, frames in all); the total is 0 until the job knows it.
    pub fn progress(&self) -> (usize, usize) {
        (
            self.counter.done.load(Ordering::Relaxed),
            self.counter.total.load(Ordering::Relaxed),
        )
    }

    /// Estimated time left, once some progress is made.
    pub fn eta(&self) -> Option<Duration> {
        let (done, total) = self.progress();
        if done == 0 || total == 0 {
            return None;
        }
        let per = self.started.elapsed().as_secs_f64() / done as f64;
        Some(Duration::from_secs_f64(
            per * total.saturating_sub(done) as f64,
        ))
    }

    /// Asks the job to stop.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether the user asked it to stop.
    pub fn is_cancelling(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// How it ended, once it has (then the job is spent).
    pub fn poll(&mut self) -> Option<JobEnd> {
        if !self.handle.as_ref()?.is_finished() {
            return None;
        }
        let result = self.handle.take()?.join();
        Some(match result {
            Ok(Ok(summary)) => JobEnd::Done(summary),
            Ok(Err(_)) if self.is_cancelling() => JobEnd::Cancelled,
            Ok(Err(e)) => JobEnd::Failed(format!("{e:#}")),
            Err(_) => JobEnd::Failed("the job crashed".into()),
        })
    }

    /// Waits for the end (tests, closing the window).
    pub fn wait(&mut self) -> JobEnd {
        loop {
            if let Some(end) = self.poll() {
                return end;
            }
            if self.handle.is_none() {
                return JobEnd::Failed("already ended".into());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Lowers the calling thread's scheduling priority (nice 10); threads it starts inherit it.
pub fn lower_priority() {
    // SAFETY: setpriority only reads its arguments; on Linux `who = 0` is the calling thread.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, 10);
    }
}
