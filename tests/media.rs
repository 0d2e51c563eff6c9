//! The media stage on real files: clips generated with the ffmpeg CLI, the bundled samples and,
//! when present, the local research clips. ffprobe is the independent reference.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use common::*;
use moodshift::media::color::{self, Chroma, Planes, Rect};
use moodshift::media::pipeline::TranscodeOptions;
use moodshift::media::{
    Edit, EncodeSettings, FrameProcessor, FrameReader, MediaError, PassThrough, Preset, Progress,
    VideoFrame, probe, transcode,
};

fn fast() -> TranscodeOptions<'static> {
    TranscodeOptions {
        settings: EncodeSettings {
            crf: 18.0,
            preset: Preset::Veryfast,
            faststart: true,
        },
        ..Default::default()
    }
}

fn is_mkv(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "mkv")
}

/// Transcodes `input` to `output` and checks, against ffprobe, that frame count, every frame's
/// presentation time and every audio packet (payload md5 and time) are kept.
fn check_transcode(input: &Path, output: &Path) {
    let info = probe(input).unwrap();
    let report = transcode(input, output, &PassThrough, &fast()).unwrap();
    assert_eq!(report.frames, info.frame_count(), "{}", input.display());
    assert_eq!(
        ffprobe_frame_count(input),
        info.frame_count(),
        "probe vs ffprobe"
    );
    assert_eq!(
        ffprobe_frame_count(output),
        info.frame_count(),
        "output frames"
    );

    let out_info = probe(output).unwrap();
    assert_eq!(
        (out_info.video.width, out_info.video.height),
        (info.video.width, info.video.height)
    );
    assert_eq!(
        out_info.video.rotation, info.video.rotation,
        "rotation kept"
    );
    assert_eq!(
        out_info.video.sample_aspect_ratio, info.video.sample_aspect_ratio,
        "SAR kept"
    );

    // Millisecond containers (Matroska) round times to 1 ms and may shift every stream by the
    // same amount to avoid negative timestamps; MP4/MOV to MP4/MOV must be exact.
    let lossy = is_mkv(input) || is_mkv(output);
    let (vin, vtb_in) = ffprobe_packets(input, "v", 0);
    let (vout, vtb_out) = ffprobe_packets(output, "v", 0);
    let tin = presentation_times(&vin, vtb_in);
    let tout = presentation_times(&vout, vtb_out);
    assert_eq!(tin.len(), tout.len());
    let shift = secs(tout[0]) - secs(tin[0]);
    if lossy {
        for (a, b) in tin.iter().zip(&tout) {
            let d = secs(*b) - secs(*a) - shift;
            assert!(
                d.abs() <= 0.0005 + 1e-9,
                "frame time {} vs {}",
                secs(*a),
                secs(*b)
            );
        }
    } else {
        for (a, b) in tin.iter().zip(&tout) {
            assert_eq!(
                a.0 * b.1,
                b.0 * a.1,
                "frame time {} vs {}",
                secs(*a),
                secs(*b)
            );
        }
    }

    assert_eq!(out_info.audio.len(), info.audio.len(), "audio streams");
    for i in 0..info.audio.len() {
        let (ain, atb_in) = ffprobe_packets(input, "a", i);
        let (aout, atb_out) = ffprobe_packets(output, "a", i);
        assert_eq!(ain.len(), aout.len(), "audio packet count");
        assert!(!ain.is_empty());
        let md5_in: Vec<_> = ain.iter().map(|p| &p.md5).collect();
        let md5_out: Vec<_> = aout.iter().map(|p| &p.md5).collect();
        assert_eq!(md5_in, md5_out, "audio payloads identical");
        for (a, b) in ain.iter().zip(&aout) {
            let ta = secs((
                i128::from(a.pts.unwrap()) * i128::from(atb_in.0),
                i128::from(atb_in.1),
            ));
            let tb = secs((
                i128::from(b.pts.unwrap()) * i128::from(atb_out.0),
                i128::from(atb_out.1),
            ));
            let tol = if lossy { 0.0005 + 1e-9 } else { 1e-9 };
            assert!(
                (tb - ta - shift).abs() <= tol,
                "audio time {ta} vs {tb} (shift {shift})"
            );
        }
    }
    if !lossy {
        assert_eq!(shift, 0.0);
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

#[test]
fn av_clip_to_mp4_mov_mkv() {
    let dir = tmp();
    let input = dir.path().join("av.mp4");
    make_av_clip(&input, 3);
    for ext in ["mp4", "mov", "mkv"] {
        check_transcode(&input, &dir.path().join(format!("out.{ext}")));
    }
}

#[test]
fn mov_and_mkv_inputs() {
    let dir = tmp();
    let mov = dir.path().join("in.mov");
    make_av_clip(&mov, 2);
    check_transcode(&mov, &dir.path().join("from_mov.mp4"));
    let mkv = dir.path().join("in.mkv");
    make_av_clip(&mkv, 2);
    check_transcode(&mkv, &dir.path().join("from_mkv.mkv"));
}

#[test]
fn clip_without_audio() {
    let dir = tmp();
    let input = dir.path().join("silent.mp4");
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=320x240:rate=30 -t 2 -c:v libx264 -preset veryfast {}",
        input.display()
    ));
    assert!(probe(&input).unwrap().audio.is_empty());
    check_transcode(&input, &dir.path().join("out.mp4"));
}

