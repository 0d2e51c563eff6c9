//! The edited video (issue 9): the face re-composited inside segments, everything else passed
//! through; on the bundled demo clip (a real face photo in motion, with AAC speech), tracked here.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use moodshift::appearance::clip::{AppearanceSettings, ProjectRenderer};
use moodshift::export::video::{AppearanceKind, ExportOptions, ExpressionEdit, export_project};
use moodshift::fit::Presence;
use moodshift::mapping::ModelSet;
use moodshift::media::FrameReader;
use moodshift::project::{Project, Segment, track_project};

/// `clip` copied into `dir` as NAME.mp4 with a tracked project NAME.ron beside it: (video,
/// project).
fn tracked_copy(dir: &Path, clip: &Path, name: &str) -> (PathBuf, PathBuf) {
    let video = dir.join(format!("{name}.mp4"));
    std::fs::copy(clip, &video).unwrap();
    let path = dir.join(format!("{name}.ron"));
    Project::new(&video, &path, Default::default())
        .unwrap()
        .save(&path)
        .unwrap();
    track_project(&path, &|_, _| {}, &AtomicBool::new(false)).unwrap();
    (video, path)
}

/// A tracked copy of `clip` in `dir` with one segment over the whole clip from `source` to
/// `target`, exported to `out.mp4` (with the strength calibration when `calibrate`): (video,
/// project, output).
fn exported_whole(
    dir: &Path,
    clip: &Path,
    source: &str,
    target: &str,
    calibrate: bool,
) -> (PathBuf, PathBuf, PathBuf) {
    let (video, path) = tracked_copy(dir, clip, "clip");
    let mut project = Project::load(&path).unwrap();
    let frames = project.video.frames;
    project
        .segments
        .push(Segment::new(0, frames, target).from_source(source));
    project.save(&path).unwrap();
    let out = dir.join("out.mp4");
    let options = ExportOptions {
        calibrate,
        ..options()
    };
    export_project(&path, &out, ModelSet::bundled(), &options).unwrap();
    (video, path, out)
}

/// A tracked project of the demo clip in a fresh folder, with one neutral → sad segment (frames
/// 30–100, 5-frame eases).
fn tracked_demo(dir: &Path) -> PathBuf {
    let (_, path) = tracked_copy(dir, &moodshift::samples::demo_clip(), "demo");
    let mut p = Project::load(&path).unwrap();
    p.segments.push(Segment {
        start: 30,
        end: 100,
        expression: "sad".into(),
        intensity: 1.0,
        ease_in: 5,
        ease_out: 5,
        source: Some("neutral".into()),
    });
    p.save(&path).unwrap();
    path
}

fn options() -> ExportOptions<'static> {
    ExportOptions {
        settings: Default::default(),
        appearance: AppearanceKind::Warp,
        overwrite: false,
        cancel: None,
        progress: None,
        calibrate: false,
    }
}

#[test]
fn export_keeps_frames_timestamps_and_audio_and_edits_only_the_segment() {
    let dir = tempfile::tempdir().unwrap();
    let project = tracked_demo(dir.path());
    let out = dir.path().join("out.mp4");
    let report = export_project(&project, &out, ModelSet::bundled(), &options()).unwrap();
    let source = dir.path().join("demo.mp4");
    assert_eq!(report.transcode.frames, 120);
    assert_eq!(report.edited, 70, "every frame of the segment has a face");
    assert!(report.transformed_now);
    assert_eq!(common::ffprobe_frame_count(&out), 120);
    // Audio packets copied bit for bit, video timestamps kept.
    let (a_out, _) = common::ffprobe_packets(&out, "a", 0);
    let (a_in, _) = common::ffprobe_packets(&source, "a", 0);
    assert!(!a_in.is_empty());
    let hashes = |p: &[common::ProbePacket]| p.iter().map(|x| x.md5.clone()).collect::<Vec<_>>();
    assert_eq!(hashes(&a_out), hashes(&a_in));
    let (v_out, tb_out) = common::ffprobe_packets(&out, "v", 0);
    let (v_in, tb_in) = common::ffprobe_packets(&source, "v", 0);
    assert_eq!(
        common::presentation_times(&v_out, tb_out)
            .iter()
            .map(|&t| common::secs(t))
            .collect::<Vec<_>>(),
        common::presentation_times(&v_in, tb_in)
            .iter()
            .map(|&t| common::secs(t))
            .collect::<Vec<_>>()
    );
    // The cache was written into the project; a second export reuses it.
    let again = export_project(
        &project,
        &dir.path().join("again.mp4"),
        ModelSet::bundled(),
        &options(),
    )
    .unwrap();
    assert!(!again.transformed_now);
    // The source is never overwritten.
    assert_eq!(
        std::fs::read(&source).unwrap(),
        std::fs::read(moodshift::samples::demo_clip()).unwrap()
    );
}

