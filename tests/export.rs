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

/// A tracked project of the demo clip in a fresh folder, with one neutral → sad segment (frames
/// 30–100, 5-frame eases).
fn tracked_demo(dir: &Path) -> PathBuf {
    let video = dir.join("demo.mp4");
    std::fs::copy(moodshift::samples::demo_clip(), &video).unwrap();
    let path = dir.join("demo.ron");
    Project::new(&video, &path, Default::default())
        .unwrap()
        .save(&path)
        .unwrap();
    track_project(&path, &|_, _| {}, &AtomicBool::new(false)).unwrap();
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
    let renderer = ProjectRenderer::open(&path, &AppearanceSettings::default()).unwrap();
    let edit = ExpressionEdit::new(&project, &renderer, AppearanceKind::Warp).unwrap();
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
    let renderer = ProjectRenderer::new(&exported, &path, &AppearanceSettings::default()).unwrap();
    let edit = ExpressionEdit::new(&exported, &renderer, AppearanceKind::Warp).unwrap();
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
