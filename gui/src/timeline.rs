//! The timeline: a timecode ruler, the thumbnail strip, the segments as coloured bars and the
//! playhead. Click or drag on the ruler or the strip to scrub; drag on an empty stretch of the
//! segment lane to create a segment, drag a bar to move it, drag its edges to resize it; the
//! wheel pans and Ctrl + wheel zooms. Segments never overlap: drags stop at the neighbours.

use std::collections::BTreeMap;

use eframe::egui;
use moodshift::export::curves::timecode;
use moodshift::project::Segment;

/// Heights of the timeline's rows, points.
const RULER: f32 = 20.0;
const STRIP: f32 = 40.0;
const LANE: f32 = 30.0;
/// How close (points) to a bar's edge a drag resizes instead of moving.
const EDGE: f32 = 6.0;

/// What the user did on the timeline this frame.
#[derive(Clone, Debug, PartialEq)]
pub enum TimelineEvent {
    /// Move the playhead here.
    Seek(usize),
    /// Select this segment (index into the new timeline), or none.
    Select(Option<usize>),
    /// Replace the timeline (one undoable edit with this name).
    Edit(String, Vec<Segment>),
}

/// What the timeline draws.
pub struct TimelineView<'a> {
    /// Frames of the video.
    pub frames: usize,
    /// Nominal frame rate.
    pub fps: f64,
    /// Presentation time of each frame, seconds.
    pub times: &'a [f64],
    /// The frame under the playhead.
    pub playhead: usize,
    /// The timeline's segments.
    pub segments: &'a [Segment],
    /// The selected segment.
    pub selected: Option<usize>,
    /// Thumbnails by frame.
    pub thumbnails: &'a BTreeMap<usize, egui::TextureHandle>,
    /// Expression given to segments created by dragging.
    pub new_expression: &'a str,
}

#[derive(Clone, Debug)]
enum Drag {
    Scrub,
    Create { anchor: usize, current: usize },
    Move { index: usize, grab: i64 },
    Resize { index: usize, left: bool },
}

/// The timeline's own state: zoom, pan and the drag in progress.
pub struct Timeline {
    /// 1 shows the whole video; 2 shows half of it; …
    pub zoom: f32,
    /// The first visible frame.
    pub scroll: f32,
    drag: Option<Drag>,
    draft: Option<Vec<Segment>>,
}

impl Default for Timeline {
    fn default() -> Self {
        Timeline {
            zoom: 1.0,
            scroll: 0.0,
            drag: None,
            draft: None,
        }
    }
}

/// The colour of an expression's bars.
pub fn expression_colour(name: &str) -> egui::Color32 {
    match name {
        "happy" => egui::Color32::from_rgb(230, 180, 40),
        "sad" => egui::Color32::from_rgb(70, 120, 220),
        "angry" => egui::Color32::from_rgb(215, 60, 50),
        "surprised" => egui::Color32::from_rgb(240, 130, 40),
        "disgusted" => egui::Color32::from_rgb(90, 160, 60),
        "fearful" => egui::Color32::from_rgb(150, 90, 200),
        _ => egui::Color32::from_rgb(140, 140, 140),
    }
}

/// The height the timeline needs.
pub fn height() -> f32 {
    RULER + STRIP + LANE + 4.0
}

impl Timeline {
    /// The frames the timeline shows now, `[first, end)` of a video of `frames` frames (the
    /// curves panel shows the same stretch).
    pub fn visible(&self, frames: usize) -> (f32, f32) {
        let frames = frames.max(1) as f32;
        let span = frames / self.zoom.max(1.0);
        let first = self.scroll.clamp(0.0, (frames - span).max(0.0));
        (first, first + span)
    }

    /// Scrolls so that `frame` is in view (a page at a time, as editors do while playing).
    pub fn follow(&mut self, frame: usize, frames: usize) {
        let (first, end) = self.visible(frames);
        let f = frame as f32;
        if f < first || f >= end {
            self.scroll = f - (end - first) * 0.1;
        }
    }

    /// Whether a drag is in progress (its result is not committed yet).
    pub fn is_dragging(&self) -> bool {
        self.drag.is_some()
    }

    /// The segments as the drag in progress would leave them (for the viewer to preview).
    pub fn draft(&self) -> Option<&[Segment]> {
        self.draft.as_deref()
    }