#[test]
fn odd_width_and_height() {
    let dir = tmp();
    let input = dir.path().join("odd.mp4");
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=322x242:rate=25 -f lavfi -i sine=frequency=300 -t 2 \
         -vf format=yuv444p,crop=321:241:0:0 -c:v libx264 -pix_fmt yuv444p -c:a aac {}",
        input.display()
    ));
    check_transcode(&input, &dir.path().join("out.mp4"));
    let out = probe(&dir.path().join("out.mp4")).unwrap();
    assert_eq!((out.video.width, out.video.height), (321, 241));
}

/// A 3 s variable-frame-rate clip: frame times 15, 40, 80, 135, 160, 200, 255, … ms (durations
/// of 25, 40 and 55 ms), with extra inputs and output options.
fn make_vfr_clip(path: &Path, inputs: &str, options: &str) {
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=320x240:rate=25 {inputs} -t 3 \
         -vf settb=1/1000,setpts=N*40+if(eq(mod(N\\,3)\\,0)\\,15\\,0) -fps_mode \
         passthrough -enc_time_base 1/1000 -c:v libx264 {options} {}",
        path.display()
    ));
}

#[test]
fn variable_frame_rate() {
    let dir = tmp();
    let mkv = dir.path().join("vfr.mkv");
    make_vfr_clip(&mkv, "-f lavfi -i sine=frequency=500", "-c:a aac");
    let info = probe(&mkv).unwrap();
    assert!(info.video.frames.is_variable_rate(), "the test clip is VFR");
    check_transcode(&mkv, &dir.path().join("out.mkv"));
    check_transcode(&mkv, &dir.path().join("out.mp4"));
    let out = probe(&dir.path().join("out.mp4")).unwrap();
    assert!(out.video.frames.is_variable_rate());
}

#[test]
fn rotation_metadata_is_reported_and_kept() {
    let dir = tmp();
    let input = dir.path().join("rot.mp4");
    make_av_clip(&input, 2);
    set_mp4_rotation(&input, 90);
    let info = probe(&input).unwrap();
    assert_eq!(info.video.rotation.abs(), 90.0, "display matrix read");
    check_transcode(&input, &dir.path().join("out.mp4"));
    check_transcode(&input, &dir.path().join("out.mov"));
}