#[test]
fn pixels_outside_the_blend_region_and_frames_outside_segments_or_without_a_face_are_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = tracked_demo(dir.path());
    let mut project = Project::load(&path).unwrap();
    // No face in frames 60–69: they must pass through.
    for f in &mut project.performance.as_mut().unwrap().frames[60..70] {
        f.presence = Presence::Absent;
        f.weights.clear();
        f.pose = None;
    }
    moodshift::transform::ensure_transformed(&mut project, ModelSet::bundled()).unwrap();
    project.save(&path).unwrap();
    let mut renderer = ProjectRenderer::open(&path, &AppearanceSettings::default()).unwrap();
    let edit = ExpressionEdit::new(&project, &mut renderer, AppearanceKind::Warp).unwrap();
    use moodshift::media::pipeline::FrameProcessor;
    assert!(!edit.wants_frame(10), "before the segment");
    assert!(!edit.wants_frame(65), "no face");
    assert!(!edit.wants_frame(110), "after the segment");
    assert!(edit.wants_frame(45));
    assert_eq!(edit.edited_frames(), 60);
    let mut reader = FrameReader::open(&dir.path().join("demo.mp4")).unwrap();
    let mut untouched = reader.frame(65).unwrap().image;
    let before = untouched.clone();
    assert!(edit.compose(65, &mut untouched).is_none());
    assert_eq!(untouched, before);
    for n in [35, 50, 80] {
        let original = reader.frame(n).unwrap().image;
        let mut edited = original.clone();
        let c = edit.compose(n, &mut edited).expect("an edited frame");
        let (w, h) = original.dimensions();
        let mut changed_inside = 0usize;
        for y in 0..h as usize {
            for x in 0..w as usize {
                let (a, b) = (
                    original.get_pixel(x as u32, y as u32),
                    edited.get_pixel(x as u32, y as u32),
                );
                let inside_rect =
                    (c.rect.x0..c.rect.x1).contains(&x) && (c.rect.y0..c.rect.y1).contains(&y);
                let in_region = inside_rect
                    && c.region[(y - c.rect.y0) * (c.rect.x1 - c.rect.x0) + (x - c.rect.x0)];
                if !in_region {
                    assert_eq!(
                        a, b,
                        "frame {n}: pixel ({x}, {y}) outside the blend region changed"
                    );
                } else if a != b {
                    changed_inside += 1;
                }
            }
        }
        assert!(
            changed_inside > 500,
            "frame {n}: the face changed ({changed_inside} pixels)"
        );
        // The rectangle is the face's, not the frame's.
        assert!((c.rect.x1 - c.rect.x0) * (c.rect.y1 - c.rect.y0) < (w * h) as usize / 2);
    }
}

#[test]
fn preview_of_a_frame_is_the_exported_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
    let mut project = Project::load(&path).unwrap();
    project
        .segments
        .push(Segment::new(10, 50, "happy").from_source("neutral"));
    let mut auto = Segment::new(70, 110, "sad");
    auto.ease_in = 6;
    auto.intensity = 0.7;
    project.segments.push(auto);
    let models = ModelSet::bundled();
    let mut preview =
        moodshift::export::preview::Preview::open(&project, &path, AppearanceKind::Warp).unwrap();
    // The export's view of the same timeline, computed for the whole clip.
    let mut exported = project.clone();
    moodshift::transform::ensure_transformed(&mut exported, models).unwrap();
    let curves = exported.transformed.clone().unwrap();
    let mut renderer =
        ProjectRenderer::new(&exported, &path, &AppearanceSettings::default()).unwrap();
    let edit = ExpressionEdit::new(&exported, &mut renderer, AppearanceKind::Warp).unwrap();
    let mut reader = FrameReader::open(&moodshift::samples::carphone()).unwrap();
    // Out of order, as a user scrubs: segment borders, eases, outside segments.
    for n in [75, 10, 49, 50, 0, 119, 30, 70, 76, 109, 110] {
        let frame = preview.frame(&project, models, n).unwrap();
        let weights = frame.weights.clone().unwrap();
        assert_eq!(weights, curves.frames[n], "frame {n}: weights");
        let mut expected = reader.frame(n).unwrap().image;
        assert_eq!(frame.source, expected, "frame {n}: decoded picture");
        let changed = edit.compose(n, &mut expected).is_some();
        assert_eq!(frame.edited, changed, "frame {n}: edited");
        assert_eq!(frame.edited, project.segments.iter().any(|s| s.contains(n)));
        assert!(frame.result == expected, "frame {n}: composite differs");
        assert!(frame.target_mesh.is_some() && frame.tracked_mesh.is_some());
    }
    // Frames seen before come from the cache, identical to a fresh decode.
    for n in [10, 75, 10] {
        let again = preview.frame(&project, models, n).unwrap();
        assert!(
            again.source == reader.frame(n).unwrap().image,
            "frame {n} from the cache"
        );
    }
    // The preview follows an edit of the timeline without reopening.
    project.segments[0].intensity = 0.0;
    let frame = preview.frame(&project, models, 30).unwrap();
    assert!(!frame.edited);
    assert!(frame.result == frame.source);
}

/// Area of the closed polygon `ids` of `points` (image pixels).
fn loop_area(points: &[[f32; 3]], ids: &[usize]) -> f32 {
    let p: Vec<[f32; 2]> = ids.iter().map(|&i| [points[i][0], points[i][1]]).collect();
    moodshift::composite::mouth::polygon_area(&p)
}

/// Mean colour inside the closed polygon `ids` of `points`.
fn loop_colour(image: &image::RgbImage, points: &[[f32; 3]], ids: &[usize]) -> [f32; 3] {
    use moodshift::composite::mouth::inside;
    let p: Vec<[f32; 2]> = ids.iter().map(|&i| [points[i][0], points[i][1]]).collect();
    let (mut sum, mut n) = ([0.0f32; 3], 0.0f32);
    for (x, y, px) in image.enumerate_pixels() {
        if inside([x as f32 + 0.5, y as f32 + 0.5], &p) {
            for (s, v) in sum.iter_mut().zip(px.0) {
                *s += f32::from(v);
            }
            n += 1.0;
        }
    }
    sum.map(|s| s / n.max(1.0))
}

/// A clip copied and tracked in `dir`, with the export's compositor for it.
struct TrackedClip {
    video: PathBuf,
    path: PathBuf,
    project: Project,
    compositor: moodshift::composite::FaceCompositor,
}

impl TrackedClip {
    /// The d20 talking clip from `../shared/media`; none without it.
    fn d20(dir: &Path) -> Option<Self> {
        Some(Self::open(
            dir,
            &common::shared_media("talking/liveportrait_d20.mp4")?,
            "d20",
        ))
    }

