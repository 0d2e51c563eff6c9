//! Issue 20's classes of bad input, on generated files: a damaged stream, a test pattern, a
//! hand-edited timeline, a full disk (a file-size limit), and the project loader under random
//! damage. Each asserts the user-facing message, that the inputs are untouched and that nothing
//! is left behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use moodshift::project::{Project, ProjectError};

fn moodshift(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_moodshift"))
        .args(args)
        .output()
        .expect("the moodshift binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Runs moodshift under a file-size limit of `kib` KiB, as a full disk would stop its writes
/// (SIGXFSZ ignored, so a write past the limit fails with EFBIG instead of killing it).
fn moodshift_limited(kib: u64, args: &[&str]) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    Command::new("bash")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {kib}; exec '{}' {}",
            env!("CARGO_BIN_EXE_moodshift"),
            quoted.join(" ")
        ))
        .output()
        .expect("bash runs")
}

/// The files in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Three seconds of the carphone clip with a keyframe every 10 frames, and a copy whose 40th
/// video packet (a P-frame's) is overwritten with noise.
fn damaged_clip(dir: &Path) -> (PathBuf, PathBuf) {
    let clean = dir.join("clean.mp4");
    common::ffmpeg(&format!(
        "-i {} -t 3 -c:v libx264 -g 10 -an {}",
        moodshift::samples::carphone().display(),
        clean.display()
    ));
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v", "-show_entries"])
        .args(["packet=pos,size,flags", "-of", "csv=p=0"])
        .arg(&clean)
        .output()
        .unwrap();
    let packets: Vec<(u64, usize)> = text(&probe.stdout)
        .lines()
        .filter(|l| !l.contains('K'))
        .filter_map(|l| {
            // ffprobe prints the fields in its own order: size, pos, flags.
            let mut f = l.split(',');
            let size = f.next()?.parse().ok()?;
            let pos = f.next()?.parse().ok()?;
            Some((pos, size))
        })
        .collect();
    // The largest non-key packet after the first second.
    let &(pos, size) = packets[30..]
        .iter()
        .max_by_key(|p| p.1)
        .expect("the clip has P-frames");
    let mut bytes = std::fs::read(&clean).unwrap();
    let mut noise = Noise(0x2545_f491_4f6c_dd1d);
    for b in &mut bytes[pos as usize + 4..pos as usize + size] {
        *b = noise.next() as u8;
    }
    let damaged = dir.join("damaged.mp4");
    std::fs::write(&damaged, bytes).unwrap();
    (clean, damaged)
}

