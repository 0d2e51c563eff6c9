//! The editor driven headless with egui_kittest on the tracked carphone example project: the
//! timeline, the inspector, undo/redo and saving, checked against the project file.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use eframe::egui::{self, Key, Modifiers};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use moodshift::project::Project;
use moodshift_gui::Editor;

fn carphone_copy(dir: &Path) -> PathBuf {
    moodshift::samples::copy_carphone_project(dir).unwrap()
}

fn harness(path: &Path, config: &Path) -> Harness<'static, Editor> {
    let editor = Editor::new(Some(path.to_path_buf()), Some(config.to_path_buf()));
    Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .build_ui_state(|ui, editor: &mut Editor| editor.ui(ui), editor)
}

/// Steps the UI until the background work (frames, curves, thumbnails, jobs) is done.
fn settle(h: &mut Harness<'_, Editor>) {
    let start = Instant::now();
    loop {
        h.step();
        if !h.state().is_busy() {
            h.step();
            if !h.state().is_busy() {
                return;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the editor never went idle"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Drags with the primary button from `a` to `b` in a few moves.
fn drag(h: &mut Harness<'_, Editor>, a: egui::Pos2, b: egui::Pos2) {
    h.hover_at(a);
    h.step();
    h.drag_at(a);
    h.step();
    for k in 1..=5 {
        h.hover_at(a + (b - a) * (k as f32 / 5.0));
        h.step();
    }
    h.drop_at(b);
    h.step();
    h.step();
}

/// The timeline's rectangle and the y of its segment lane.
fn lane(h: &Harness<'_, Editor>) -> (egui::Rect, f32) {
    let rect = h.get_by_label("Timeline").rect();
    (rect, rect.top() + 20.0 + 40.0 + 2.0 + 15.0)
}

/// The frame under x on the timeline at zoom 1 (the whole clip across its width).
fn frame_at(rect: egui::Rect, frames: usize, x: f32) -> usize {
    ((x - rect.left()) * frames as f32 / rect.width()).floor() as usize
}

fn segments(h: &Harness<'_, Editor>) -> Vec<moodshift::project::Segment> {
    h.state().document().unwrap().project.segments.clone()
}

#[test]
fn drag_a_segment_change_it_undo_redo_save_and_reopen() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    assert_eq!(h.state().document().unwrap().frames(), 120);
    assert!(!h.state().document().unwrap().is_dirty());
    assert_eq!(h.state().window_title(), "carphone.ron — moodshift");

    // Create a segment by dragging over the middle of the lane.
    let (rect, y) = lane(&h);
    let (x0, x1) = (
        rect.left() + rect.width() * 0.25,
        rect.left() + rect.width() * 0.55,
    );
    drag(&mut h, egui::pos2(x0, y), egui::pos2(x1, y));
    let s = segments(&h);
    assert_eq!(s.len(), 1, "one segment made by the drag");
    let (a, b) = (frame_at(rect, 120, x0), frame_at(rect, 120, x1) + 1);
    assert!(
        s[0].start.abs_diff(a) <= 1 && s[0].end.abs_diff(b) <= 1,
        "{:?} vs {a}..{b}",
        s[0]
    );
    assert_eq!(s[0].expression, "happy");
    assert_eq!(h.state().selected, Some(0));
    assert!(h.state().document().unwrap().is_dirty());
    assert!(h.state().window_title().contains('•'));

    // Change its expression in the inspector.
    h.get_by_label("expression").click();
    h.step();
    h.step();
    h.get_by_label("sad").click();
    h.step();
    h.step();
    assert_eq!(segments(&h)[0].expression, "sad");
    let made = segments(&h);

    // Undo twice: back to happy, then no segment; redo twice: the sad segment again.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.step();
    assert_eq!(segments(&h)[0].expression, "happy");
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.step();
    assert!(segments(&h).is_empty());
    assert!(
        !h.state().document().unwrap().is_dirty(),
        "back at the saved state"
    );
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.step();
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.step();
    assert_eq!(segments(&h), made);

    // Save, and the file holds what the UI shows; reopen it in a fresh editor.
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.step();
    assert!(!h.state().document().unwrap().is_dirty());
    assert_eq!(h.state().window_title(), "carphone.ron — moodshift");
    let saved = Project::load(&path).unwrap();
    assert_eq!(saved.segments, made);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("expression: \"sad\""), "{text:.0}");
    settle(&mut h);
    drop(h);
    let mut again = harness(&path, dir.path());
    settle(&mut again);
    assert_eq!(segments(&again), made);
    assert!(!again.state().document().unwrap().is_dirty());
    assert_eq!(
        again.state().recent_files()[0],
        std::path::absolute(&path).unwrap()
    );
}

#[test]
fn segments_move_resize_stop_at_neighbours_and_follow_the_keyboard() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    let (rect, y) = lane(&h);
    let x = |f: f32| rect.left() + rect.width() * f / 120.0;

    // I … O makes a segment from the in point to the playhead.
    h.state_mut().playhead = 10;
    h.key_press(Key::I);
    h.step();
    h.state_mut().playhead = 29;
    h.key_press(Key::O);
    h.step();
    assert_eq!(segments(&h).len(), 1);
    assert_eq!((segments(&h)[0].start, segments(&h)[0].end), (10, 30));
    h.state_mut().selected = None;

    // A second segment 60–90 by dragging.
    drag(&mut h, egui::pos2(x(60.5), y), egui::pos2(x(89.5), y));
    assert_eq!(segments(&h).len(), 2);
    assert_eq!((segments(&h)[1].start, segments(&h)[1].end), (60, 90));

    // Moving the second one left stops at the first one's end.
    drag(&mut h, egui::pos2(x(75.5), y), egui::pos2(x(5.5), y));
    let s = segments(&h);
    assert_eq!((s[1].start, s[1].end), (30, 60), "{s:?}");

    // Resizing its right edge to the end of the clip, then its left edge into the first one.
    drag(
        &mut h,
        egui::pos2(x(60.0) - 1.0, y),
        egui::pos2(x(119.5), y),
    );
    assert_eq!(segments(&h)[1].end, 120);
    drag(&mut h, egui::pos2(x(30.0) + 1.0, y), egui::pos2(x(15.5), y));
    assert_eq!(segments(&h)[1].start, 30, "stops at the neighbour");

    // Each drag is one undo step.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.step();
    assert_eq!((segments(&h)[1].start, segments(&h)[1].end), (30, 60));

    // Arrow keys step frames; Delete removes the selected segment.
    h.state_mut().playhead = 50;
    h.key_press(Key::ArrowRight);
    h.step();
    assert_eq!(h.state().playhead, 51);
    h.key_press(Key::ArrowLeft);
    h.key_press(Key::ArrowLeft);
    h.step();
    assert_eq!(h.state().playhead, 49);
    h.state_mut().selected = Some(0);
    h.key_press(Key::Delete);
    h.step();
    assert_eq!(segments(&h).len(), 1);
    assert_eq!(segments(&h)[0].start, 30);

    // The viewer shows the edited frame under the playhead.
    h.state_mut().playhead = 45;
    settle(&mut h);
    assert!(h.state().viewer.shown_edited());
    assert!(h.state().status().is_none_or(|(_, error)| !error));
}

#[test]
fn a_project_whose_video_is_missing_says_so_and_keeps_running() {
    let dir = tempfile::tempdir().unwrap();
    let original = moodshift::samples::carphone_project();
    let mut p = Project::load(&original).unwrap();
    p.source.path = dir.path().join("gone.mp4");
    let path = dir.path().join("orphan.ron");
    p.save(&path).unwrap();
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    let (message, error) = h.state().status().unwrap();
    assert!(error && message.contains("missing"), "{message}");
    // An unreadable file: the message names it and the open project stays.
    let junk = dir.path().join("junk.ron");
    std::fs::write(&junk, "not a project").unwrap();
    let ctx = h.ctx.clone();
    h.state_mut().open(&ctx, &junk);
    h.step();
    let (message, error) = h.state().status().unwrap();
    assert!(error && message.contains("junk.ron"), "{message}");
    assert_eq!(h.state().document().unwrap().name(), "orphan.ron");
}

/// Plays with `key` pressed `presses` times for about `ms` milliseconds, stops with K and
/// returns (frames moved, fewest and most frames the video's rate allows in the time bounds).
fn play_for(
    h: &mut Harness<'_, Editor>,
    key: Key,
    presses: usize,
    speed: f64,
    ms: u64,
) -> (i64, f64, f64) {
    let fps = 30000.0 / 1001.0;
    let from = h.state().playhead as i64;
    for _ in 0..presses {
        h.key_press(key);
    }
    let before_start = Instant::now();
    h.step();
    let after_start = Instant::now();
    std::thread::sleep(Duration::from_millis(ms));
    let before_last = Instant::now();
    h.step();
    let after_last = Instant::now();
    h.key_press(Key::K);
    h.step();
    let moved = h.state().playhead as i64 - from;
    let shortest = before_last.duration_since(after_start).as_secs_f64();
    let longest = after_last.duration_since(before_start).as_secs_f64();
    let (a, b) = (shortest * fps * speed, longest * fps * speed);
    (moved, a.min(b) - 1.0, a.max(b) + 1.0)
}

#[test]
fn playback_runs_at_the_video_rate_and_jkl_space_control_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    // Space plays at the video's rate (the playhead follows the clock; frames the machine
    // cannot show in time are dropped).
    let (moved, lo, hi) = play_for(&mut h, Key::Space, 1, 1.0, 600);
    assert!(
        (lo..=hi).contains(&(moved as f64)),
        "{moved} frames, expected {lo:.1}–{hi:.1}"
    );
    // Stopped: the playhead stays.
    let at = h.state().playhead;
    std::thread::sleep(Duration::from_millis(100));
    h.step();
    assert_eq!(h.state().playhead, at);
    // L twice: forwards at twice the rate.
    let (moved, lo, hi) = play_for(&mut h, Key::L, 2, 2.0, 300);
    assert!(
        (lo..=hi).contains(&(moved as f64)),
        "{moved} frames at 2×, expected {lo:.1}–{hi:.1}"
    );
    // J: backwards at the video's rate.
    let (moved, lo, hi) = play_for(&mut h, Key::J, 1, -1.0, 300);
    assert!(
        (lo..=hi).contains(&(moved as f64)),
        "{moved} frames backwards, expected {lo:.1}–{hi:.1}"
    );
}

