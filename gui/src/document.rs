//! The open project: the project itself, where it is saved, its undo history of timeline edits,
//! whether it has unsaved changes, and its autosave.

use std::path::{Path, PathBuf};

use moodshift::project::{Project, Segment, check_segments};
use moodshift::track::TrackerSettings;

/// One state of the timeline in the undo history.
#[derive(Clone, Debug)]
struct State {
    id: u64,
    label: String,
    segments: Vec<Segment>,
}

/// An open project and its edit history.
pub struct Document {
    /// The project as edited (what the window shows).
    pub project: Project,
    /// Where it is saved (or will be: a project made from a video is not on disk until saved).
    pub path: PathBuf,
    /// Whether the project file exists at `path` as the user last saved it.
    pub on_disk: bool,
    history: Vec<State>,
    at: usize,
    next_id: u64,
    saved_id: Option<u64>,
}

impl Document {
    /// Opens a project file.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let project = Project::load(path)?;
        let mut doc = Document::with(project, path.to_path_buf(), true);
        doc.saved_id = Some(0);
        Ok(doc)
    }

    /// Opens `path`: a project file (`.ron`) or a video — its project `VIDEO.ron` when that
    /// exists and is of this video, else a new project under a free name beside it (an
    /// existing project is never replaced by a new one).
    pub fn open_any(path: &Path) -> anyhow::Result<Self> {
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ron"))
        {
            return Document::open(path);
        }
        let same_video = |project: &Path| {
            Project::load(project)
                .is_ok_and(|p| moodshift::media::output::same_file(&p.source_path(project), path))
        };
        let mut candidate = path.with_extension("ron");
        let mut k = 1;
        while candidate.exists() {
            if same_video(&candidate) {
                return Document::open(&candidate);
            }
            let stem = path.file_stem().unwrap_or_default().to_string_lossy();
            candidate = path.with_file_name(format!("{stem}-{k}.ron"));
            k += 1;
        }
        let project = Project::new(path, &candidate, TrackerSettings::default())?;
        Ok(Document::with(project, candidate, false))
    }

    fn with(project: Project, path: PathBuf, on_disk: bool) -> Self {
        let segments = project.segments.clone();
        Document {
            project,
            path,
            on_disk,
            history: vec![State {
                id: 0,
                label: "open".into(),
                segments,
            }],
            at: 0,
            next_id: 1,
            saved_id: None,
        }
    }

    /// The project's file name, for the window title.
    pub fn name(&self) -> String {
        self.path.file_name().map_or_else(
            || self.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }

    /// Whether there are changes not saved to `path`.
    pub fn is_dirty(&self) -> bool {
        self.saved_id != Some(self.history[self.at].id)
    }

    /// Frames of the video.
    pub fn frames(&self) -> usize {
        self.project.video.frames
    }

    /// Nominal frame rate.
    pub fn fps(&self) -> f64 {
        let (n, d) = self.project.video.frame_rate;
        if n > 0 && d > 0 {
            f64::from(n) / f64::from(d)
        } else {
            25.0
        }
    }

    /// Replaces the timeline by `segments` as one undoable edit named `label`; refused (with
    /// the reason) when the segments overlap or leave the video.
    pub fn edit(&mut self, label: &str, segments: Vec<Segment>) -> Result<(), String> {
        check_segments(&segments, self.frames())?;
        if segments == self.project.segments {
            return Ok(());
        }
        self.history.truncate(self.at + 1);
        self.history.push(State {
            id: self.next_id,
            label: label.to_string(),
            segments: segments.clone(),
        });
        self.next_id += 1;
        self.at += 1;
        self.project.segments = segments;
        Ok(())
    }

    /// [`Document::edit`] that folds into the previous edit when it has the same name and is
    /// the newest unsaved one (a slider being dragged is one undo step).
    pub fn edit_coalescing(&mut self, label: &str, segments: Vec<Segment>) -> Result<(), String> {
        let top = &self.history[self.at];
        if self.at > 0
            && self.at + 1 == self.history.len()
            && top.label == label
            && self.saved_id != Some(top.id)
        {
            check_segments(&segments, self.frames())?;
            self.history[self.at].segments = segments.clone();
            self.project.segments = segments;
            return Ok(());
        }
        self.edit(label, segments)
    }

    /// Undoes the last edit; returns its name.
    pub fn undo(&mut self) -> Option<String> {
        if self.at == 0 {
            return None;
        }
        let label = self.history[self.at].label.clone();
        self.at -= 1;
        self.project.segments = self.history[self.at].segments.clone();
        Some(label)
    }

    /// Redoes the last undone edit; returns its name.
    pub fn redo(&mut self) -> Option<String> {
        if self.at + 1 >= self.history.len() {
            return None;
        }
        self.at += 1;
        self.project.segments = self.history[self.at].segments.clone();
        Some(self.history[self.at].label.clone())
    }

    /// Whether there is an edit to undo / to redo.
    pub fn can_undo(&self) -> bool {
        self.at > 0
    }

    /// See [`Document::can_undo`].
    pub fn can_redo(&self) -> bool {
        self.at + 1 < self.history.len()
    }

    /// Saves to `path` (atomically, the previous version kept as `.bak`) and drops the
    /// autosave.
    pub fn save(&mut self) -> anyhow::Result<()> {
        self.project.save(&self.path)?;
        self.on_disk = true;
        self.saved_id = Some(self.history[self.at].id);
        let _ = std::fs::remove_file(autosave_path(&self.path));
        Ok(())
    }

    /// Saves under a new name; the video path is re-pointed relative to the new folder.
    pub fn save_as(&mut self, path: &Path) -> anyhow::Result<()> {
        let mut moved = self.project.clone();
        moved.move_to(&self.path, path);
        moved.save(path)?;
        let _ = std::fs::remove_file(autosave_path(&self.path));
        self.project = moved;
        self.path = path.to_path_buf();
        self.on_disk = true;
        self.saved_id = Some(self.history[self.at].id);
        Ok(())
    }

    /// Writes the unsaved state to the autosave file beside the project (atomically); with
    /// nothing unsaved (say, every edit undone) an old autosave is removed instead.
    pub fn autosave(&self) -> anyhow::Result<Option<PathBuf>> {
        let path = autosave_path(&self.path);
        if !self.is_dirty() {
            let _ = std::fs::remove_file(&path);
            return Ok(None);
        }
        let text = self.project.to_ron()?;
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
        let mut temp = tempfile::NamedTempFile::new_in(dir.unwrap_or(Path::new(".")))?;
        std::io::Write::write_all(&mut temp, text.as_bytes())?;
        temp.persist(&path)?;
        Ok(Some(path))
    }

    /// Drops the autosave file (the user closed without keeping the changes).
    pub fn discard_autosave(&self) {
        let _ = std::fs::remove_file(autosave_path(&self.path));
    }

    /// Replaces the project by the one in its autosave file (recovery after a crash): the
    /// recovered timeline is one undoable edit and unsaved.
    pub fn recover(&mut self) -> anyhow::Result<()> {
        let recovered = Project::load(&autosave_path(&self.path))?;
        let segments = recovered.segments.clone();
        self.project = Project {
            segments: self.project.segments.clone(),
            ..recovered
        };
        self.edit("recover autosave", segments)
            .map_err(anyhow::Error::msg)?;
        Ok(())
    }

    /// Takes the tracking (and whatever else a job wrote) from the saved file at `path`,
    /// keeping the timeline being edited; when the file's timeline differs from it (a save
    /// during the job was overwritten by the job's own), the document counts as unsaved.
    pub fn reload_from_disk(&mut self) -> anyhow::Result<()> {
        let saved = Project::load(&self.path)?;
        if saved.segments != self.project.segments {
            self.saved_id = None;
        }
        let segments = self.project.segments.clone();
        self.project = Project { segments, ..saved };
        Ok(())
    }
}