    fn open(dir: &Path, clip: &Path, name: &str) -> Self {
        let (video, path) = tracked_copy(dir, clip, name);
        let project = Project::load(&path).unwrap();
        let mut renderer = ProjectRenderer::open(&path, &AppearanceSettings::default()).unwrap();
        let perf = project.performance.as_ref().unwrap();
        let compositor =
            moodshift::export::video::compositor_for(perf, &mut renderer, AppearanceKind::Warp)
                .unwrap();
        TrackedClip {
            video,
            path,
            project,
            compositor,
        }
    }

    fn perf(&self) -> &moodshift::project::Performance {
        self.project.performance.as_ref().unwrap()
    }
}

#[test]
fn a_mouth_opened_beyond_the_source_shows_an_interior_from_the_clip_without_flicker() {
    use moodshift::composite::mouth::{inner_lip_loop, outer_lip_loop};
    use moodshift::export::video::compositor_for;
    use moodshift::face::rig;
    use moodshift::track::{FaceTracker, TrackerSettings};
    let dir = tempfile::tempdir().unwrap();
    let Some(d20) = TrackedClip::d20(dir.path()) else {
        eprintln!("skipped: ../shared/media is absent");
        return;
    };
    let (video, path, perf, compositor) = (&d20.video, &d20.path, d20.perf(), &d20.compositor);
    let donors = compositor.mouths().donors().len();
    eprintln!("mouth bank: {donors} donors");
    assert!(donors >= 3, "a talking clip opens its mouth often");
    let own_only = {
        let mut r = ProjectRenderer::open(path, &AppearanceSettings::default()).unwrap();
        compositor_for(perf, &mut r, AppearanceKind::Warp)
            .unwrap()
            .with_mouths(Default::default())
    };
    let jaw = rig::index("jawOpen").unwrap();
    let mut tracker = FaceTracker::new(TrackerSettings::default()).unwrap();
    let mut reader = FrameReader::open(video).unwrap();
    let lips = inner_lip_loop();
    let outer = outer_lip_loop();
    let (mut with_bank, mut without, mut frames) = (0.0f32, 0.0f32, 0usize);
    let (mut out_colours, mut src_colours, mut own_colours) = (Vec::new(), Vec::new(), Vec::new());
    let (mut inner_out, mut inner_own, mut inner_src) = (Vec::new(), Vec::new(), Vec::new());
    for n in 0..perf.frames.len() {
        let f = &perf.frames[n];
        let Some(pose) = f.pose.as_ref() else {
            continue;
        };
        // The target opens the jaw 0.3 beyond the source (lips apart: mouthClose left as is).
        let mut target = f.weights.clone();
        target[jaw] = (target[jaw] + 0.3).min(1.0);
        let source_mesh = compositor.project(pose, &f.weights);
        let target_mesh = compositor.project(pose, &target);
        let wanted = loop_area(&target_mesh, &lips);
        let original = reader.frame(n).unwrap().image;
        let mut out = original.clone();
        compositor
            .compose(&mut out, pose, &f.weights, &target, f.irises_px.as_ref())
            .unwrap();
        out_colours.push(loop_colour(&out, &target_mesh, &outer));
        src_colours.push(loop_colour(&original, &source_mesh, &outer));
        inner_out.push(loop_colour(&out, &target_mesh, &lips));
        inner_src.push(loop_colour(&original, &source_mesh, &lips));
        let mut plain = original.clone();
        own_only
            .compose(&mut plain, pose, &f.weights, &target, f.irises_px.as_ref())
            .unwrap();
        own_colours.push(loop_colour(&plain, &target_mesh, &outer));
        inner_own.push(loop_colour(&plain, &target_mesh, &lips));
        if n % 7 != 0 || wanted < 1.3 * loop_area(&source_mesh, &lips) {
            continue;
        }
        let seen = |image: &image::RgbImage, tracker: &mut FaceTracker| {
            let face = tracker.track(image).unwrap().expect("the face is found");
            loop_area(&face.points, &lips)
        };
        with_bank += seen(&out, &mut tracker) / wanted;
        without += seen(&plain, &mut tracker) / wanted;
        frames += 1;
    }
    let (with_bank, without) = (with_bank / frames as f32, without / frames as f32);
    eprintln!(
        "{frames} frames opened beyond the source: re-tracked inner-lip area {:.0} % of the \
         target's with the mouth bank, {:.0} % with the source's own interior",
        100.0 * with_bank,
        100.0 * without
    );
    assert!(frames >= 10);
    assert!(with_bank >= 0.7, "{with_bank}");
    // No interior switch flicker (issue 18): the interior's colour changes from frame to frame
    // no more than the source's own interior does. The source's own interior warped into the
    // same contour (which never switches) is reported beside it, and the whole mouth region
    // beside the source's: a mouth held open moves more than the source's (docs/COMPOSITE.md).
    let jitter = |c: &[[f32; 3]]| {
        c.windows(2)
            .map(|w| (0..3).map(|k| (w[1][k] - w[0][k]).abs()).sum::<f32>() / 3.0)
            .sum::<f32>()
            / (c.len() - 1) as f32
    };
    eprintln!(
        "mouth region colour change per frame: output {:.2}, own interior only {:.2}, source {:.2}",
        jitter(&out_colours),
        jitter(&own_colours),
        jitter(&src_colours)
    );
    let (bank_jitter, own_jitter, src_jitter) =
        (jitter(&inner_out), jitter(&inner_own), jitter(&inner_src));
    eprintln!(
        "interior colour change per frame: output {bank_jitter:.2}, own interior only \
         {own_jitter:.2}, source {src_jitter:.2}"
    );
    assert!(bank_jitter <= src_jitter, "{bank_jitter} vs {src_jitter}");
}

/// The happy edit's mouth over `weights`: corners up, the upper lip raised over the upper teeth.
fn smiling(weights: &[f32]) -> Vec<f32> {
    let mut target = weights.to_vec();
    for (name, add) in [
        ("mouthSmileLeft", 0.6),
        ("mouthSmileRight", 0.6),
        ("mouthUpperUpLeft", 0.3),
        ("mouthUpperUpRight", 0.3),
    ] {
        let k = moodshift::face::rig::index(name).unwrap();
        target[k] = (target[k] + add).min(1.0);
    }
    target
}