#[test]
fn bundled_samples() {
    let dir = tmp();
    let carphone = moodshift::samples::carphone();
    let demo = moodshift::samples::demo_clip();
    assert_eq!(probe(&carphone).unwrap().frame_count(), 120);
    let demo_info = probe(&demo).unwrap();
    assert_eq!(demo_info.frame_count(), 120);
    assert_eq!(demo_info.audio.len(), 1, "the demo clip has an audio track");
    check_transcode(&carphone, &dir.path().join("carphone.mp4"));
    check_transcode(&demo, &dir.path().join("demo.mp4"));
    check_transcode(&demo, &dir.path().join("demo.mkv"));
}

#[test]
fn shared_media_clips_when_present() {
    let clips = [
        "talking/liveportrait_d12.mp4",
        "mead/W009_front_happy_level3_001.mp4",
    ];
    let present: Vec<PathBuf> = clips.iter().filter_map(|c| shared_media(c)).collect();
    if present.is_empty() {
        eprintln!("skipped: ../shared/media is absent");
        return;
    }
    let dir = tmp();
    for (i, clip) in present.iter().enumerate() {
        check_transcode(clip, &dir.path().join(format!("shared{i}.mp4")));
    }
}

/// Decodes every frame in order and returns (pts, hash) per frame.
fn sequential(path: &Path) -> Vec<(i64, u64)> {
    let mut reader = FrameReader::open(path).unwrap();
    let n = reader.info().frame_count();
    (0..n)
        .map(|i| {
            let f = reader.frame(i).unwrap();
            assert_eq!(f.index, i);
            (f.pts, hash_image(&f.image))
        })
        .collect()
}

