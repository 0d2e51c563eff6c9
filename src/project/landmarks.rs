//! The landmark sidecar beside a project (`NAME.landmarks`): every tracked frame's landmarks in
//! a small binary format, appended frame by frame so an interrupted `moodshift track` resumes
//! where it stopped.
//!
//! Layout (little-endian): a 32-byte header — magic `MSLMARK1`, points per frame (u32), frames
//! in the video (u32), the first 16 bytes of the video's SHA-256 — then one fixed-size record per
//! frame in order: flags (u32: bit 0 face found, bit 1 found by the detector), presence (f32),
//! ROI centre x, y, width, height, rotation (5 × f32), then x, y, z of every point (f32). A
//! partly written last record (a crash) is dropped when the file is opened again.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::ProjectError;
use crate::track::{FaceLandmarks, Roi};

const MAGIC: &[u8; 8] = b"MSLMARK1";
const HEADER: u64 = 32;

/// The sidecar path of a project file: `clip.ron` → `clip.landmarks`.
pub fn sidecar_path(project: &Path) -> PathBuf {
    project.with_extension("landmarks")
}

fn record_size(points: usize) -> u64 {
    (4 + 4 + 5 * 4 + points * 12) as u64
}

fn header(points: usize, frames: usize, sha256_hex: &str) -> [u8; 32] {
    let mut h = [0u8; 32];
    h[..8].copy_from_slice(MAGIC);
    h[8..12].copy_from_slice(&(points as u32).to_le_bytes());
    h[12..16].copy_from_slice(&(frames as u32).to_le_bytes());
    for (k, byte) in h[16..].iter_mut().enumerate() {
        *byte =
            u8::from_str_radix(sha256_hex.get(2 * k..2 * k + 2).unwrap_or("00"), 16).unwrap_or(0);
    }
    h
}

/// Appends frames to a sidecar.
pub struct LandmarkWriter {
    path: PathBuf,
    out: BufWriter<File>,
    points: usize,
    next: usize,
}

/// The frames already in a sidecar and a writer to append the rest.
pub struct Opened {
    /// Frames read back, in order from frame 0.
    pub frames: Vec<Option<FaceLandmarks>>,
    /// Appends from frame `frames.len()` on.
    pub writer: LandmarkWriter,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ProjectError + '_ {
    move |source| ProjectError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Opens (or creates) the sidecar for a video with `frames` frames and `points` landmarks per
/// frame. A sidecar made for another video or landmark model is started afresh.
pub fn open(
    path: &Path,
    points: usize,
    frames: usize,
    sha256_hex: &str,
) -> Result<Opened, ProjectError> {
    let expected = header(points, frames, sha256_hex);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io(path))?;
    let mut existing = [0u8; 32];
    let len = file.metadata().map_err(io(path))?.len();
    let matches = len >= HEADER && {
        file.read_exact(&mut existing).map_err(io(path))?;
        existing == expected
    };
    let mut read = Vec::new();
    if matches {
        let complete = ((len - HEADER) / record_size(points)).min(frames as u64);
        let mut buf = vec![0u8; record_size(points) as usize];
        for _ in 0..complete {
            file.read_exact(&mut buf).map_err(io(path))?;
            read.push(decode(&buf, points));
        }
        file.set_len(HEADER + complete * record_size(points))
            .map_err(io(path))?;
    } else {
        file.set_len(0).map_err(io(path))?;
        file.seek(SeekFrom::Start(0)).map_err(io(path))?;
        file.write_all(&expected).map_err(io(path))?;
    }
    file.seek(SeekFrom::End(0)).map_err(io(path))?;
    let next = read.len();
    Ok(Opened {
        frames: read,
        writer: LandmarkWriter {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            points,
            next,
        },
    })
}

fn decode(buf: &[u8], points: usize) -> Option<FaceLandmarks> {
    let f = |k: usize| f32::from_le_bytes(buf[4 * k..4 * k + 4].try_into().expect("4 bytes"));
    let flags = u32::from_le_bytes(buf[..4].try_into().expect("4 bytes"));
    if flags & 1 == 0 {
        return None;
    }
    Some(FaceLandmarks {
        presence: f(1),
        roi: Roi {
            cx: f(2),
            cy: f(3),
            width: f(4),
            height: f(5),
            rotation: f(6),
        },
        detected: flags & 2 != 0,
        points: (0..points)
            .map(|i| [f(7 + 3 * i), f(8 + 3 * i), f(9 + 3 * i)])
            .collect(),
    })
}

impl LandmarkWriter {
    /// The index of the next frame to append.
    pub fn next_frame(&self) -> usize {
        self.next
    }

    /// Appends frame `index` (which must be the next one).
    pub fn append(
        &mut self,
        index: usize,
        face: Option<&FaceLandmarks>,
    ) -> Result<(), ProjectError> {
        if index != self.next {
            return Err(ProjectError::Malformed {
                path: self.path.clone(),
                reason: format!(
                    "frame {index} written out of order (expected {})",
                    self.next
                ),
            });
        }
        let mut rec = Vec::with_capacity(record_size(self.points) as usize);
        match face {
            Some(face) if face.points.len() == self.points => {
                let flags = 1u32 | if face.detected { 2 } else { 0 };
                rec.extend(flags.to_le_bytes());
                let r = &face.roi;
                for v in [face.presence, r.cx, r.cy, r.width, r.height, r.rotation] {
                    rec.extend(v.to_le_bytes());
                }
                for p in &face.points {
                    for v in p {
                        rec.extend(v.to_le_bytes());
                    }
                }
            }
            _ => rec.resize(record_size(self.points) as usize, 0),
        }
        self.out.write_all(&rec).map_err(io(&self.path))?;
        self.next += 1;
        Ok(())
    }

    /// Flushes appended frames to disk.
    pub fn flush(&mut self) -> Result<(), ProjectError> {
        self.out.flush().map_err(io(&self.path))?;
        self.out.get_ref().sync_data().map_err(io(&self.path))
    }
}