#[test]
fn a_video_is_tracked_in_the_background_and_exported_from_the_dialog() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("talk.mp4");
    std::fs::copy(moodshift::samples::carphone(), &video).unwrap();
    let mut h = harness(&video, dir.path());
    settle(&mut h);
    let doc = h.state().document().unwrap();
    assert!(doc.project.performance.is_none());
    assert!(
        !doc.on_disk,
        "a new project is not written before it is saved"
    );
    // Cancel at once: the project stays untracked, and says so.
    h.get_by_label("Track").click();
    h.step();
    h.step();
    assert!(h.state().job_running());
    h.get_by_label("Cancel").click();
    settle(&mut h);
    assert!(h.state().document().unwrap().project.performance.is_none());
    assert!(h.state().status().unwrap().0.contains("cancelled"));
    // Track for real: the UI keeps drawing while the job runs.
    h.get_by_label("Track").click();
    h.step();
    h.step();
    assert!(h.state().job_running());
    let mut frames_while_tracking = 0;
    while h.state().job_running() {
        h.step();
        frames_while_tracking += 1;
        std::thread::sleep(Duration::from_millis(5));
    }
    settle(&mut h);
    assert!(frames_while_tracking > 10);
    let doc = h.state().document().unwrap();
    let perf = doc.project.performance.as_ref().expect("tracked");
    assert_eq!(perf.frames.len(), 120);
    assert!(
        Project::load(&dir.path().join("talk.ron"))
            .unwrap()
            .performance
            .is_some()
    );

    // A segment with I/O, then the export dialog writes the video and the curves.
    h.state_mut().playhead = 20;
    h.key_press(Key::I);
    h.step();
    h.state_mut().playhead = 79;
    h.key_press(Key::O);
    h.step();
    assert_eq!(segments(&h).len(), 1);
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.step();
    h.get_by_label("Export video").click();
    h.step();
    settle(&mut h);
    let out = dir.path().join("talk.edited.mp4");
    let (message, error) = h.state().status().unwrap();
    assert!(!error, "{message}");
    assert!(
        message.contains("120 frames (60 with the new expression)"),
        "{message}"
    );
    let info = moodshift::media::probe(&out).unwrap();
    assert_eq!(info.video.frames.len(), 120);
    assert!(
        !h.state().document().unwrap().is_dirty(),
        "saved before the export"
    );
    // Exporting again does not overwrite unless asked.
    h.get_by_label("Export video").click();
    h.step();
    settle(&mut h);
    assert!(h.state().status().unwrap().1, "refused: the file exists");
    h.get_by_label("Export curves").click();
    h.step();
    settle(&mut h);
    let csv = std::fs::read_to_string(dir.path().join("talk.livelink.csv")).unwrap();
    assert_eq!(csv.lines().count(), 121);
    assert!(csv.starts_with("Timecode,BlendShapeCount,EyeBlinkLeft"));
}