/// Hashes of every frame as the ffmpeg CLI decodes the file sequentially (raw 4:2:0 planes,
/// no frame dropped or duplicated), converted to RGB with our converter: a reference that shares
/// no decoding or seeking code with `FrameReader`.
fn ffmpeg_sequential_hashes(path: &Path) -> Vec<u64> {
    let info = probe(path).unwrap();
    let (w, h) = (info.video.width as usize, info.video.height as usize);
    let out = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:v:0",
            "-fps_mode",
            "passthrough",
            "-f",
            "rawvideo",
        ])
        .args(["-pix_fmt", "yuv420p", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let (cw, ch) = Chroma::Yuv420.plane_size(w, h);
    let frame_bytes = w * h + 2 * cw * ch;
    assert_eq!(out.stdout.len() % frame_bytes, 0);
    out.stdout
        .chunks_exact(frame_bytes)
        .map(|f| {
            let (y, rest) = f.split_at(w * h);
            let (u, v) = rest.split_at(cw * ch);
            let mut rgb = vec![0u8; w * h * 3];
            let planes = Planes {
                data: [y, u, v],
                stride: [w, cw, cw],
            };
            color::yuv_to_rgb(&planes, Chroma::Yuv420, info.video.color, w, h, &mut rgb);
            hash_image(&image::RgbImage::from_raw(w as u32, h as u32, rgb).unwrap())
        })
        .collect()
}

fn check_seeking(path: &Path, probes: usize) {
    let reference = sequential(path);
    let info = probe(path).unwrap();
    assert_eq!(reference.len(), info.frame_count());
    let independent = ffmpeg_sequential_hashes(path);
    let ours: Vec<u64> = reference.iter().map(|r| r.1).collect();
    assert_eq!(
        ours, independent,
        "sequential decode equals the ffmpeg CLI's"
    );
    for (i, (pts, _)) in reference.iter().enumerate() {
        assert_eq!(
            *pts, info.video.frames.pts[i],
            "decoded pts matches the index"
        );
    }
    let n = reference.len();
    let mut order: Vec<usize> = vec![n - 1, 0, n / 2, n - 2, 1];
    let mut state = 0x2545_f491_u64;
    while order.len() < probes {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        order.push((state >> 33) as usize % n);
    }
    let mut reader = FrameReader::open(path).unwrap();
    for &i in &order {
        let f = reader.frame(i).unwrap();
        assert_eq!(f.pts, reference[i].0, "frame {i} pts");
        assert_eq!(hash_image(&f.image), reference[i].1, "frame {i} picture");
    }
    assert!(matches!(
        reader.frame(n),
        Err(MediaError::FrameOutOfRange { .. })
    ));
}

#[test]
fn seeking_is_frame_exact() {
    let dir = tmp();
    let gop = dir.path().join("gop.mp4");
    make_av_clip(&gop, 6);
    check_seeking(&gop, 60);
    check_seeking(&moodshift::samples::demo_clip(), 60);
    check_seeking(&moodshift::samples::carphone(), 60);
    let vfr = dir.path().join("vfr.mkv");
    make_vfr_clip(&vfr, "", "-g 20");
    check_seeking(&vfr, 60);
}

#[test]
fn output_equal_to_input_is_refused_and_input_untouched() {
    let dir = tmp();
    let input = dir.path().join("in.mp4");
    make_av_clip(&input, 1);
    let before = std::fs::read(&input).unwrap();
    let mut opts = fast();
    opts.overwrite = true;
    let err = transcode(&input, &input, &PassThrough, &opts).unwrap_err();
    assert!(
        err.to_string().contains("never overwrites its input"),
        "{err}"
    );
    let same = dir.path().join(".").join("in.mp4");
    assert!(transcode(&input, &same, &PassThrough, &opts).is_err());
    assert_eq!(std::fs::read(&input).unwrap(), before, "input unchanged");
    // An existing output is kept unless overwriting is asked for.
    let existing = dir.path().join("existing.mp4");
    std::fs::write(&existing, b"precious").unwrap();
    let err = transcode(&input, &existing, &PassThrough, &fast()).unwrap_err();
    assert!(err.to_string().contains("exists"), "{err}");
    assert_eq!(std::fs::read(&existing).unwrap(), b"precious");
    let err = transcode(&input, &dir.path().join("x.avi"), &PassThrough, &fast()).unwrap_err();
    assert!(
        err.to_string().contains("unsupported output container"),
        "{err}"
    );
}

#[test]
fn bad_inputs_give_clear_errors() {
    let dir = tmp();
    let good = dir.path().join("good.mp4");
    make_av_clip(&good, 2);
    let bytes = std::fs::read(&good).unwrap();

    let empty = dir.path().join("empty.mp4");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.path().join("notes.mp4");
    std::fs::write(&text, "this is not a video\n".repeat(100)).unwrap();
    // Without faststart the index (moov) is at the end: half a file has none.
    let plain = dir.path().join("plain.mp4");
    ffmpeg(&format!(
        "-i {} -c copy {}",
        good.display(),
        plain.display()
    ));
    let plain_bytes = std::fs::read(&plain).unwrap();
    let no_index = dir.path().join("no_index.mp4");
    std::fs::write(&no_index, &plain_bytes[..plain_bytes.len() / 2]).unwrap();
    // With the index in front, the data ends early.
    let cut = dir.path().join("cut.mp4");
    let faststart = dir.path().join("faststart.mp4");
    ffmpeg(&format!(
        "-i {} -c copy -movflags +faststart {}",
        good.display(),
        faststart.display()
    ));
    let fs_bytes = std::fs::read(&faststart).unwrap();
    std::fs::write(&cut, &fs_bytes[..fs_bytes.len() * 6 / 10]).unwrap();
    let audio_only = dir.path().join("tone.m4a");
    ffmpeg(&format!("-f lavfi -i sine -t 1 {}", audio_only.display()));
    let missing = dir.path().join("missing.mp4");
    assert!(!bytes.is_empty());

    let cases: [(&Path, &str); 6] = [
        (&empty, "empty"),
        (&text, "not a readable video file"),
        (&no_index, "not a readable video file"),
        (&cut, "truncated"),
        (&audio_only, "no video stream"),
        (&missing, "cannot read"),
    ];
    for (path, expected) in cases {
        let err = probe(path).unwrap_err().to_string();
        assert!(
            err.contains(expected),
            "{}: '{err}' lacks '{expected}'",
            path.display()
        );
        assert!(!err.contains('\n'), "one line: {err}");
        let out = dir.path().join("out.mp4");
        let err = transcode(path, &out, &PassThrough, &fast())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(expected),
            "transcode {}: {err}",
            path.display()
        );
        assert!(!out.exists(), "no output for a bad input");
        assert!(FrameReader::open(path).is_err());
    }
}

