//! Timeline arithmetic: times typed by the user (frames, seconds, timecode) to frame numbers,
//! and the ease-in / ease-out envelope of a segment.

use crate::project::Segment;

/// A frame number from text: `120` (frames), `1.5s` (seconds, to the frame whose presentation
/// time is nearest), or `HH:MM:SS:FF` (timecode at the nominal rate `fps`). `frame_times` are
/// the video's presentation times in seconds from the first frame.
pub fn parse_time(text: &str, frame_times: &[f64], fps: f64) -> Result<usize, String> {
    let t = text.trim();
    let bad = || {
        format!(
            "`{text}` is not a time: give frames (120), seconds (1.5s) or timecode (00:00:01:12)"
        )
    };
    if let Some(seconds) = t.strip_suffix('s') {
        let s: f64 = seconds.trim().parse().map_err(|_| bad())?;
        if !s.is_finite() || s < 0.0 {
            return Err(bad());
        }
        return Ok(nearest_frame(s, frame_times, fps));
    }
    if t.contains(':') {
        let parts: Vec<u64> = t
            .split(':')
            .map(|p| p.parse::<u64>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let [h, m, s, f] = parts[..] else {
            return Err(bad());
        };
        let per_second = fps.round().max(1.0) as u64;
        if m >= 60 || s >= 60 || f >= per_second {
            return Err(format!(
                "`{text}`: minutes and seconds run to 59 and frames to {} at {fps:.3} fps",
                per_second - 1
            ));
        }
        return Ok(((h * 3600 + m * 60 + s) * per_second + f) as usize);
    }
    t.parse::<usize>().map_err(|_| bad())
}

/// A duration from text, in frames: `12` (frames), `0.5s` (seconds at the nominal rate) or a
/// timecode.
pub fn parse_duration(text: &str, fps: f64) -> Result<usize, String> {
    let t = text.trim();
    if let Some(seconds) = t.strip_suffix('s') {
        let s: f64 = seconds.trim().parse().map_err(|_| {
            format!("`{text}` is not a duration: give frames (12) or seconds (0.5s)")
        })?;
        if !s.is_finite() || s < 0.0 {
            return Err(format!("`{text}`: a duration cannot be negative"));
        }
        return Ok((s * fps).round() as usize);
    }
    parse_time(t, &[], fps)
}

fn nearest_frame(seconds: f64, frame_times: &[f64], fps: f64) -> usize {
    if frame_times.is_empty() {
        return (seconds * fps).round() as usize;
    }
    let after = frame_times.partition_point(|&x| x < seconds);
    if after == frame_times.len() {
        // Past the last frame: count on at the nominal rate (the caller checks the range).
        let last = frame_times.len() - 1;
        return last + ((seconds - frame_times[last]) * fps).round() as usize;
    }
    if after > 0 && seconds - frame_times[after - 1] <= frame_times[after] - seconds {
        after - 1
    } else {
        after
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The segment's intensity as the share of the change applied: intensity ^ this. Face readers
/// answer a partial change less than in proportion (MediaPipe's blendshape network read half of
/// a calibrated smile's change as 34–42 % of its reading on three faces, docs/QUALITY.md), so
/// intensity 0.5 applies 0.59 of the change and reads about half.
pub const INTENSITY_EXPONENT: f64 = 0.75;

/// The smoothstep ramp of a segment at `frame`: over the first `ease_in` and the last
/// `ease_out` frames (0 outside the segment). An eased ramp is never 0 on a segment frame and
/// rises in ease + 1 small steps, so an eased segment starts and ends without a jump.
fn ramp(segment: &Segment, frame: usize) -> f64 {
    if frame < segment.start || frame >= segment.end {
        return 0.0;
    }
    let ramp = |steps_in: usize, ease: usize| {
        if ease == 0 {
            1.0
        } else {
            smoothstep(steps_in as f64 / (ease as f64 + 1.0))
        }
    };
    let rise = ramp(frame - segment.start + 1, segment.ease_in);
    let fall = ramp(segment.end - frame, segment.ease_out);
    rise.min(fall)
}

/// How much of the segment's change frame `frame` gets, in [0, 1]: the intensity (through
/// [`INTENSITY_EXPONENT`]) times the ease ramp.
pub fn envelope(segment: &Segment, frame: usize) -> f64 {
    f64::from(segment.intensity.clamp(0.0, 1.0)).powf(INTENSITY_EXPONENT) * ramp(segment, frame)
}

/// How much of the segment's change a viewer should see at `frame`: the intensity times the
/// ease ramp (what [`envelope`] applies, as read).
pub fn perceived(segment: &Segment, frame: usize) -> f64 {
    f64::from(segment.intensity.clamp(0.0, 1.0)) * ramp(segment, frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn segment(start: usize, end: usize, ease_in: usize, ease_out: usize) -> Segment {
        Segment {
            start,
            end,
            expression: "happy".into(),
            intensity: 1.0,
            ease_in,
            ease_out,
            source: None,
        }
    }

    #[test]
    fn times_parse_as_frames_seconds_and_timecode() {
        let times: Vec<f64> = (0..100).map(|i| f64::from(i) / 25.0).collect();
        assert_eq!(parse_time("37", &times, 25.0), Ok(37));
        assert_eq!(parse_time("1.49s", &times, 25.0), Ok(37));
        assert_eq!(parse_time("1.52s", &times, 25.0), Ok(38));
        assert_eq!(parse_time("00:00:01:12", &times, 25.0), Ok(37));
        assert_eq!(parse_time("00:01:00:00", &times, 25.0), Ok(1500));
        assert!(parse_time("00:00:01:25", &times, 25.0).is_err());
        assert!(parse_time("-1s", &times, 25.0).is_err());
        assert!(parse_time("soon", &times, 25.0).is_err());
        assert_eq!(parse_duration("0.5s", 25.0), Ok(13));
        assert_eq!(parse_duration("7", 25.0), Ok(7));
    }

    #[test]
    fn the_envelope_ramps_without_jumps_and_is_zero_outside() {
        let s = segment(10, 30, 5, 4);
        assert_eq!(envelope(&s, 9), 0.0);
        assert_eq!(envelope(&s, 30), 0.0);
        assert!(envelope(&s, 10) > 0.0 && envelope(&s, 10) < 0.1);
        assert!(envelope(&s, 29) > 0.0 && envelope(&s, 29) < 0.15);
        assert_eq!(envelope(&s, 20), 1.0);
        let steps: Vec<f64> = (9..=30).map(|f| envelope(&s, f)).collect();
        let biggest = steps
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(biggest < 0.3, "largest step {biggest}");
        // Without easing the segment switches on at its first frame.
        assert_eq!(envelope(&segment(10, 30, 0, 0), 10), 1.0);
        // Half intensity applies 0.59 of the change, to be seen as half.
        let half = Segment {
            intensity: 0.5,
            ..segment(10, 30, 0, 0)
        };
        assert!((envelope(&half, 20) - 0.5f64.powf(0.75)).abs() < 1e-12);
        assert_eq!(perceived(&half, 20), 0.5);
    }
}