#[test]
fn a_damaged_stream_is_tracked_around_its_gap_and_exported() {
    let dir = tempfile::tempdir().unwrap();
    let (_, damaged) = damaged_clip(dir.path());
    let before = std::fs::read(&damaged).unwrap();
    let project = dir.path().join("damaged.ron");
    let (p, v) = (project.to_str().unwrap(), damaged.to_str().unwrap());
    assert!(moodshift(&["new", v, "-o", p]).status.success());
    let o = moodshift(&["track", p]);
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    assert!(o.status.success(), "{out}{err}");
    // "N frames could not be decoded …: 39 (1.30 s), …" and the face in all the others.
    let warning = out
        .lines()
        .find(|l| l.starts_with("warning: "))
        .unwrap_or_else(|| panic!("no warning: {out}"));
    let n: usize = warning["warning: ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..30).contains(&n), "{warning}");
    assert!(
        warning.contains("could not be decoded") && warning.contains(" s)"),
        "{warning}"
    );
    assert!(
        out.contains(&format!("face in {} of 90 frames", 90 - n)),
        "{out}"
    );
    assert!(
        !err.contains("WARN") && !err.contains("out of order"),
        "{err}"
    );
    // The export goes through; the frames it cannot decode are not in the output.
    assert!(
        moodshift(&[
            "segment", "add", p, "--start", "0", "--end", "90", "--to", "happy"
        ])
        .status
        .success()
    );
    let edited = dir.path().join("edited.mp4");
    let o = moodshift(&[
        "export",
        p,
        "-o",
        edited.to_str().unwrap(),
        "--no-check",
        "--no-calibrate",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(common::ffprobe_frame_count(&edited), 90 - n);
    assert_eq!(
        std::fs::read(&damaged).unwrap(),
        before,
        "the input changed"
    );
}

#[test]
fn a_test_pattern_has_no_face() {
    let dir = tempfile::tempdir().unwrap();
    let bars = dir.path().join("bars.mp4");
    common::ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=64x64:rate=30 -t 4 -c:v libx264 -pix_fmt yuv420p {}",
        bars.display()
    ));
    let project = dir.path().join("bars.ron");
    let p = project.to_str().unwrap();
    assert!(
        moodshift(&["new", bars.to_str().unwrap(), "-o", p])
            .status
            .success()
    );
    let o = moodshift(&["track", p]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("face in 0 of 120 frames"),
        "{}",
        text(&o.stdout)
    );
}

#[test]
fn a_hand_edited_timeline_is_refused_whole_and_mended_one_step_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let project = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
    let p = project.to_str().unwrap();
    let good = std::fs::read_to_string(&project).unwrap();
    let at = good.find("segments: [").expect("a segments list");
    let end = at + good[at..].find(']').unwrap() + 1;
    let broken = format!(
        "{}segments: [\n        (start: 0, end: 50, expression: \"happy\", intensity: 7.0),\n        \
         (start: 40, end: 90, expression: \"joyful\", intensity: NaN),\n        \
         (start: 60, end: 500, expression: \"sad\", intensity: inf),\n    ]{}",
        &good[..at],
        &good[end..]
    );
    std::fs::write(&project, &broken).unwrap();
    // Every command that reads the project refuses it, naming every problem at once.
    let csv = dir.path().join("c.csv");
    for args in [
        vec!["segment", "list", p],
        vec!["curves", p, "-o", csv.to_str().unwrap()],
    ] {
        let o = moodshift(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = text(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        for says in [
            "the timeline has problems",
            "segment 1 (0–50): intensity 7 is outside 0–1",
            "segment 2 (40–90): intensity NaN is outside 0–1",
            "segment 2 (40–90): unknown expression `joyful`",
            "segment 3 (60–500): the video has only 120 frames",
            "segment 3 (60–500): intensity inf is outside 0–1",
            "segment 1 (0–50) overlaps segment 2 (40–90)",
            "segment 2 (40–90) overlaps segment 3 (60–500)",
        ] {
            assert!(err.contains(says), "{args:?}: no `{says}` in {err}");
        }
    }
    assert!(!csv.exists());
    assert!(matches!(
        Project::load(&project),
        Err(ProjectError::Timeline { .. })
    ));
    // An edit that leaves problems but fewer is saved and says what is left; one that does
    // not help is refused and changes nothing.
    let o = moodshift(&["segment", "set", p, "1", "--start", "0"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read_to_string(&project).unwrap(), broken);
    let o = moodshift(&["segment", "remove", p, "3"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("problems left in the timeline"));
    let o = moodshift(&[
        "segment",
        "set",
        p,
        "2",
        "--to",
        "sad",
        "--intensity",
        "0.5",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = moodshift(&["segment", "set", p, "1", "--intensity", "1", "--end", "40"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!text(&o.stderr).contains("left"), "{}", text(&o.stderr));
    let mended = Project::load(&project).unwrap();
    assert_eq!(mended.segments.len(), 2);
    assert_eq!(mended.segments[1].expression, "sad");
}

#[test]
fn a_full_disk_keeps_the_project_and_its_backup_and_leaves_no_partial() {
    let dir = tempfile::tempdir().unwrap();
    let project = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
    let p = project.to_str().unwrap();
    // A first edit makes the backup.
    assert!(
        moodshift(&[
            "segment", "add", p, "--start", "0", "--end", "30", "--to", "happy"
        ])
        .status
        .success()
    );
    let bak = dir.path().join(format!(
        "{}.bak",
        project.file_name().unwrap().to_string_lossy()
    ));
    let (saved, backup) = (
        std::fs::read(&project).unwrap(),
        std::fs::read(&bak).unwrap(),
    );
    let files = listing(dir.path());
    // The project is larger than the limit: its new text cannot be written.
    let kib = saved.len() as u64 / 1024 / 2;
    let o = moodshift_limited(
        kib,
        &[
            "segment", "add", p, "--start", "40", "--end", "60", "--to", "sad",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(err.starts_with("error: "), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(p) && err.contains("File too large"), "{err}");
    assert_eq!(err.matches("File too large").count(), 1, "{err}");
    assert!(
        !err.contains("os error") && !err.contains("moodshift-project-"),
        "{err}"
    );
    assert_eq!(std::fs::read(&project).unwrap(), saved);
    assert_eq!(std::fs::read(&bak).unwrap(), backup);
    assert_eq!(listing(dir.path()), files);
    // An export stopped by the limit names the user's output, not its partial file.
    let out = dir.path().join("out.mp4");
    let o = moodshift_limited(
        64,
        &[
            "transcode",
            moodshift::samples::carphone().to_str().unwrap(),
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(err.contains(out.to_str().unwrap()), "{err}");
    assert!(
        !err.contains("moodshift-partial") && !err.contains("os error"),
        "{err}"
    );
    assert_eq!(listing(dir.path()), files);
}

/// A small xorshift generator: the fuzz cases are the same on every run.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One random damage to a project's text: a cut, a deleted or repeated span, a swapped line,
/// a number replaced by an odd value, or random bytes.
fn damage(text: &[u8], noise: &mut Noise) -> Vec<u8> {
    const VALUES: [&[u8]; 12] = [
        b"NaN",
        b"inf",
        b"-inf",
        b"-1",
        b"1e39",
        b"18446744073709551616",
        b"\"\"",
        b"()",
        b"[]",
        b"None",
        b"Some(",
        b"\xff\xfe",
    ];
    let mut t = text.to_vec();
    for _ in 0..1 + noise.below(3) {
        let n = t.len().max(1);
        let (a, len) = (noise.below(n), 1 + noise.below(64));
        let b = (a + len).min(t.len());
        match noise.below(6) {
            0 => t.truncate(a),
            1 => {
                t.drain(a..b);
            }
            2 => {
                let span = t[a..b].to_vec();
                t.splice(a..a, span);
            }
            3 => {
                // A number (the first digit at or after a) replaced by an odd value.
                if let Some(d) = t[a..].iter().position(u8::is_ascii_digit) {
                    let s = a + d;
                    let e = s + t[s..]
                        .iter()
                        .position(|c| !(c.is_ascii_digit() || *c == b'.' || *c == b'e'))
                        .unwrap_or(t.len() - s);
                    t.splice(s..e, VALUES[noise.below(VALUES.len())].iter().copied());
                }
            }
            4 => {
                for c in &mut t[a..b] {
                    *c = noise.next() as u8;
                }
            }
            _ => {
                let v = VALUES[noise.below(VALUES.len())];
                t.splice(a..a, v.iter().copied());
            }
        }
    }
    t
}

/// The project loader never panics, whatever the damage. `MOODSHIFT_FUZZ_SECONDS` runs it
/// for that long (the note's 10-minute run) instead of the 1 500 cases CI runs.
#[test]
fn the_project_loader_survives_random_damage() {
    let dir = tempfile::tempdir().unwrap();
    let tracked = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
    let fresh = dir.path().join("fresh.ron");
    Project::new(&moodshift::samples::carphone(), &fresh, Default::default())
        .unwrap()
        .save(&fresh)
        .unwrap();
    let sources = [
        std::fs::read(&fresh).unwrap(),
        std::fs::read(&tracked).unwrap(),
    ];
    let seconds: Option<f64> = std::env::var("MOODSHIFT_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok());
    let started = std::time::Instant::now();
    let case = dir.path().join("case.ron");
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    let (mut cases, mut loaded) = (0usize, 0usize);
    loop {
        let done = match seconds {
            Some(s) => started.elapsed().as_secs_f64() >= s,
            None => cases >= 1500,
        };
        if done {
            break;
        }
        // The small project most of the time: more cases per second.
        let source = &sources[usize::from(noise.below(8) == 0)];
        std::fs::write(&case, damage(source, &mut noise)).unwrap();
        let result = std::panic::catch_unwind(|| Project::load(&case));
        match result {
            Ok(Ok(_)) => loaded += 1,
            Ok(Err(e)) => assert!(!e.to_string().is_empty()),
            Err(_) => panic!(
                "the loader panicked on case {cases}: {}",
                text(&std::fs::read(&case).unwrap())
            ),
        }
        cases += 1;
    }
    eprintln!(
        "{cases} damaged projects in {:.1} s, {loaded} still loaded",
        started.elapsed().as_secs_f64()
    );
    assert!(loaded < cases);
}