#[test]
fn a_video_without_a_face_says_so_after_tracking() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("pattern.mp4");
    let status = std::process::Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "lavfi",
            "-i",
            "testsrc2=size=320x240:rate=25",
            "-t",
            "2",
        ])
        .args([
            "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p",
        ])
        .arg(&video)
        .status()
        .expect("the ffmpeg CLI is installed (see README)");
    assert!(status.success());
    let mut h = harness(&video, dir.path());
    settle(&mut h);
    h.get_by_label("Track").click();
    h.step();
    h.step();
    settle(&mut h);
    let (message, error) = h.state().status().unwrap();
    assert!(
        error && message.contains("no face was found in any of the 50 frames"),
        "{message}"
    );
    // The viewer still shows the frames.
    h.state_mut().playhead = 30;
    settle(&mut h);
    assert_eq!(h.state().viewer.shown_index(), Some(30));
}

#[test]
fn unsaved_edits_are_autosaved_and_recovered_after_a_crash() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    let (rect, y) = lane(&h);
    drag(
        &mut h,
        egui::pos2(rect.left() + 100.0, y),
        egui::pos2(rect.left() + 400.0, y),
    );
    let made = segments(&h);
    assert_eq!(made.len(), 1);
    h.state_mut().autosave_every = Duration::ZERO;
    h.step();
    let autosave = moodshift_gui::document::autosave_path(&path);
    assert!(autosave.exists());
    // The "crash": the editor goes away without saving; the project file is unchanged.
    drop(h);
    assert!(Project::load(&path).unwrap().segments.is_empty());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    h.get_by_label("Recover").click();
    h.step();
    h.step();
    assert_eq!(segments(&h), made);
    assert!(h.state().document().unwrap().is_dirty());
    assert!(h.state().status().unwrap().0.contains("recovered"));
}