#[test]
fn cancel_leaves_no_output() {
    let dir = tmp();
    let input = dir.path().join("in.mp4");
    make_av_clip(&input, 4);
    let out = dir.path().join("out.mp4");
    let cancel = AtomicBool::new(false);
    let stop_at_ten = |p: Progress| {
        if p.done >= 10 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let opts = TranscodeOptions {
        cancel: Some(&cancel),
        progress: Some(&stop_at_ten),
        ..fast()
    };
    let err = transcode(&input, &out, &PassThrough, &opts).unwrap_err();
    assert!(matches!(err, MediaError::Cancelled), "{err}");
    assert!(!out.exists());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names,
        vec![std::ffi::OsString::from("in.mp4")],
        "no partial file left"
    );
}

fn lossless() -> TranscodeOptions<'static> {
    TranscodeOptions {
        settings: EncodeSettings {
            crf: 0.0,
            preset: Preset::Ultrafast,
            faststart: false,
        },
        ..Default::default()
    }
}

fn all_frames(path: &Path) -> Vec<VideoFrame> {
    let mut r = FrameReader::open(path).unwrap();
    let n = r.info().frame_count();
    (0..n).map(|i| r.frame(i).unwrap()).collect()
}

#[test]
fn unchanged_frames_keep_their_samples() {
    // With lossless x264 the output decodes to exactly the input pictures when nothing changed.
    let dir = tmp();
    let out = dir.path().join("out.mp4");
    let demo = moodshift::samples::demo_clip();
    transcode(&demo, &out, &PassThrough, &lossless()).unwrap();
    let a = all_frames(&demo);
    let b = all_frames(&out);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            hash_image(&x.image),
            hash_image(&y.image),
            "frame {}",
            x.index
        );
    }
}

struct RedSquare;

impl FrameProcessor for RedSquare {
    fn wants_frame(&self, index: usize) -> bool {
        index.is_multiple_of(2)
    }

    fn process(&self, frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        for y in 100..164 {
            for x in 200..264 {
                frame.image.put_pixel(x, y, image::Rgb([255, 0, 0]));
            }
        }
        Ok(Edit::Region(Rect {
            x0: 200,
            y0: 100,
            x1: 264,
            y1: 164,
        }))
    }
}

struct RewriteAll;

impl FrameProcessor for RewriteAll {
    fn process(&self, _frame: &mut VideoFrame) -> anyhow::Result<Edit> {
        Ok(Edit::Full)
    }
}