/// `PROJECT.autosave` beside a project.
pub fn autosave_path(project: &Path) -> PathBuf {
    let mut name = project.as_os_str().to_owned();
    name.push(".autosave");
    PathBuf::from(name)
}

/// Whether `project` has an autosave newer than itself (left by a crash).
pub fn has_recovery(project: &Path) -> bool {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (modified(&autosave_path(project)), modified(project)) {
        (Some(a), Some(p)) => a >= p,
        (Some(_), None) => true,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edits_undo_coalesce_autosave_and_recover() {
        let dir = tempfile::tempdir().unwrap();
        let path = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
        let mut doc = Document::open(&path).unwrap();
        assert!(!doc.is_dirty());
        doc.edit("add", vec![Segment::new(10, 40, "happy")])
            .unwrap();
        // Overlapping or out-of-range timelines are refused and change nothing.
        let overlap = vec![Segment::new(10, 40, "happy"), Segment::new(30, 50, "sad")];
        assert!(doc.edit("bad", overlap).unwrap_err().contains("overlaps"));
        assert!(
            doc.edit("bad", vec![Segment::new(100, 130, "sad")])
                .is_err()
        );
        assert_eq!(doc.project.segments.len(), 1);
        // A dragged slider is one undo step.
        for k in 1..=5 {
            let mut s = doc.project.segments.clone();
            s[0].intensity = 1.0 - 0.1 * k as f32;
            doc.edit_coalescing("intensity", s).unwrap();
        }
        assert!((doc.project.segments[0].intensity - 0.5).abs() < 1e-6);
        assert_eq!(doc.undo().as_deref(), Some("intensity"));
        assert_eq!(doc.project.segments[0].intensity, 1.0);
        assert_eq!(doc.redo().as_deref(), Some("intensity"));

        // Autosave, "crash" (drop without saving), reopen: the autosave is offered and recovers.
        let autosaved = doc.autosave().unwrap().unwrap();
        assert_eq!(autosaved, autosave_path(&path));
        let edited = doc.project.segments.clone();
        drop(doc);
        assert!(has_recovery(&path));
        let mut reopened = Document::open(&path).unwrap();
        assert!(
            reopened.project.segments.is_empty(),
            "the file itself is untouched"
        );
        reopened.recover().unwrap();
        assert_eq!(reopened.project.segments, edited);
        assert!(reopened.is_dirty());
        reopened.save().unwrap();
        assert!(!has_recovery(&path), "saving drops the autosave");
        // An autosave whose edits were all undone is removed at the next autosave.
        reopened
            .edit("add", vec![Segment::new(0, 5, "sad")])
            .unwrap();
        reopened.autosave().unwrap().unwrap();
        reopened.undo();
        assert_eq!(reopened.autosave().unwrap(), None);
        assert!(!autosave_path(&path).exists());
        assert_eq!(Project::load(&path).unwrap().segments, edited);

        // Opening a video finds its project; a project of another video under the same name
        // is left alone and the new project gets a free name.
        let local = dir.path().join("carphone.mp4");
        std::fs::copy(moodshift::samples::carphone(), &local).unwrap();
        let mut fresh = Document::open_any(&local).unwrap();
        assert_eq!(fresh.path, dir.path().join("carphone-1.ron"));
        assert!(!fresh.on_disk);
        fresh.save().unwrap();
        let found = Document::open_any(&local).unwrap();
        assert_eq!(found.path, dir.path().join("carphone-1.ron"));
        assert!(found.on_disk);

        // Save as into another folder keeps the video reachable.
        let other = dir.path().join("sub");
        std::fs::create_dir(&other).unwrap();
        let moved = other.join("copy.ron");
        reopened.save_as(&moved).unwrap();
        let p = Project::load(&moved).unwrap();
        p.verify_source(&moved).unwrap();
        assert_eq!(p.segments, edited);
    }
}