    /// Draws the timeline into the available width and returns what the user did.
    pub fn ui(&mut self, ui: &mut egui::Ui, view: &TimelineView<'_>) -> Vec<TimelineEvent> {
        let mut events = Vec::new();
        let width = ui.available_width().max(50.0);
        let (response, painter) =
            ui.allocate_painter(egui::vec2(width, height()), egui::Sense::click_and_drag());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Timeline"));
        let rect = response.rect;
        let frames = view.frames.max(1) as f32;
        self.zoom = self.zoom.clamp(1.0, (frames / 4.0).max(1.0));
        let per_point = frames / rect.width() / self.zoom;
        let visible = rect.width() * per_point;
        self.scroll = self.scroll.clamp(0.0, (frames - visible).max(0.0));
        let scroll = self.scroll;
        let x_of = |f: f32| rect.left() + (f - scroll) / per_point;
        let frame_at = |x: f32| -> usize {
            ((scroll + (x - rect.left()) * per_point).floor().max(0.0) as usize)
                .min(view.frames.saturating_sub(1))
        };
        let ruler = egui::Rect::from_min_size(rect.min, egui::vec2(width, RULER));
        let strip =
            egui::Rect::from_min_size(rect.min + egui::vec2(0.0, RULER), egui::vec2(width, STRIP));
        let lane = egui::Rect::from_min_size(
            rect.min + egui::vec2(0.0, RULER + STRIP + 2.0),
            egui::vec2(width, LANE),
        );

        // Wheel: pan; Ctrl + wheel (or pinch): zoom around the pointer.
        if response.hovered() {
            let (scroll_delta, zoom_delta, pointer) =
                ui.input(|i| (i.smooth_scroll_delta, i.zoom_delta(), i.pointer.hover_pos()));
            if zoom_delta != 1.0 {
                let at = pointer.map_or(rect.center().x, |p| p.x);
                let f = scroll + (at - rect.left()) * per_point;
                self.zoom = (self.zoom * zoom_delta).clamp(1.0, (frames / 4.0).max(1.0));
                let new_per_point = frames / rect.width() / self.zoom;
                self.scroll = f - (at - rect.left()) * new_per_point;
            } else if scroll_delta.x != 0.0 || scroll_delta.y != 0.0 {
                self.scroll -= (scroll_delta.x + scroll_delta.y) * per_point;
            }
        }

        let segments: Vec<Segment> = self.draft.clone().unwrap_or_else(|| view.segments.to_vec());
        // Start of a drag: what is under the pointer decides what the drag does.
        if response.drag_started()
            && let Some(p) = ui
                .input(|i| i.pointer.press_origin())
                .or(response.interact_pointer_pos())
        {
            self.drag = Some(if lane.contains(p) {
                let f = frame_at(p.x);
                match segments.iter().position(|s| s.contains(f)) {
                    Some(index) => {
                        let s = &segments[index];
                        let (l, r) = (x_of(s.start as f32), x_of(s.end as f32));
                        if (p.x - l).abs() <= EDGE {
                            Drag::Resize { index, left: true }
                        } else if (p.x - r).abs() <= EDGE {
                            Drag::Resize { index, left: false }
                        } else {
                            events.push(TimelineEvent::Select(Some(index)));
                            Drag::Move {
                                index,
                                grab: f as i64 - s.start as i64,
                            }
                        }
                    }
                    None => Drag::Create {
                        anchor: f,
                        current: f,
                    },
                }
            } else {
                Drag::Scrub
            });
        }
        // A timeline changed under a drag (an undo meanwhile) ends the drag.
        if let Some(Drag::Move { index, .. } | Drag::Resize { index, .. }) = &self.drag
            && *index >= view.segments.len()
        {
            self.drag = None;
            self.draft = None;
        }
        // The drag in progress.
        if let (Some(drag), Some(p)) = (self.drag.clone(), response.interact_pointer_pos())
            && response.dragged()
        {
            let f = frame_at(p.x);
            match drag {
                Drag::Scrub => events.push(TimelineEvent::Seek(f)),
                Drag::Create { anchor, .. } => {
                    self.drag = Some(Drag::Create { anchor, current: f });
                }
                Drag::Move { index, grab } => {
                    let mut draft = view.segments.to_vec();
                    let s = &view.segments[index];
                    let len = s.end - s.start;
                    let (lo, hi) = gap_around(view.segments, index, view.frames);
                    let start = (f as i64 - grab).clamp(lo as i64, (hi - len) as i64) as usize;
                    draft[index].start = start;
                    draft[index].end = start + len;
                    self.draft = Some(draft);
                }
                Drag::Resize { index, left } => {
                    let mut draft = view.segments.to_vec();
                    let s = &view.segments[index];
                    let (lo, hi) = gap_around(view.segments, index, view.frames);
                    if left {
                        draft[index].start = f.clamp(lo, s.end - 1);
                    } else {
                        draft[index].end = (f + 1).clamp(s.start + 1, hi);
                    }
                    fit_eases(&mut draft[index]);
                    self.draft = Some(draft);
                }
            }
        }
        // The end of a drag commits it.
        if response.drag_stopped() {
            match self.drag.take() {
                Some(Drag::Create { anchor, current }) => {
                    let (lo, hi) = free_span(view.segments, anchor, view.frames);
                    let (a, b) = (anchor.min(current), anchor.max(current) + 1);
                    let (a, b) = (a.max(lo), b.min(hi));
                    if b > a + 1 {
                        let mut draft = view.segments.to_vec();
                        draft.push(Segment::new(a, b, view.new_expression));
                        draft.sort_by_key(|s| s.start);
                        let index = draft.iter().position(|s| s.start == a);
                        events.push(TimelineEvent::Edit(
                            format!("add {} segment", view.new_expression),
                            draft,
                        ));
                        events.push(TimelineEvent::Select(index));
                    }
                }
                Some(Drag::Move { .. }) => {
                    if let Some(draft) = self.draft.take() {
                        events.push(TimelineEvent::Edit("move segment".into(), draft));
                    }
                }
                Some(Drag::Resize { .. }) => {
                    if let Some(draft) = self.draft.take() {
                        events.push(TimelineEvent::Edit("resize segment".into(), draft));
                    }
                }
                _ => {}
            }
            self.draft = None;
        }
        // A click: seek (ruler / strip), select or deselect (lane).
        if response.clicked()
            && let Some(p) = response.interact_pointer_pos()
        {
            let f = frame_at(p.x);
            if lane.contains(p) {
                events.push(TimelineEvent::Select(
                    view.segments.iter().position(|s| s.contains(f)),
                ));
            }
            events.push(TimelineEvent::Seek(f));
        }

        // Drawing.
        let visuals = ui.visuals();
        painter.rect_filled(rect, 2.0, visuals.extreme_bg_color);
        painter.rect_filled(ruler, 0.0, visuals.faint_bg_color);
        self.draw_ruler(&painter, ruler, view, &x_of, per_point);
        // Thumbnails side by side, each the nearest decoded one at or before its tile's frame.
        if let Some((_, first)) = view.thumbnails.iter().next() {
            let size = first.size_vec2();
            let w = (size.x * STRIP / size.y.max(1.0)).max(8.0);
            let strip_painter = painter.with_clip_rect(strip);
            let mut x = strip.left();
            while x < strip.right() {
                let f = frame_at(x);
                if let Some((_, texture)) = view.thumbnails.range(..=f).next_back() {
                    let r =
                        egui::Rect::from_min_size(egui::pos2(x, strip.top()), egui::vec2(w, STRIP));
                    strip_painter.image(texture.id(), r, uv_full(), egui::Color32::WHITE);
                }
                x += w;
            }
        }
        painter.rect_filled(lane, 0.0, visuals.faint_bg_color);
        let shown = match &self.drag {
            Some(Drag::Create { anchor, current }) => {
                let (lo, hi) = free_span(view.segments, *anchor, view.frames);
                let a = (*anchor).min(*current).max(lo);
                let b = ((*anchor).max(*current) + 1).min(hi);
                let mut s = segments.clone();
                if b > a {
                    s.push(Segment::new(a, b, view.new_expression));
                }
                s
            }
            _ => segments,
        };
        let lane_painter = painter.with_clip_rect(lane);
        for (i, s) in shown.iter().enumerate() {
            let r = egui::Rect::from_min_max(
                egui::pos2(x_of(s.start as f32), lane.top() + 2.0),
                egui::pos2(x_of(s.end as f32), lane.bottom() - 2.0),
            );
            let colour = expression_colour(&s.expression);
            lane_painter.rect_filled(r, 4.0, colour.gamma_multiply(0.85));
            // Ease-in / ease-out: the corner above the ramp is shaded, so the bar's top edge
            // traces the envelope.
            let shade = egui::Color32::from_black_alpha(110);
            let (xi, xo) = (
                x_of((s.start + s.ease_in) as f32),
                x_of(s.end.saturating_sub(s.ease_out) as f32),
            );
            if s.ease_in > 0 {
                lane_painter.add(egui::Shape::convex_polygon(
                    vec![r.left_top(), egui::pos2(xi, r.top()), r.left_bottom()],
                    shade,
                    egui::Stroke::NONE,
                ));
            }
            if s.ease_out > 0 {
                lane_painter.add(egui::Shape::convex_polygon(
                    vec![egui::pos2(xo, r.top()), r.right_top(), r.right_bottom()],
                    shade,
                    egui::Stroke::NONE,
                ));
            }
            if view.selected == Some(i) {
                lane_painter.rect_stroke(
                    r,
                    4.0,
                    egui::Stroke::new(2.0, egui::Color32::WHITE),
                    egui::StrokeKind::Inside,
                );
            }
            let label = if (s.intensity - 1.0).abs() < 1e-6 {
                s.expression.clone()
            } else {
                format!("{} {:.0}%", s.expression, s.intensity * 100.0)
            };
            lane_painter.with_clip_rect(r.intersect(lane)).text(
                r.left_center() + egui::vec2(6.0, 0.0),
                egui::Align2::LEFT_CENTER,
                label,
                egui::FontId::proportional(13.0),
                egui::Color32::BLACK,
            );
        }
        let x = x_of(view.playhead as f32 + 0.5);
        if x >= rect.left() && x <= rect.right() {
            painter.line_segment(
                [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
                egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 70, 70)),
            );
        }
        if response.hovered()
            && let Some(p) = ui.input(|i| i.pointer.hover_pos())
            && lane.contains(p)
        {
            let f = frame_at(p.x);
            let near_edge = view.segments.iter().any(|s| {
                (p.x - x_of(s.start as f32)).abs() <= EDGE
                    || (p.x - x_of(s.end as f32)).abs() <= EDGE
            });
            ui.ctx().set_cursor_icon(if near_edge {
                egui::CursorIcon::ResizeHorizontal
            } else if view.segments.iter().any(|s| s.contains(f)) {
                egui::CursorIcon::Grab
            } else {
                egui::CursorIcon::Crosshair
            });
        }
        events
    }

    fn draw_ruler(
        &self,
        painter: &egui::Painter,
        ruler: egui::Rect,
        view: &TimelineView<'_>,
        x_of: &dyn Fn(f32) -> f32,
        per_point: f32,
    ) {
        let fps = view.fps.max(1.0) as f32;
        // The smallest step (in frames) whose ticks are at least 80 points apart.
        let steps = [
            1.0,
            2.0,
            5.0,
            10.0,
            fps,
            2.0 * fps,
            5.0 * fps,
            10.0 * fps,
            30.0 * fps,
            60.0 * fps,
            300.0 * fps,
            600.0 * fps,
        ];
        let step = steps
            .iter()
            .copied()
            .find(|s| s / per_point >= 80.0)
            .unwrap_or(600.0 * fps);
        let colour = painter.ctx().global_style().visuals.text_color();
        let mut f = (self.scroll / step).floor() * step;
        while f < view.frames as f32 {
            let x = x_of(f);
            if x > ruler.right() {
                break;
            }
            if x >= ruler.left() {
                painter.line_segment(
                    [
                        egui::pos2(x, ruler.bottom() - 6.0),
                        egui::pos2(x, ruler.bottom()),
                    ],
                    egui::Stroke::new(1.0, colour),
                );
                let t = view
                    .times
                    .get(f as usize)
                    .copied()
                    .unwrap_or(f64::from(f) / view.fps);
                let code = timecode(t, view.fps);
                let code = code.split('.').next().unwrap_or(&code).to_string();
                painter.text(
                    egui::pos2(x + 3.0, ruler.top() + 2.0),
                    egui::Align2::LEFT_TOP,
                    code,
                    egui::FontId::monospace(11.0),
                    colour,
                );
            }
            f += step;
        }
    }
}