#[test]
fn opening_another_file_with_unsaved_changes_asks_first() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let other = dir.path().join("other.ron");
    std::fs::copy(&path, &other).unwrap();
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    h.state_mut().playhead = 5;
    h.key_press(Key::I);
    h.step();
    h.state_mut().playhead = 40;
    h.key_press(Key::O);
    h.step();
    assert_eq!(segments(&h).len(), 1);
    let ctx = h.ctx.clone();
    h.state_mut().open(&ctx, &other);
    h.step();
    h.step();
    h.get_by_label("Cancel").click();
    h.step();
    assert_eq!(h.state().document().unwrap().name(), "carphone.ron");
    h.state_mut().open(&ctx, &other);
    h.step();
    h.step();
    h.get_by_label("Save and open").click();
    h.step();
    settle(&mut h);
    assert_eq!(h.state().document().unwrap().name(), "other.ron");
    assert_eq!(
        Project::load(&path).unwrap().segments.len(),
        1,
        "saved before opening"
    );
}

#[test]
fn the_zoomed_timeline_follows_the_playhead_and_the_curves_show_the_same_frames() {
    let dir = tempfile::tempdir().unwrap();
    let path = carphone_copy(dir.path());
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    // Ctrl + wheel over the timeline zooms in around the pointer.
    let (rect, y) = lane(&h);
    h.hover_at(egui::pos2(rect.left() + 10.0, y));
    h.step();
    h.event_modifiers(
        egui::Event::MouseWheel {
            unit: egui::MouseWheelUnit::Line,
            delta: egui::vec2(0.0, 6.0),
            phase: egui::TouchPhase::Move,
            source: egui::MouseWheelSource::Wheel,
            modifiers: Modifiers::COMMAND,
        },
        Modifiers::COMMAND,
    );
    for _ in 0..10 {
        h.step();
    }
    let (first, end) = h.state().visible_frames();
    assert!(end - first < 100.0, "zoomed in: {first}–{end}");
    // Stepping the playhead past the visible end scrolls the timeline to it.
    h.state_mut().playhead = 110;
    h.step();
    h.step();
    let (first, end) = h.state().visible_frames();
    assert!((first..end).contains(&110.5), "{first}–{end}");
    // A click on the curves at their left edge seeks to the first visible frame.
    let curves = h.get_by_label("Curves").rect();
    let (first, _) = h.state().visible_frames();
    h.get_by_label("Curves").hover();
    h.step();
    h.drag_at(egui::pos2(curves.left() + 5.0, curves.center().y));
    h.step();
    h.drop_at(egui::pos2(curves.left() + 5.0, curves.center().y));
    h.step();
    assert!(
        h.state().playhead.abs_diff(first as usize) <= 1,
        "{} vs {first}",
        h.state().playhead
    );
}

#[test]
fn a_project_whose_video_changed_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("clip.mp4");
    std::fs::copy(moodshift::samples::carphone(), &video).unwrap();
    let original = moodshift::samples::carphone_project();
    let mut p = Project::load(&original).unwrap();
    p.source.path = video.clone();
    let path = dir.path().join("clip.ron");
    p.save(&path).unwrap();
    // Replace the video by another one of the same name.
    std::fs::copy(moodshift::samples::demo_clip(), &video).unwrap();
    let mut h = harness(&path, dir.path());
    settle(&mut h);
    let (message, error) = h.state().status().unwrap();
    assert!(
        error && message.contains("is not the video this project was made from"),
        "{message}"
    );
    assert_eq!(
        h.state().viewer.shown_index(),
        None,
        "nothing from the wrong video is shown"
    );
}
