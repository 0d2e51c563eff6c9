//! Safe output files: written under a temporary name beside the target and renamed into place
//! only when complete, never over an input.

use std::path::{Path, PathBuf};

use super::MediaError;

/// An output being written. Until [`OutputFile::commit`] the data lives at [`OutputFile::temp_path`];
/// dropping an uncommitted `OutputFile` (error, Ctrl-C, panic) deletes the temporary file, so a
/// half-written file never appears under the final name.
#[derive(Debug)]
pub struct OutputFile {
    final_path: PathBuf,
    temp_path: PathBuf,
    committed: bool,
}

impl OutputFile {
    /// Prepares to write `path`. Fails when `path` is one of `inputs` (same file, also through
    /// links), when it is a directory, when its folder does not exist, or when it exists and
    /// `overwrite` is false.
    pub fn create(path: &Path, inputs: &[&Path], overwrite: bool) -> Result<Self, MediaError> {
        let err = |reason: String| MediaError::Output {
            path: path.to_path_buf(),
            reason,
        };
        let name = path
            .file_name()
            .ok_or_else(|| err("the output needs a file name".into()))?;
        for input in inputs {
            if same_file(path, input) {
                return Err(err(format!(
                    "it is the input '{}'; moodshift never overwrites its input, choose another output name",
                    input.display()
                )));
            }
        }
        if path.is_dir() {
            return Err(err("it is a directory".into()));
        }
        if path.exists() && !overwrite {
            return Err(err(
                "the file exists (pass --overwrite to replace it)".into()
            ));
        }
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !parent.is_dir() {
            return Err(err(format!(
                "the folder '{}' does not exist",
                parent.display()
            )));
        }
        remove_stale_partials(&parent);
        let temp_name = format!(".{}{PARTIAL}{}", name.to_string_lossy(), std::process::id());
        let temp_path = parent.join(temp_name);
        // The folder must take a file now, not after the work: probe with the partial file.
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp_path)
        {
            Ok(_) => {
                let _ = std::fs::remove_file(&temp_path);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => {
                return Err(err(format!(
                    "the folder '{}' does not take new files ({e})",
                    parent.display()
                )));
            }
        }
        Ok(OutputFile {
            final_path: path.to_path_buf(),
            temp_path,
            committed: false,
        })
    }

    /// Where the data is written until it is committed.
    pub fn temp_path(&self) -> &Path {
        &self.temp_path
    }

    /// The final file name.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Flushes the temporary file to disk and renames it to the final name.
    pub fn commit(mut self) -> Result<PathBuf, MediaError> {
        let io = |e: std::io::Error| MediaError::Output {
            path: self.final_path.clone(),
            reason: e.to_string(),
        };
        std::fs::File::open(&self.temp_path)
            .and_then(|f| f.sync_all())
            .map_err(io)?;
        std::fs::rename(&self.temp_path, &self.final_path).map_err(io)?;
        self.committed = true;
        Ok(self.final_path.clone())
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temp_path);
        }
    }
}

/// The marker in a partial output's name, followed by the writing process's id.
const PARTIAL: &str = ".moodshift-partial-";

/// Removes the partial outputs in `folder` left by processes that no longer run (killed with
/// SIGKILL, or the machine went down): `.NAME.moodshift-partial-PID` whose PID is gone. Only
/// where running processes can be listed (`/proc`); a file another user owns stays.
fn remove_stale_partials(folder: &Path) {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let Some(pid) = name
            .starts_with('.')
            .then(|| name.rsplit_once(PARTIAL))
            .flatten()
            .and_then(|(_, pid)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if pid != std::process::id() && !proc.join(pid.to_string()).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// True when both paths name the same file (or, for a missing `a`, the same location).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return ma.dev() == mb.dev() && ma.ino() == mb.ino();
        }
    }
    match (std::fs::canonicalize(b), canonical_location(a)) {
        (Ok(cb), Some(ca)) => ca == cb,
        _ => false,
    }
}

fn canonical_location(path: &Path) -> Option<PathBuf> {
    if let Ok(c) = std::fs::canonicalize(path) {
        return Some(c);
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(parent).ok()?.join(path.file_name()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_the_input_and_existing_files() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.mp4");
        std::fs::write(&input, b"x").unwrap();
        assert!(OutputFile::create(&input, &[&input], true).is_err());
        // The same file through another spelling of the path.
        let other = dir.path().join(".").join("in.mp4");
        assert!(OutputFile::create(&other, &[&input], true).is_err());
        #[cfg(unix)]
        {
            let link = dir.path().join("link.mp4");
            std::os::unix::fs::symlink(&input, &link).unwrap();
            assert!(OutputFile::create(&link, &[&input], true).is_err());
        }
        let existing = dir.path().join("old.mp4");
        std::fs::write(&existing, b"keep").unwrap();
        assert!(OutputFile::create(&existing, &[&input], false).is_err());
        assert!(OutputFile::create(&dir.path().join("nope/x.mp4"), &[&input], false).is_err());
    }

    #[test]
    fn uncommitted_output_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.mp4");
        {
            let out = OutputFile::create(&target, &[], false).unwrap();
            std::fs::write(out.temp_path(), b"half").unwrap();
        }
        assert!(!target.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        let out = OutputFile::create(&target, &[], false).unwrap();
        std::fs::write(out.temp_path(), b"whole").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn partials_of_dead_processes_are_removed_by_the_next_output() {
        let dir = tempfile::tempdir().unwrap();
        // A process that has exited: its id is free (not reused this soon).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = dir.path().join(format!(".old.mp4{PARTIAL}{dead}"));
        let alive = dir.path().join(format!(".other.mp4{PARTIAL}1"));
        let unrelated = dir.path().join("notes.moodshift-partial-x");
        for f in [&stale, &alive, &unrelated] {
            std::fs::write(f, b"half").unwrap();
        }
        let out = OutputFile::create(&dir.path().join("new.mp4"), &[], false).unwrap();
        assert!(
            !stale.exists(),
            "the dead process's partial file is removed"
        );
        assert!(alive.exists(), "a running process's (pid 1) is kept");
        assert!(unrelated.exists());
        drop(out);
    }
}
