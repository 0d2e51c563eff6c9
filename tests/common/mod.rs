//! Helpers shared by the integration tests: clip generation with the ffmpeg CLI, independent
//! stream inspection with ffprobe, and a correlation.
#![allow(dead_code)]

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs the ffmpeg CLI quietly on whitespace-separated arguments (no argument may contain a
/// space) and panics with its message when it fails.
pub fn ffmpeg(args: &str) {
    let out = Command::new("ffmpeg")
        .args(["-y", "-v", "error"])
        .args(args.split_whitespace())
        .output()
        .expect("the ffmpeg CLI is installed (see README)");
    assert!(
        out.status.success(),
        "ffmpeg {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A 320x240 testsrc2 clip at 25 fps with a 440 Hz AAC tone, `seconds` long.
pub fn make_av_clip(path: &Path, seconds: u32) {
    let t = seconds.to_string();
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=320x240:rate=25 -f lavfi -i \
         sine=frequency=440:sample_rate=44100 -t {} -c:v libx264 -preset veryfast -g 25 \
         -pix_fmt yuv420p -c:a aac -b:a 96k {}",
        t,
        path.display()
    ));
}

/// One packet as ffprobe sees it: pts, dts and duration in stream ticks, and its payload md5.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProbePacket {
    pub pts: Option<i64>,
    pub dts: Option<i64>,
    pub duration: Option<i64>,
    pub md5: String,
}

/// Packets of stream `kind:index` ("v" or "a") with that stream's time base.
pub fn ffprobe_packets(path: &Path, kind: &str, index: usize) -> (Vec<ProbePacket>, (i64, i64)) {
    let sel = format!("{kind}:{index}");
    let out = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            &sel,
            "-show_data_hash",
            "md5",
        ])
        .args([
            "-show_entries",
            "packet=pts,dts,duration,data_hash:stream=time_base",
        ])
        .args(["-of", "json"])
        .arg(path)
        .output()
        .expect("ffprobe is installed");
    assert!(out.status.success(), "ffprobe failed on {}", path.display());
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tb = json["streams"][0]["time_base"].as_str().expect("time base");
    let (n, d) = tb.split_once('/').unwrap();
    let packets = json["packets"]
        .as_array()
        .map(|a| a.as_slice())
        .unwrap_or_default()
        .iter()
        .map(|p| ProbePacket {
            pts: p["pts"].as_i64(),
            dts: p["dts"].as_i64(),
            duration: p["duration"].as_i64(),
            md5: p["data_hash"].as_str().expect("hash").to_string(),
        })
        .collect();
    (packets, (n.parse().unwrap(), d.parse().unwrap()))
}

/// Number of decodable video frames by ffprobe's own count.
pub fn ffprobe_frame_count(path: &Path) -> usize {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames", "-of", "json"])
        .arg(path)
        .output()
        .expect("ffprobe is installed");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    json["streams"][0]["nb_read_frames"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .expect("a frame count")
}

/// Sorted presentation times of a stream's packets as exact fractions of a second (num, den).
pub fn presentation_times(packets: &[ProbePacket], tb: (i64, i64)) -> Vec<(i128, i128)> {
    let mut v: Vec<(i128, i128)> = packets
        .iter()
        .map(|p| {
            (
                i128::from(p.pts.expect("pts")) * i128::from(tb.0),
                i128::from(tb.1),
            )
        })
        .collect();
    v.sort_by(|a, b| (a.0 * b.1).cmp(&(b.0 * a.1)));
    v
}

/// Seconds of an exact fraction.
pub fn secs(t: (i128, i128)) -> f64 {
    t.0 as f64 / t.1 as f64
}

/// Hash of an RGB picture (for frame identity checks).
pub fn hash_image(img: &image::RgbImage) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    img.as_raw().hash(&mut h);
    img.dimensions().hash(&mut h);
    h.finish()
}

/// Sets the display matrix of every video track's `tkhd` box in an MP4 to a rotation by a
/// multiple of 90°, as phone cameras write it.
pub fn set_mp4_rotation(path: &Path, degrees: i32) {
    let mut data = std::fs::read(path).unwrap();
    let (a, b, c, d): (i32, i32, i32, i32) = match degrees.rem_euclid(360) {
        0 => (1, 0, 0, 1),
        90 => (0, 1, -1, 0),
        180 => (-1, 0, 0, -1),
        270 => (0, -1, 1, 0),
        _ => panic!("multiples of 90 only"),
    };
    let matrix: [i32; 9] = [a << 16, b << 16, 0, c << 16, d << 16, 0, 0, 0, 1 << 30];
    let mut found = 0;
    let mut i = 4;
    while i + 4 <= data.len() {
        if &data[i..i + 4] == b"tkhd" {
            let version = data[i + 4];
            let off = i - 4 + if version == 1 { 60 } else { 48 };
            for (k, v) in matrix.iter().enumerate() {
                data[off + 4 * k..off + 4 * k + 4].copy_from_slice(&v.to_be_bytes());
            }
            found += 1;
            break; // the first track is the video track in files written by ffmpeg
        }
        i += 1;
    }
    assert_eq!(found, 1, "no tkhd box in {}", path.display());
    std::fs::write(path, data).unwrap();
}

/// `../shared/media/<rel>` when present (research footage for local checks only).
pub fn shared_media(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/media")
        .join(rel);
    p.exists().then_some(p)
}

/// Pearson's correlation of two series of the same length.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt().max(1e-12)
}
