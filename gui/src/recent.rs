//! The recent-files list, one path a line in `recent.txt` of the app's settings folder
//! (`$XDG_CONFIG_HOME/moodshift` or `~/.config/moodshift`).

use std::path::{Path, PathBuf};

/// How many files the list keeps.
pub const KEEP: usize = 10;

/// The settings folder of the app.
pub fn config_dir() -> Option<PathBuf> {
    std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .map(|d| d.join("moodshift"))
}

/// The recent files, newest first, kept in `dir` (none: not kept).
pub struct Recent {
    dir: Option<PathBuf>,
    /// The files, newest first.
    pub files: Vec<PathBuf>,
}

impl Recent {
    /// Reads the list from `dir` (a missing or unreadable list is empty).
    pub fn load(dir: Option<PathBuf>) -> Recent {
        let files = dir
            .as_ref()
            .and_then(|d| std::fs::read_to_string(d.join("recent.txt")).ok())
            .map(|text| {
                text.lines()
                    .filter(|l| !l.trim().is_empty())
                    .map(PathBuf::from)
                    .take(KEEP)
                    .collect()
            })
            .unwrap_or_default();
        Recent { dir, files }
    }

    /// Puts `path` first and writes the list (failures to write are ignored: the list is a
    /// convenience).
    pub fn add(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.files.retain(|p| *p != path);
        self.files.insert(0, path);
        self.files.truncate(KEEP);
        if let Some(dir) = &self.dir {
            let text: String = self
                .files
                .iter()
                .map(|p| format!("{}\n", p.display()))
                .collect();
            let _ = std::fs::create_dir_all(dir).and_then(|_| {
                let temp = tempfile::NamedTempFile::new_in(dir)?;
                std::fs::write(temp.path(), text)?;
                temp.persist(dir.join("recent.txt"))
                    .map(|_| ())
                    .map_err(|e| e.error)
            });
        }
    }
}
