//! The editor driven headless with egui_kittest on the tracked carphone example project: the
//! timeline, the inspector, undo/redo and saving, checked against the project file.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use eframe::egui::{self, Key, Modifiers};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use moodshift::project::Project;
use moodshift_gui::Editor;

/// The tracked carphone project saved into `dir` (its video path made absolute).
fn carphone_copy(dir: &Path) -> PathBuf {
    let original = moodshift::samples::carphone_project();
    let mut p = Project::load(&original).unwrap();
    p.source.path = p.source_path(&original).canonicalize().unwrap();
    let path = dir.join("carphone.ron");
    p.save(&path).unwrap();
    path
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
