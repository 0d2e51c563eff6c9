//! The source video's fingerprint: size, modification time and SHA-256 of the content, so a
//! moved or changed video is recognised.

use std::io::Read;
use std::path::Path;
use std::time::UNIX_EPOCH;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::ProjectError;

/// Size, modification time and content hash of a file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fingerprint {
    /// Size, bytes.
    pub bytes: u64,
    /// Modification time, nanoseconds since the Unix epoch (when the file system has one).
    pub modified_ns: Option<u64>,
    /// SHA-256 of the whole file, lower-case hex.
    pub sha256: String,
}

fn modified_ns(meta: &std::fs::Metadata) -> Option<u64> {
    meta.modified()
        .ok()?
        .duration_since(UNIX_EPOCH)
        .ok()
        .and_then(|d| u64::try_from(d.as_nanos()).ok())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ProjectError + '_ {
    move |source| ProjectError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// SHA-256 of a file, lower-case hex.
pub fn sha256_file(path: &Path) -> Result<String, ProjectError> {
    let mut file = std::fs::File::open(path).map_err(io(path))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(format!("{:x}", hasher.finalize()))
}

impl Fingerprint {
    /// Fingerprints a file.
    pub fn of(path: &Path) -> Result<Self, ProjectError> {
        let meta = std::fs::metadata(path).map_err(io(path))?;
        Ok(Fingerprint {
            bytes: meta.len(),
            modified_ns: modified_ns(&meta),
            sha256: sha256_file(path)?,
        })
    }

    /// Checks that `path` is the fingerprinted file. Size first; when the modification time
    /// matches too the content is taken as unchanged, otherwise it is hashed again.
    pub fn check(&self, path: &Path) -> Result<(), ProjectError> {
        let meta = std::fs::metadata(path).map_err(io(path))?;
        let changed = |why: String| {
            ProjectError::Source(format!(
                "{} is not the video this project was made from ({why}); restore the original \
                 or make a new project with `moodshift new`",
                path.display()
            ))
        };
        if meta.len() != self.bytes {
            return Err(changed(format!(
                "{} bytes, the project expects {}",
                meta.len(),
                self.bytes
            )));
        }
        if self.modified_ns.is_some() && modified_ns(&meta) == self.modified_ns {
            return Ok(());
        }
        if sha256_file(path)? != self.sha256 {
            return Err(changed("its content differs".into()));
        }
        Ok(())
    }
}