/// A smile whose lips barely part (a slit of a pixel or two between them, as most of d20's
/// closed-lip happy frames draw) shows the lips' meeting line there, not the synthesised teeth
/// falling on single pixels: a dotted white line along the lips (measured 24 specks in 653 slit
/// columns before, 0 after; skipped without `../shared/media`).
#[test]
fn a_smiles_slit_between_the_lips_shows_no_dotted_line() {
    use moodshift::composite::mouth::{inner_lip_loop, inside};
    let dir = tempfile::tempdir().unwrap();
    let Some(d20) = TrackedClip::d20(dir.path()) else {
        eprintln!("skipped: ../shared/media is absent");
        return;
    };
    let (video, perf, compositor) = (&d20.video, d20.perf(), &d20.compositor);
    let mut reader = FrameReader::open(video).unwrap();
    let lips = inner_lip_loop();
    let lum =
        |p: [u8; 3]| 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]);
    let (mut columns, mut specks) = (0usize, 0usize);
    for n in (0..perf.frames.len()).step_by(3) {
        let f = &perf.frames[n];
        let Some(pose) = f.pose.as_ref() else {
            continue;
        };
        let target = smiling(&f.weights);
        let mouth: Vec<[f32; 2]> = {
            let mesh = compositor.project(pose, &target);
            lips.iter().map(|&i| [mesh[i][0], mesh[i][1]]).collect()
        };
        let mut out = reader.frame(n).unwrap().image;
        compositor
            .compose(&mut out, pose, &f.weights, &target, f.irises_px.as_ref())
            .unwrap();
        let (x0, x1) = mouth
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), q| (a.min(q[0]), b.max(q[0])));
        // The brightest pixel of each slit column (at most 3 pixels tall).
        let slit: Vec<Option<f32>> = (x0.floor() as u32..=x1.ceil() as u32)
            .map(|x| {
                let column: Vec<u32> = (0..out.height())
                    .filter(|&y| inside([x as f32 + 0.5, y as f32 + 0.5], &mouth))
                    .collect();
                (!column.is_empty() && column.len() <= 3).then(|| {
                    column
                        .iter()
                        .map(|&y| lum(out.get_pixel(x, y).0))
                        .fold(f32::MIN, f32::max)
                })
            })
            .collect();
        // A speck: a slit column 30 levels brighter than the mean of the slit columns two
        // pixels either side of it.
        for i in 2..slit.len().saturating_sub(2) {
            if let (Some(l), Some(a), Some(b)) = (slit[i], slit[i - 2], slit[i + 2]) {
                columns += 1;
                if l - 0.5 * (a + b) > 30.0 {
                    specks += 1;
                }
            }
        }
    }
    eprintln!("{columns} columns of slits between the lips, {specks} bright specks");
    assert!(
        columns >= 200,
        "the smile parts the lips by a slit on many frames"
    );
    assert!(specks * 100 <= columns, "{specks} specks of {columns}");
}

/// A smile on a small mouth (the bundled carphone clip, 14 px between the inner-lip corners)
/// spreads the frame's own teeth over the widened mouth rather than keeping them at their size:
/// carried one column to one column along the smile's curve, its 2-pixel teeth row broke into
/// dark specks between bright ones — brown, broken-looking teeth in the demo. The smile may show
/// no more dark specks among its teeth than the source's own mouths.
#[test]
fn a_small_mouths_smile_shows_its_teeth_without_dark_specks() {
    use moodshift::composite::mouth::{inner_lip_loop, inside};
    let dir = tempfile::tempdir().unwrap();
    let clip = TrackedClip::open(dir.path(), &moodshift::samples::carphone(), "carphone");
    let (perf, compositor) = (clip.perf(), &clip.compositor);
    let mut reader = FrameReader::open(&clip.video).unwrap();
    let lips = inner_lip_loop();
    let lum = |p: &image::Rgb<u8>| {
        0.299 * f32::from(p.0[0]) + 0.587 * f32::from(p.0[1]) + 0.114 * f32::from(p.0[2])
    };
    // A dark speck: a pixel inside the mouth darker than 0.7 of the brightest pixel within two
    // on either side of it along its row, both of them bright (teeth, over 80).
    let specks = |img: &image::RgbImage, mouth: &[[f32; 2]]| {
        let mut n = 0;
        for y in 0..img.height() {
            for x in 2..img.width().saturating_sub(2) {
                if !inside([x as f32 + 0.5, y as f32 + 0.5], mouth) {
                    continue;
                }
                let l = lum(img.get_pixel(x, y));
                let left = lum(img.get_pixel(x - 1, y)).max(lum(img.get_pixel(x - 2, y)));
                let right = lum(img.get_pixel(x + 1, y)).max(lum(img.get_pixel(x + 2, y)));
                if left > 80.0 && right > 80.0 && l < 0.7 * left.min(right) {
                    n += 1;
                }
            }
        }
        n
    };
    let (mut source_specks, mut edit_specks) = (0usize, 0usize);
    for n in (0..perf.frames.len()).step_by(2) {
        let f = &perf.frames[n];
        let Some(pose) = f.pose.as_ref() else {
            continue;
        };
        let target = smiling(&f.weights);
        let contour = |w: &[f32]| -> Vec<[f32; 2]> {
            let mesh = compositor.project(pose, w);
            lips.iter().map(|&i| [mesh[i][0], mesh[i][1]]).collect()
        };
        let source = reader.frame(n).unwrap().image;
        let mut out = source.clone();
        compositor
            .compose(&mut out, pose, &f.weights, &target, f.irises_px.as_ref())
            .unwrap();
        source_specks += specks(&source, &contour(&f.weights));
        edit_specks += specks(&out, &contour(&target));
    }
    eprintln!("dark specks among the teeth: source {source_specks}, smile {edit_specks}");
    // Measured: the source's own mouths 30, the smile 22; 59 with the teeth kept at their size.
    assert!(
        edit_specks <= source_specks,
        "{edit_specks} specks against the source's {source_specks}"
    );
}