fn uv_full() -> egui::Rect {
    egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0))
}

/// The frames segment `index` may occupy: from the end of the one before it to the start of the
/// one after it.
fn gap_around(segments: &[Segment], index: usize, frames: usize) -> (usize, usize) {
    let s = &segments[index];
    let lo = segments
        .iter()
        .filter(|o| o.end <= s.start)
        .map(|o| o.end)
        .max()
        .unwrap_or(0);
    let hi = segments
        .iter()
        .filter(|o| o.start >= s.end)
        .map(|o| o.start)
        .min()
        .unwrap_or(frames);
    (lo, hi)
}

/// The free stretch of frames around `frame` (which no segment covers).
fn free_span(segments: &[Segment], frame: usize, frames: usize) -> (usize, usize) {
    let lo = segments
        .iter()
        .filter(|s| s.end <= frame)
        .map(|s| s.end)
        .max()
        .unwrap_or(0);
    let hi = segments
        .iter()
        .filter(|s| s.start > frame)
        .map(|s| s.start)
        .min()
        .unwrap_or(frames);
    (lo, hi)
}

/// Shortens the eases of a resized segment so that they fit in it.
pub fn fit_eases(s: &mut Segment) {
    let half = (s.end - s.start) / 2;
    s.ease_in = s.ease_in.min(half);
    s.ease_out = s.ease_out.min(half);
}