#[test]
fn edited_regions_change_and_the_rest_is_bit_exact() {
    let dir = tmp();
    let demo = moodshift::samples::demo_clip();
    let out = dir.path().join("square.mp4");
    transcode(&demo, &out, &RedSquare, &lossless()).unwrap();
    let a = all_frames(&demo);
    let b = all_frames(&out);
    for (x, y) in a.iter().zip(&b) {
        let inside = |px: u32, py: u32| (200..264).contains(&px) && (100..164).contains(&py);
        for (px, py, p) in y.image.enumerate_pixels() {
            let q = x.image.get_pixel(px, py);
            if x.index % 2 == 1 || !inside(px, py) {
                assert_eq!(p, q, "frame {} pixel {px},{py} must be untouched", x.index);
            } else {
                let d = |c: usize| (i32::from(p[c]) - i32::from([255u8, 0, 0][c])).abs();
                assert!(
                    d(0) <= 3 && d(1) <= 3 && d(2) <= 3,
                    "red at {px},{py}: {p:?}"
                );
            }
        }
    }
    // A full write-back only rounds: YUV ±1 gives at most 3 levels in RGB, wherever the source
    // colours lie inside the RGB cube. Where YUV → RGB clipped a channel (saturated edges), the
    // clipped colour is what gets written back, which moves that 2×2 chroma block further.
    let full = dir.path().join("full.mp4");
    transcode(&demo, &full, &RewriteAll, &lossless()).unwrap();
    let c = all_frames(&full);
    let (mut max, mut sum, mut count, mut clipped_blocks) = (0, 0u64, 0u64, 0usize);
    for (x, y) in a.iter().zip(&c) {
        let (w, h) = x.image.dimensions();
        for by in (0..h).step_by(2) {
            for bx in (0..w).step_by(2) {
                let block = [(bx, by), (bx + 1, by), (bx, by + 1), (bx + 1, by + 1)];
                let clipped = block.iter().any(|&(px, py)| {
                    x.image
                        .get_pixel(px, py)
                        .0
                        .iter()
                        .any(|&v| v == 0 || v == 255)
                });
                for &(px, py) in &block {
                    let (p, q) = (x.image.get_pixel(px, py), y.image.get_pixel(px, py));
                    for k in 0..3 {
                        let d = (i32::from(p[k]) - i32::from(q[k])).abs();
                        sum += d as u64;
                        count += 1;
                        if !clipped {
                            max = max.max(d);
                        }
                    }
                }
                clipped_blocks += usize::from(clipped);
            }
        }
    }
    let mean = sum as f64 / count as f64;
    assert!(max <= 3, "max round-trip error {max} in unclipped blocks");
    assert!(mean < 0.1, "mean round-trip error {mean}");
    eprintln!("full write-back: max {max} outside {clipped_blocks} clipped blocks, mean {mean:.4}");
}

fn ffprobe_colour(path: &Path) -> (String, String, String) {
    let out = std::process::Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-of", "json"])
        .args([
            "-show_entries",
            "stream=color_range,color_space,color_primaries",
        ])
        .arg(path)
        .output()
        .unwrap();
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &json["streams"][0];
    let field = |k: &str| s[k].as_str().unwrap_or("unknown").to_string();
    (
        field("color_range"),
        field("color_space"),
        field("color_primaries"),
    )
}

#[test]
fn colour_range_and_matrix_are_kept() {
    let dir = tmp();
    // Full-range (JPEG) 4:2:0 as phones and webcams write it.
    let full = dir.path().join("full.mp4");
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=320x240:rate=25 -t 1 -c:v libx264 -pix_fmt yuvj420p {}",
        full.display()
    ));
    assert_eq!(
        probe(&full).unwrap().video.color.range,
        moodshift::media::color::Range::Full
    );
    let out = dir.path().join("full_out.mp4");
    transcode(&full, &out, &PassThrough, &lossless()).unwrap();
    assert_eq!(ffprobe_colour(&out).0, "pc", "full range tagged");
    let (a, b) = (all_frames(&full), all_frames(&out));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            hash_image(&x.image),
            hash_image(&y.image),
            "frame {}",
            x.index
        );
    }
    // HD BT.709, limited range, tagged.
    let hd = dir.path().join("hd.mp4");
    ffmpeg(&format!(
        "-f lavfi -i testsrc2=size=1280x720:rate=25 -t 1 -c:v libx264 -preset ultrafast \
         -pix_fmt yuv420p -colorspace bt709 -color_primaries bt709 -color_trc bt709 \
         -color_range tv {}",
        hd.display()
    ));
    let info = probe(&hd).unwrap();
    assert_eq!(
        info.video.color.matrix,
        moodshift::media::color::Matrix::Bt709
    );
    assert!(info.video.color_tagged);
    let out = dir.path().join("hd_out.mkv");
    transcode(&hd, &out, &PassThrough, &fast()).unwrap();
    assert_eq!(
        ffprobe_colour(&out),
        ("tv".to_string(), "bt709".to_string(), "bt709".to_string())
    );
}