/// Re-tracked inner-lip gap (centres 13–14) over the interocular distance (eye corners 33–263).
fn relative_gap(points: &[[f32; 3]]) -> f32 {
    let d = |a: usize, b: usize| {
        ((points[a][0] - points[b][0]).powi(2) + (points[a][1] - points[b][1]).powi(2)).sqrt()
    };
    d(13, 14) / d(33, 263).max(1.0)
}

/// Re-tracked lid aperture: the mean of both eyes' upper-to-lower lid mid-points (159–145,
/// 386–374) over the interocular distance.
fn lid_aperture(points: &[[f32; 3]]) -> f32 {
    let d = |a: usize, b: usize| {
        ((points[a][0] - points[b][0]).powi(2) + (points[a][1] - points[b][1]).powi(2)).sqrt()
    };
    0.5 * (d(159, 145) + d(386, 374)) / d(33, 263).max(1.0)
}

/// Issue 18's mouth acceptance (and its blinks) on the dev talking clips (skipped without `../shared/media`),
/// through the real export (neutral → surprised, which opens the jaw): the output re-tracked by
/// our tracker against the input re-tracked the same way.
#[test]
fn exported_talking_clips_keep_their_closures_and_open_where_the_target_opens() {
    use moodshift::composite::mouth::{inner_lip_loop, outer_lip_loop};
    use moodshift::export::video::compositor_for;
    use moodshift::track::{FaceTracker, TrackerSettings};
    const TOUCH: f32 = 0.01;
    let mut failures: Vec<String> = Vec::new();
    let mut closures = (0usize, 0usize);
    let mut blinks_total = (0usize, 0usize);
    for clip in [
        "talking/liveportrait_d20.mp4",
        "mead/W009_front_neutral_level1_001.mp4",
    ] {
        let Some(clip) = common::shared_media(clip) else {
            eprintln!("skipped: ../shared/media is absent");
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let (video, path, out) = exported_whole(dir.path(), &clip, "neutral", "surprised", false);
        let project = Project::load(&path).unwrap();
        let perf = project.performance.as_ref().unwrap();
        let targets = &project.transformed.as_ref().unwrap().frames;
        let mut renderer = ProjectRenderer::open(&path, &AppearanceSettings::default()).unwrap();
        let compositor = compositor_for(perf, &mut renderer, AppearanceKind::Warp).unwrap();
        let (mut input, mut output) = (
            FrameReader::open(&video).unwrap(),
            FrameReader::open(&out).unwrap(),
        );
        let settings = TrackerSettings::default();
        let (mut in_tracker, mut out_tracker) = (
            FaceTracker::new(settings).unwrap(),
            FaceTracker::new(settings).unwrap(),
        );
        let (lips, outer) = (inner_lip_loop(), outer_lip_loop());
        let (mut gaps_in, mut gaps_out) = (Vec::new(), Vec::new());
        let (mut lids_in, mut lids_out, mut lids_wanted) = (Vec::new(), Vec::new(), Vec::new());
        let (mut colours_in, mut colours_out) = (Vec::new(), Vec::new());
        let (mut opened, mut opened_seen) = (0usize, 0.0f32);
        let (mut interior_in, mut interior_out) = (Vec::new(), Vec::new());
        for (n, (f, target)) in perf.frames.iter().zip(targets).enumerate() {
            let (a, b) = (
                input.frame(n).unwrap().image,
                output.frame(n).unwrap().image,
            );
            let (Some(pose), Some(seen_in), Some(seen_out)) = (
                f.pose.as_ref(),
                in_tracker.track(&a).unwrap(),
                out_tracker.track(&b).unwrap(),
            ) else {
                continue;
            };
            gaps_in.push(relative_gap(&seen_in.points));
            gaps_out.push(relative_gap(&seen_out.points));
            lids_in.push(lid_aperture(&seen_in.points));
            lids_out.push(lid_aperture(&seen_out.points));
            let source_mesh = compositor.project(pose, &f.weights);
            let target_mesh = compositor.project(pose, target);
            lids_wanted.push(lid_aperture(&target_mesh) - lid_aperture(&source_mesh));
            colours_in.push(loop_colour(&a, &source_mesh, &outer));
            colours_out.push(loop_colour(&b, &target_mesh, &outer));
            interior_in.push(loop_colour(&a, &source_mesh, &lips));
            interior_out.push(loop_colour(&b, &target_mesh, &lips));
            // Frames whose target parts the lips (at least 5 % of the interocular distance, 3 mm,
            // at the centre: below that the lip term holds a closure and the corners' slit shows
            // the source's lip line) by 1.3 times the source's opening or more.
            let wanted = loop_area(&target_mesh, &lips);
            if wanted >= 1.3 * loop_area(&source_mesh, &lips) && relative_gap(&target_mesh) >= 0.05
            {
                opened += 1;
                opened_seen += loop_area(&seen_out.points, &lips) / wanted;
            }
        }
        let name = clip.file_name().unwrap().to_string_lossy();
        // Closures: frames whose re-tracked lips touch (a gap of at most 1 % of the
        // interocular distance, 0.6 mm) in the input, and whether they do in the output.
        let touching: Vec<usize> = (0..gaps_in.len())
            .filter(|&i| gaps_in[i] <= TOUCH)
            .collect();
        let kept = touching.iter().filter(|&&i| gaps_out[i] <= TOUCH).count();
        closures.0 += touching.len();
        closures.1 += kept;
        // Blinks: frames whose input lids are at most 40 % of the clip's median aperture; the
        // output's must be as closed (surprised widens the eyes everywhere else).
        let mut sorted = lids_in.clone();
        sorted.sort_by(f32::total_cmp);
        let shut = 0.4 * sorted[sorted.len() / 2];
        let blinks: Vec<usize> = (0..lids_in.len()).filter(|&i| lids_in[i] <= shut).collect();
        let blinks_kept = blinks.iter().filter(|&&i| lids_out[i] <= shut).count();
        blinks_total.0 += blinks.len();
        blinks_total.1 += blinks_kept;
        // Widened lids: over the open-eye frames, the re-tracked aperture's change against the
        // target mesh's.
        let open: Vec<usize> = (0..lids_in.len()).filter(|&i| lids_in[i] > shut).collect();
        let seen: f32 = open.iter().map(|&i| lids_out[i] - lids_in[i]).sum();
        let wanted: f32 = open.iter().map(|&i| lids_wanted[i]).sum();
        eprintln!(
            "{name}: eyes shut in {} frames, still shut in {blinks_kept}; lids widened by \
             {:.4} of the target mesh's {:.4} (× interocular distance, mean of {} open frames)",
            blinks.len(),
            seen / open.len() as f32,
            wanted / open.len() as f32,
            open.len()
        );
        // Issue 18 asks 70 %; the tracker reads 70 % (d20) and 78 % (W009) of the mesh's
        // widening now that the white's shade is stretched between the new lids around the
        // iris kept in place (before: 60 % and 72 %, the uncovered rows alone stretched, which
        // drew a light streak under the raised lashes). This guards what it does
        // (docs/COMPOSITE.md).
        if seen < 0.6 * wanted {
            failures.push(format!("{name}: lids widened by {seen} of {wanted}"));
        }
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let r = common::pearson(&wide(&gaps_in), &wide(&gaps_out));
        let jitter = |c: &[[f32; 3]]| {
            c.windows(2)
                .map(|w| (0..3).map(|k| (w[1][k] - w[0][k]).abs()).sum::<f32>() / 3.0)
                .sum::<f32>()
                / (c.len() - 1) as f32
        };
        let (jitter_in, jitter_out) = (jitter(&colours_in), jitter(&colours_out));
        let (inner_in, inner_out) = (jitter(&interior_in), jitter(&interior_out));
        let opened_seen = opened_seen / opened.max(1) as f32;
        eprintln!(
            "{name}: lips touching in {} frames, still touching in {kept}; opening r {r:.3}; \
             {opened} frames opened ≥ 1.3× the source, re-tracked area {:.0} % of the target's; \
             colour change per frame: interior {inner_out:.2} (source {inner_in:.2}), whole \
             mouth region {jitter_out:.2} (source {jitter_in:.2})",
            touching.len(),
            100.0 * opened_seen
        );
        failures.extend(
            [
                (r < 0.9).then(|| format!("{name}: opening r {r}")),
                (opened < 10 || opened_seen < 0.7)
                    .then(|| format!("{name}: {opened} frames opened, {opened_seen} seen")),
                (inner_out > inner_in)
                    .then(|| format!("{name}: interior colour change {inner_out} vs {inner_in}")),
            ]
            .into_iter()
            .flatten(),
        );
    }
    let (touching, kept) = closures;
    assert!(
        touching >= 20,
        "the clips close their lips in {touching} frames"
    );
    if kept * 100 < touching * 95 {
        failures.push(format!("{kept} of {touching} closures kept"));
    }
    let (shut, kept) = blinks_total;
    assert!(shut >= 2, "the clips blink in {shut} frames");
    if kept < shut {
        failures.push(format!("{kept} of {shut} blinks kept"));
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Issue 19's "removing an expression" on W009's posed happy and angry clips (skipped without
/// `../shared/media`): the held expression is not absorbed into the estimated neutral, so an edit
/// to neutral takes it away — MediaPipe's blendshape network on the re-tracked output reads the
/// smile down by at least 0.25 (measured 0.45 → 0.06 here, 0.12 through `moodshift transform`
/// with its 0.3 s eases; 0.45 → 0.25 when the identity rounds did not hold the expression), the
/// raised upper lip down by at least 0.25 (the strength calibration takes the posed smile's
/// AU 10 away; −0.02 without it, −0.35 with it through `moodshift transform`) and the lowered
/// brows up by at least 0.1 (0.22 → 0.06; no change before).
#[test]
fn an_edit_to_neutral_takes_away_a_held_expression() {
    use moodshift::export::readback::{VideoReading, check};
    use moodshift::face::blendshapes::BlendshapeNet;
    let net = BlendshapeNet::load().unwrap();
    for (clip, source, drops) in [
        (
            "mead/W009_front_happy_level3_001.mp4",
            "happy",
            &[("mouthSmile", 0.25), ("mouthUpperUp", 0.25)][..],
        ),
        (
            "mead/W009_front_angry_level3_001.mp4",
            "angry",
            &[("browDown", 0.1)][..],
        ),
    ] {
        let Some(clip) = common::shared_media(clip) else {
            eprintln!("skipped: ../shared/media is absent");
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let (video, path, out) = exported_whole(dir.path(), &clip, source, "neutral", true);
        let never = AtomicBool::new(false);
        let input = VideoReading::of(&video, &net, &|_, _| {}, &never).unwrap();
        let output = VideoReading::of(&out, &net, &|_, _| {}, &never).unwrap();
        let project = Project::load(&path).unwrap();
        let frames = project.video.frames;
        let span = &check(&input, &output, Some(&project))[0];
        assert!(span.frames_read >= frames * 9 / 10, "{}", span.frames_read);
        for &(cue, drop) in drops {
            let c = span.cues.iter().find(|c| c.cue == cue).unwrap();
            eprintln!("{source} → neutral: {cue} {:.2} → {:.2}", c.input, c.output);
            assert!(
                c.input - c.output >= drop,
                "{source} → neutral: {cue} {c:?}"
            );
        }
        assert_eq!(span.seen(), Some(true), "{span:?}");
    }
}

/// The bundled demo clip (the astronaut, who smiles throughout) exported whole from `source` to
/// `target` with the strength calibration on: its project and the read-back of the segment
/// (MediaPipe's network on the output against the input).
fn demo_edit_read_back(
    dir: &Path,
    source: &str,
    target: &str,
) -> (Project, moodshift::project::readback::SpanCheck) {
    use moodshift::export::readback::{VideoReading, check};
    use moodshift::face::blendshapes::BlendshapeNet;
    let clip = moodshift::samples::demo_clip();
    let (video, path, out) = exported_whole(dir, &clip, source, target, true);
    let project = Project::load(&path).unwrap();
    eprintln!("{}", project.strength[0].describe());
    let net = BlendshapeNet::load().unwrap();
    let never = AtomicBool::new(false);
    let input = VideoReading::of(&video, &net, &|_, _| {}, &never).unwrap();
    let output = VideoReading::of(&out, &net, &|_, _| {}, &never).unwrap();
    let span = check(&input, &output, Some(&project)).remove(0);
    (project, span)
}

/// The strength calibration of an edit away from an expression, on the bundled demo clip (the
/// astronaut smiles throughout, twice as broadly as a posed smile's change): happy → neutral aims
/// at the posed happy change reversed (every goal negative), the smile at least that and as far
/// as a neutral face's (W009's neutral speech reads 0.01), never weakens the mapping's own
/// removal, and the read-back of the export shows the smile and the raised upper lip going
/// (measured 0.90 → 0.03 and 0.67 → 0.21; 0.90 → 0.42 while the goal was the posed change alone
/// and her estimated neutral held a smile of 0.66).
#[test]
fn an_edit_away_from_an_expression_is_calibrated_to_take_the_posed_change_away() {
    use moodshift::export::strength::{GAIN, OFFSET_TAKEN};
    use moodshift::mapping::Expression;
    use moodshift::mapping::posed::{posed_change, posed_smile};
    let dir = tempfile::tempdir().unwrap();
    let (project, span) = demo_edit_read_back(dir.path(), "happy", "neutral");
    let strength = &project.strength[0];
    assert_eq!(
        (strength.source.as_str(), strength.expression.as_str()),
        ("happy", "neutral")
    );
    assert!(!strength.cues.is_empty());
    for c in &strength.cues {
        let posed = posed_change(Expression::Happy)
            .iter()
            .find(|(cue, _)| *cue == c.cue)
            .unwrap_or_else(|| panic!("{c:?} is not a cue of the posed smile"));
        if c.cue == "mouthSmile" {
            // Her smile read on the calibration frames, down to a neutral face's.
            let level = posed_smile(Expression::Neutral).unwrap();
            assert!(c.goal < -posed.1 && c.goal > level - 1.0, "{c:?}");
        } else {
            assert_eq!(c.goal, -posed.1, "{c:?}");
        }
        assert!((GAIN.0..=GAIN.1).contains(&c.gain), "{c:?}");
        assert!((-OFFSET_TAKEN..=0.0).contains(&c.offset), "{c:?}");
        assert!(c.seen_after <= c.seen_before + 0.02, "{c:?}");
    }
    for (cue, drop) in [("mouthSmile", 0.6), ("mouthUpperUp", 0.2)] {
        let c = span.cues.iter().find(|c| c.cue == cue).unwrap();
        eprintln!("happy → neutral: {cue} {:.2} → {:.2}", c.input, c.output);
        assert!(c.input - c.output >= drop, "{cue}: {c:?}");
    }
}

/// A smile the source holds beyond the target's posed one, on the bundled demo clip (the
/// astronaut smiles throughout), edited "from neutral" to sad: the calibration adds the smile as
/// a cue to take down to a posed sad face's (W009's reads 0.00), and the export's read-back shows
/// it going (measured 0.90 → 0.06), with the sad brows and lids still coming.
#[test]
fn a_smile_the_source_holds_is_taken_down_for_a_target_that_does_not_smile() {
    use moodshift::export::strength::HELD;
    use moodshift::mapping::Expression;
    use moodshift::mapping::posed::posed_smile;
    let dir = tempfile::tempdir().unwrap();
    let (project, span) = demo_edit_read_back(dir.path(), "neutral", "sad");
    let strength = &project.strength[0];
    let smile = strength
        .cues
        .iter()
        .find(|c| c.cue == "mouthSmile")
        .expect("the held smile is a cue");
    let level = posed_smile(Expression::Sad).unwrap();
    assert!(smile.goal <= -HELD, "{smile:?}");
    assert!(smile.offset < 0.0, "taken away: {smile:?}");
    let cue = |name: &str| span.cues.iter().find(|c| c.cue == name).unwrap();
    let c = cue("mouthSmile");
    eprintln!(
        "neutral → sad on a smile: mouthSmile {:.2} → {:.2} (posed sad {level})",
        c.input, c.output
    );
    assert!(c.input - c.output >= 0.5, "{c:?}");
    // The sad edit still shows: lowered brows and narrowed lids (measured +0.19 each).
    for name in ["browDown", "eyeSquint"] {
        let c = cue(name);
        assert!(c.output - c.input >= 0.1, "{c:?}");
    }
}

/// Issue 19's strength calibration on the bundled carphone clip (a real talking face, 176×144):
/// neutral → happy over the whole clip. The calibration composites and reads back a few frames,
/// scales the mapping's change of each main cue so its read-back reaches the posed strength,
/// keeps the result in the project (a second export reuses it) and applies it to the curves; the
/// read-back of the whole exported video then shows the smile at posed strength, and intensity
/// 0.5 shows 35–65 % of intensity 1's change.
#[test]
fn the_strength_calibration_reaches_posed_strength_and_half_intensity_gives_half() {
    use moodshift::export::readback::{VideoReading, check};
    use moodshift::export::strength::{GAIN, offset_cap};
    use moodshift::face::blendshapes::BlendshapeNet;
    let dir = tempfile::tempdir().unwrap();
    let path = moodshift::samples::copy_carphone_project(dir.path()).unwrap();
    let mut p = Project::load(&path).unwrap();
    let frames = p.video.frames;
    p.segments = vec![Segment::new(0, frames, "happy").from_source("neutral")];
    p.save(&path).unwrap();
    let calibrated = ExportOptions {
        calibrate: true,
        overwrite: true,
        ..options()
    };
    let net = BlendshapeNet::load().unwrap();
    let never = AtomicBool::new(false);
    let input =
        VideoReading::of(&moodshift::samples::carphone(), &net, &|_, _| {}, &never).unwrap();
    let smile_seen = |out: &Path| {
        let output = VideoReading::of(out, &net, &|_, _| {}, &never).unwrap();
        let project = Project::load(&path).unwrap();
        let span = &check(&input, &output, Some(&project))[0];
        let c = span.cues.iter().find(|c| c.cue == "mouthSmile").unwrap();
        (c.seen(), c.asked.unwrap())
    };

    let full = dir.path().join("full.mp4");
    let report = export_project(&path, &full, ModelSet::bundled(), &calibrated).unwrap();
    assert_eq!(report.calibrated, vec![0]);
    let project = Project::load(&path).unwrap();
    let strength = &project.strength[0];
    eprintln!("{}", strength.describe());
    assert!(strength.frames >= 12, "{strength:?}");
    let smile = strength
        .cues
        .iter()
        .find(|c| c.cue == "mouthSmile")
        .unwrap();
    for c in &strength.cues {
        assert!((GAIN.0..=GAIN.1).contains(&c.gain), "{c:?}");
        assert!(c.offset.abs() <= offset_cap(&c.cue), "{c:?}");
        // Never weaker than the uncalibrated edit, and closer to the goal where it fell short.
        let (before, after) = (
            c.seen_before * c.goal.signum(),
            c.seen_after * c.goal.signum(),
        );
        assert!(after >= before - 0.02, "{c:?}");
        if before < 0.9 * c.goal.abs() && (c.gain > 1.0 || c.offset != 0.0) {
            assert!(after > before + 0.02, "{c:?}");
        }
    }
    // The upper lip the bundled model does not raise is added (a posed smile's AU 10).
    let upper = strength
        .cues
        .iter()
        .find(|c| c.cue == "mouthUpperUp")
        .unwrap();
    assert!(upper.offset > 0.1, "{upper:?}");
    assert!(smile.seen_after >= 0.9 * smile.goal, "{smile:?}");
    let (seen_full, asked_full) = smile_seen(&full);
    eprintln!("intensity 1: smile asked {asked_full:+.2}, seen {seen_full:+.2}");
    assert!(
        seen_full >= 0.7 * smile.goal,
        "{seen_full} of {}",
        smile.goal
    );

    // Cached: the next export (intensity 0.5, same span) reuses the calibration.
    let mut p = Project::load(&path).unwrap();
    p.segments[0].intensity = 0.5;
    p.save(&path).unwrap();
    let half = dir.path().join("half.mp4");
    let report = export_project(&path, &half, ModelSet::bundled(), &calibrated).unwrap();
    assert!(report.calibrated.is_empty());
    assert_eq!(Project::load(&path).unwrap().strength, project.strength);
    let (seen_half, asked_half) = smile_seen(&half);
    eprintln!("intensity 0.5: smile asked {asked_half:+.2}, seen {seen_half:+.2}");
    let share = seen_half / seen_full;
    assert!((0.35..=0.65).contains(&share), "{seen_half} of {seen_full}");
    assert!((asked_half / asked_full - 0.5).abs() < 0.02);

    // Off: the calibration is dropped and intensity 1 is the mapping's own change: the curves
    // lose the added upper-lip raise and the smile keeps its (unit) gain.
    use moodshift::export::readback::cue_of;
    let change = |p: &Project, cue: &str| {
        let perf = p.performance.as_ref().unwrap();
        let curves = &p.transformed.as_ref().unwrap().frames;
        let n = perf.frames.len() as f32;
        perf.frames
            .iter()
            .zip(curves)
            .map(|(f, t)| cue_of(cue, t) - cue_of(cue, &f.weights))
            .sum::<f32>()
            / n
    };
    let mut p = Project::load(&path).unwrap();
    p.segments[0].intensity = 1.0;
    p.save(&path).unwrap();
    export_project(
        &path,
        &dir.path().join("again.mp4"),
        ModelSet::bundled(),
        &calibrated,
    )
    .unwrap();
    let with = Project::load(&path).unwrap();
    let plain = dir.path().join("plain.mp4");
    export_project(&path, &plain, ModelSet::bundled(), &options()).unwrap();
    let without = Project::load(&path).unwrap();
    assert!(without.strength.is_empty());
    // The raise is the offset where it fits under the weights' bound of 1; where the curve
    // already raises the lip more than 1 − offset it stops there (and the lip term takes a few
    // hundredths back where the raised lip moves the speech's key vertices).
    let fitting = {
        let curves = &without.transformed.as_ref().unwrap().frames;
        curves
            .iter()
            .map(|t| {
                let raised: Vec<f32> = t.iter().map(|w| (w + upper.offset).min(1.0)).collect();
                cue_of("mouthUpperUp", &raised) - cue_of("mouthUpperUp", t)
            })
            .sum::<f32>()
            / curves.len() as f32
    };
    let raise = change(&with, "mouthUpperUp") - change(&without, "mouthUpperUp");
    eprintln!(
        "upper lip: offset {:+.3}, fitting under 1 {fitting:+.3}, raised {raise:+.3}",
        upper.offset
    );
    assert!((raise - fitting).abs() < 0.05, "{raise} vs {fitting}");
    let smiles = (change(&with, "mouthSmile"), change(&without, "mouthSmile"));
    assert!(
        (smiles.0 / smiles.1 - smile.gain).abs() < 0.05,
        "{smiles:?}, gain {}",
        smile.gain
    );
}
