//! The warp of a mouth opening into another (the interior of one inner-lip contour shown in
//! another), column by column across the mouth rather than stretched from its centre: along
//! the mouth the columns scale with the corners' distance where the target's mouth is wider
//! (on the same head, as far as the widening is not a smile's: a smile's corners pulled back
//! uncover side teeth, so its columns beyond the donor's corners are left for another interior),
//! and where it is narrower on the same head (the frame's own interior) the teeth keep their
//! size, centred, and the drawn-in lips cover the outer ones (a smile that relaxes hides its
//! side teeth rather than squeezing all of them into the narrower mouth); down a column the
//! teeth keep their size — the upper part of the donor's column (its upper teeth, down to the
//! upper incisors' edge) stays against the upper lip, the rest (the lower teeth) against the
//! lower lip — and where the target opens wider the gap between them is the cavity, as when a
//! jaw drops. A target opening less than the donor squeezes the donor's column to fit. Where
//! the target's upper lip rises higher above its upper incisors' edge than the donor's does (a
//! smile's raised lip), the upper teeth are rigid with the head: the donor's upper row ends at
//! the target's incisor edge and the band it uncovers above it is marked as bare teeth, for
//! the caller to fill with the synthesised teeth.

use super::column_span;

/// A contour's frame: origin at its first corner, `along` toward the other corner, `down`
/// perpendicular (image y grows downward, so for a level mouth it points down).
#[derive(Clone, Debug)]
struct MouthFrame {
    origin: [f32; 2],
    along: [f32; 2],
    down: [f32; 2],
    width: f32,
    /// The contour in this frame: (distance along, distance down).
    local: Vec<[f32; 2]>,
}

impl MouthFrame {
    fn new(contour: &[[f32; 2]], corner: usize) -> Option<Self> {
        let (a, b) = (contour[0], contour[corner]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let width = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if width < 1.0 {
            return None;
        }
        let along = [d[0] / width, d[1] / width];
        let down = [-along[1], along[0]];
        let mut frame = MouthFrame {
            origin: a,
            along,
            down,
            width,
            local: Vec::new(),
        };
        frame.local = contour.iter().map(|&q| frame.to_local(q)).collect();
        Some(frame)
    }

    fn to_local(&self, q: [f32; 2]) -> [f32; 2] {
        let d = [q[0] - self.origin[0], q[1] - self.origin[1]];
        [
            d[0] * self.along[0] + d[1] * self.along[1],
            d[0] * self.down[0] + d[1] * self.down[1],
        ]
    }

    fn to_image(&self, l: [f32; 2]) -> [f32; 2] {
        [
            self.origin[0] + l[0] * self.along[0] + l[1] * self.down[0],
            self.origin[1] + l[0] * self.along[1] + l[1] * self.down[1],
        ]
    }
}

/// Where a target pixel of the opening takes its colour from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Warped {
    /// The donor image point.
    pub at: [f32; 2],
    /// How much of the colour is the cavity's instead (0 … 1): inside the gap a wider target
    /// opens between the two rows.
    pub cavity: f32,
    /// Whether the cavity's colour is the donor's own at its split line (`at`), between its
    /// rows; else the donor's lips meet in this column and the synthesised shade stands in.
    pub cavity_from_donor: bool,
    /// The height (target pixels) of the gap between the donor's rows in this column; 0 where
    /// the donor's column is squeezed to fit or its lips meet.
    pub gap: f32,
    /// How much of the colour is the synthesised teeth instead (0 … 1): inside the band a
    /// raised upper lip uncovers above the donor's upper row where the donor's lip covered all
    /// of its upper teeth (where the donor shows an upper row, the band extends the row's top).
    pub teeth: f32,
    /// How far down its column the pixel is (0 at the upper lip, 1 at the lower).
    pub down: f32,
}

/// What a warp knows of the donor's head where the donor is the frame's own interior.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SameHead {
    /// Donor pixels per target pixel of the head itself (1 for the frame's own interior).
    pub scale: f32,
    /// How much of a wider target's mouth keeps the donor's teeth at that size too (0 … 1),
    /// its columns beyond the donor's corners left for another interior to fill: a smile's
    /// corners, pulled back, uncover side teeth the donor's lips covered, where a stretched
    /// mouth's lips stay over them (0: the donor's columns spread corner to corner).
    pub widened: f32,
}

/// The upper incisors' edge (image pixels) in a donor's frame and in the target's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incisors {
    /// In the donor's image.
    pub donor: [f32; 2],
    /// In the target's image.
    pub target: [f32; 2],
}

/// The warp of a target opening into a donor's (both inner-lip contours in image pixels, same
/// vertex order, `corner` the index of the second mouth corner; the first is index 0).
#[derive(Clone, Debug)]
pub struct OpeningWarp {
    target: MouthFrame,
    donor: MouthFrame,
    /// Donor pixels per target pixel along the mouth.
    scale: f32,
    /// Where the target's first corner lies along the donor's mouth (donor pixels): the
    /// columns are centred on each other.
    offset: f32,
    /// Where the donor's upper teeth end, as a distance down its frame (the upper incisors'
    /// edge); none: the middle of each column.
    split: Option<f32>,
    /// Where the target's upper incisors' edge is, as a distance down its frame; none: the
    /// donor's upper row stays against the target's upper lip.
    target_split: Option<f32>,
}

/// Width (target pixels) of the blend between bare teeth and the donor's upper row.
const BARE_FEATHER: f32 = 1.0;

/// How far (donor pixels) into the donor's upper row bare teeth take their colour from (the
/// crown's top, clear of the lip's blurred edge), and the row's height from which they do
/// alone (below it the synthesised teeth share the band).
const BARE_SOURCE_PX: f32 = 2.0;

/// Width of the blend from a row's inner edge into the cavity, as a fraction of the row's
/// height in the target (at least a pixel): short, as behind a tooth's edge the mouth is dark.
const FEATHER: f32 = 0.2;

/// Gaps (target pixels) between the rows below which no cavity shows, and from which it shows
/// in full.
const GAP_PX: [f32; 2] = [0.5, 2.5];

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl OpeningWarp {
    /// The warp of `target` into `donor`; none when either mouth is too narrow to have a frame.
    /// `incisors`: the upper incisors' edge in the donor's image and in the target's, where
    /// the upper row ends (the teeth above it stay against the upper lip, those below against
    /// the lower lip, and a target lip raised above its edge uncovers bare teeth); none: each
    /// column splits at its middle. `head`: the donor's head where it is known (the frame's own
    /// interior): a narrower target then covers the donor's outer columns instead of squeezing
    /// them in, and a wider one keeps `widened` of their size.
    pub fn new(
        target: &[[f32; 2]],
        donor: &[[f32; 2]],
        corner: usize,
        incisors: Option<Incisors>,
        head: Option<SameHead>,
    ) -> Option<Self> {
        let target = MouthFrame::new(target, corner)?;
        let donor = MouthFrame::new(donor, corner)?;
        let fit = donor.width / target.width;
        let scale = match head {
            Some(h) if fit >= h.scale => h.scale,
            Some(h) => fit + (h.scale - fit) * h.widened.clamp(0.0, 1.0),
            None => fit,
        };
        Some(OpeningWarp {
            scale,
            offset: 0.5 * (donor.width - scale * target.width),
            split: incisors.map(|i| donor.to_local(i.donor)[1]),
            target_split: incisors.map(|i| target.to_local(i.target)[1]),
            target,
            donor,
        })
    }

    /// A donor column within its mouth, clear of its corners by half a pixel.
    fn clamped(&self, a_s: f32) -> f32 {
        a_s.clamp(0.5, (self.donor.width - 0.5).max(0.5))
    }

    /// The donor's column (distance along its mouth) that the target's column at distance `a`
    /// along its own shows; none beyond the donor's corners (a wider target keeping the
    /// donor's teeth at their size), where the donor opens nothing.
    fn donor_column(&self, a: f32) -> Option<f32> {
        let a_s = a * self.scale + self.offset;
        let beyond = self.scale * self.target.width > self.donor.width + 0.5
            && (a_s < 0.0 || a_s > self.donor.width);
        (!beyond).then(|| self.clamped(a_s))
    }

    /// How much of the target's opening the donor's opens in the column of target pixel `q`
    /// (the donor column's height over the target's, in target pixels): 0 where the donor's
    /// lips meet there, none outside the target's columns.
    pub fn column_ratio(&self, q: [f32; 2]) -> Option<f32> {
        let [a, _] = self.target.to_local(q);
        let (d0, d1) = column_span(&self.target.local, a)?;
        let a_s = self.donor_column(a);
        Some(
            a_s.and_then(|a_s| column_span(&self.donor.local, a_s))
                .map_or(0.0, |(s0, s1)| {
                    (s1 - s0) / (self.scale * (d1 - d0)).max(1e-3)
                }),
        )
    }

    /// Where the target pixel `q` takes its colour from; none outside the target's columns.
    pub fn map(&self, q: [f32; 2]) -> Option<Warped> {
        let [a, b] = self.target.to_local(q);
        let (d0, d1) = column_span(&self.target.local, a)?;
        let h_d = (d1 - d0).max(1e-3);
        let down = ((b - d0) / h_d).clamp(0.0, 1.0);
        let a_d = self.donor_column(a);
        let a_s = a_d.unwrap_or_else(|| self.clamped(a * self.scale + self.offset));
        let Some((s0, s1)) = a_d.and_then(|a_s| column_span(&self.donor.local, a_s)) else {
            return Some(Warped {
                at: self.donor.to_image([a_s, 0.0]),
                cavity: 1.0,
                cavity_from_donor: false,
                gap: 0.0,
                teeth: 0.0,
                down,
            });
        };
        let h_s = s1 - s0;
        let k = self.scale;
        let (b_s, cavity, teeth, gap) = if h_d * k <= h_s {
            // The target opens less (in donor pixels): the donor's column squeezed to fit.
            (s0 + (b - d0) * h_s / h_d, 0.0, 0.0, 0.0)
        } else {
            // Each row keeps its size against its lip; the gap between them is the cavity.
            let upper = self.split.map_or(0.5 * h_s, |e| (e - s0).clamp(0.0, h_s));
            let (up, low) = (upper / k, (h_s - upper) / k);
            // The band of upper teeth the target's lip uncovers beyond the donor's upper row:
            // the row then ends at the target's own incisor edge.
            let bare = self
                .target_split
                .map_or(0.0, |e| (e - d0 - up).clamp(0.0, (h_d - up - low).max(0.0)));
            let from_lip = b - d0 - bare;
            // Where the donor shows an upper row its top extends upward; where its lip covered
            // all of its upper teeth, the synthesised ones fill the band.
            let teeth = if bare > 0.0 {
                (1.0 - smoothstep(-BARE_FEATHER, BARE_FEATHER, from_lip))
                    * (1.0 - (upper / BARE_SOURCE_PX).clamp(0.0, 1.0))
            } else {
                0.0
            };
            // The gap a wider target opens between the rows.
            let gap = (h_d - bare - up - low).max(0.0);
            if from_lip < 0.0 {
                // Bare teeth: the top of the donor's upper row, extended.
                (s0 + (0.5 * upper).min(BARE_SOURCE_PX), 0.0, teeth, gap)
            } else if from_lip < up {
                (s0 + from_lip * k, 0.0, teeth, gap)
            } else if d1 - b < low {
                (s1 - (d1 - b) * k, 0.0, teeth, gap)
            } else {
                let (from_up, from_low) = (from_lip - up, d1 - b - low);
                // The cavity takes its colour from the donor's split line
                // (`mouth::gap_colour`), and fades in from the nearer row's edge; a gap of a
                // pixel or so is the lips' meeting line, not a cavity.
                let row = if from_up < from_low { up } else { low };
                let feather = (FEATHER * row).max(1.0);
                let cavity = smoothstep(0.0, feather, from_up.min(from_low))
                    * smoothstep(GAP_PX[0], GAP_PX[1], gap);
                (s0 + upper, cavity, teeth, gap)
            }
        };
        Some(Warped {
            at: self.donor.to_image([a_s, b_s]),
            cavity,
            cavity_from_donor: true,
            gap,
            teeth,
            down,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A diamond-ish mouth 40 px wide, `open` px tall at the middle, centred at (100, 50).
    fn mouth(open: f32) -> Vec<[f32; 2]> {
        let xs = [0.0, 10.0, 20.0, 30.0, 40.0];
        let lift = [0.0, 0.8, 1.0, 0.8, 0.0];
        let mut p: Vec<[f32; 2]> = xs
            .iter()
            .zip(lift)
            .map(|(&x, l)| [80.0 + x, 50.0 - l * open / 2.0])
            .collect();
        for i in (1..4).rev() {
            p.push([80.0 + xs[i], 50.0 + lift[i] * open / 2.0]);
        }
        p
    }

    /// The same incisor edge in donor and target (the source frame's own interior).
    fn same(q: [f32; 2]) -> Incisors {
        Incisors {
            donor: q,
            target: q,
        }
    }

    /// Incisor edges at heights `donor` and `target` of the middle column.
    fn edges(donor: f32, target: f32) -> Incisors {
        Incisors {
            donor: [100.0, donor],
            target: [100.0, target],
        }
    }

    #[test]
    fn a_lip_raised_above_the_incisors_uncovers_bare_teeth_and_the_row_stays_put() {
        // The donor's lip covers all but 2 px of its upper teeth (edge at y 48 in its 46 … 54
        // column); the target's lip rises to 40 over the same edge: 6 px of bare teeth (the
        // top of the donor's row extended), then the donor's 2 px of row ending at the edge,
        // then cavity down to the lower row.
        let (target, donor) = (mouth(20.0), mouth(8.0));
        let warp = OpeningWarp::new(&target, &donor, 4, Some(same([100.0, 48.0])), None).unwrap();
        let bare = warp.map([100.0, 42.0]).unwrap();
        assert!(bare.teeth == 0.0 && bare.cavity == 0.0, "{bare:?}");
        assert!((bare.at[1] - 47.0).abs() < 0.01, "{bare:?}");
        let row = warp.map([100.0, 47.5]).unwrap();
        assert!(
            row.teeth < 0.01 && (row.at[1] - 47.5).abs() < 0.01,
            "{row:?}"
        );
        let gap = warp.map([100.0, 52.0]).unwrap();
        assert!(gap.cavity > 0.99 && gap.teeth == 0.0, "{gap:?}");
        // A donor whose lip covers all of its upper teeth (edge above its lip): the band
        // the target's raised lip uncovers is the synthesised teeth.
        let warp = OpeningWarp::new(&target, &donor, 4, Some(same([100.0, 45.0])), None).unwrap();
        let bare = warp.map([100.0, 42.0]).unwrap();
        assert_eq!((bare.teeth, bare.cavity), (1.0, 0.0), "{bare:?}");
        assert!(warp.map([100.0, 46.0]).unwrap().teeth < 0.01);
        // A target edge at the donor's row's end (no lip raised over it): no bare teeth.
        let warp = OpeningWarp::new(&target, &donor, 4, Some(edges(48.0, 42.0)), None).unwrap();
        assert!((0..20).all(|k| {
            let m = warp.map([100.0, 40.5 + k as f32]).unwrap();
            m.teeth == 0.0 && (k > 1 || (m.at[1] - (46.0 + (k as f32 + 0.5))).abs() < 0.01)
        }));
    }

    #[test]
    fn a_wider_opening_keeps_the_rows_and_opens_a_cavity_between_them() {
        let (target, donor) = (mouth(20.0), mouth(8.0));
        let warp = OpeningWarp::new(&target, &donor, 4, None, None).unwrap();
        // Just below the upper lip: the donor's pixel just below its upper lip, no cavity.
        let top = warp.map([100.0, 41.0]).unwrap();
        assert!((top.at[1] - 47.0).abs() < 0.01, "{top:?}");
        assert_eq!(top.cavity, 0.0);
        // The same against the lower lip.
        let bottom = warp.map([100.0, 59.0]).unwrap();
        assert!((bottom.at[1] - 53.0).abs() < 0.01, "{bottom:?}");
        // The middle is cavity, the opening's colour taken from the donor's middle.
        let middle = warp.map([100.0, 50.0]).unwrap();
        assert_eq!(middle.cavity, 1.0);
        assert!((middle.down - 0.5).abs() < 0.01);
    }

    #[test]
    fn the_column_ratio_compares_the_openings_column_by_column() {
        let warp = OpeningWarp::new(&mouth(20.0), &mouth(8.0), 4, None, None).unwrap();
        let r = warp.column_ratio([100.0, 50.0]).unwrap();
        assert!((r - 0.4).abs() < 0.01, "{r}");
        assert!(warp.column_ratio([140.0, 50.0]).is_none());
    }

    #[test]
    fn a_narrower_opening_squeezes_the_donor_column() {
        let (target, donor) = (mouth(8.0), mouth(20.0));
        let warp = OpeningWarp::new(&target, &donor, 4, None, None).unwrap();
        for (y, expect) in [(46.0, 40.0), (50.0, 50.0), (54.0, 60.0)] {
            let w = warp.map([100.0, y]).unwrap();
            assert!((w.at[1] - expect).abs() < 0.01, "{y}: {w:?}");
            assert_eq!(w.cavity, 0.0);
        }
    }

    #[test]
    fn a_narrower_mouth_on_the_same_head_covers_its_outer_teeth_and_keeps_their_size() {
        // The donor's mouth is 40 px wide, the target's 30 px (its corners drawn in, as when a
        // smile relaxes), on the same head: the teeth keep their size along the mouth, centred
        // on each other, so the donor's outer 5 px on each side are under the target's lips.
        let donor = mouth(10.0);
        let target: Vec<[f32; 2]> = donor
            .iter()
            .map(|&[x, y]| [100.0 + 0.75 * (x - 100.0), y])
            .collect();
        let head = |widened| {
            Some(SameHead {
                scale: 1.0,
                widened,
            })
        };
        let rigid = OpeningWarp::new(&target, &donor, 4, None, head(0.0)).unwrap();
        for x in [86.0, 100.0, 113.0] {
            let w = rigid.map([x, 50.0]).unwrap();
            assert!((w.at[0] - x).abs() < 0.01, "{x}: {w:?}");
        }
        // Without the head's scale (another frame's interior) the donor's columns are spread
        // over the target's, corner to corner.
        let spread = OpeningWarp::new(&target, &donor, 4, None, None).unwrap();
        let w = spread.map([86.0, 50.0]).unwrap();
        assert!((w.at[0] - (80.0 + 1.0 / 0.75)).abs() < 0.01, "{w:?}");
        // A wider target on the same head spreads the donor's columns over it (a stretched
        // mouth) …
        let wide = OpeningWarp::new(&donor, &target, 4, None, head(0.0)).unwrap();
        let w = wide.map([81.0, 50.0]).unwrap();
        assert!((w.at[0] - 85.75).abs() < 0.01, "{w:?}");
        // … or, smiling, keeps the teeth at their size: the donor's columns stay where they
        // are and the target's outer 5 px on each side lie beyond the donor's corners, where
        // the donor opens nothing.
        let smile = OpeningWarp::new(&donor, &target, 4, None, head(1.0)).unwrap();
        for x in [90.0, 100.0, 108.0] {
            let w = smile.map([x, 50.0]).unwrap();
            assert!((w.at[0] - x).abs() < 0.01, "{x}: {w:?}");
        }
        assert_eq!(smile.column_ratio([82.0, 50.0]), Some(0.0));
        let half = OpeningWarp::new(&donor, &target, 4, None, head(0.5)).unwrap();
        let w = half.map([90.0, 50.0]).unwrap();
        assert!((w.at[0] - 0.5 * (92.5 + 90.0)).abs() < 0.01, "{w:?}");
    }

    #[test]
    fn a_tilted_mouth_is_warped_along_its_own_axis() {
        // The donor is the target turned by 30° about its first corner.
        let target = mouth(12.0);
        let (c, s) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
        let o = target[0];
        let turn = |q: [f32; 2]| {
            let d = [q[0] - o[0], q[1] - o[1]];
            [o[0] + c * d[0] - s * d[1], o[1] + s * d[0] + c * d[1]]
        };
        let donor: Vec<[f32; 2]> = target.iter().map(|&q| turn(q)).collect();
        let warp = OpeningWarp::new(&target, &donor, 4, None, None).unwrap();
        for q in [[100.0, 47.0], [90.0, 52.0], [110.0, 50.0]] {
            let w = warp.map(q).unwrap();
            let want = turn(q);
            assert!(
                (w.at[0] - want[0]).abs() < 0.01 && (w.at[1] - want[1]).abs() < 0.01,
                "{q:?}: {w:?} vs {want:?}"
            );
        }
    }

    #[test]
    fn the_rows_split_at_the_donors_incisor_edge() {
        // The donor shows its upper teeth alone (their edge under its lower lip, at y 54 of
        // its 46 … 54 column): opened wider (a dropped jaw: the target's lip as high over its
        // incisors as the donor's), they all stay against the upper lip at their size, and the
        // lower lip borders the cavity, not a repeat of the teeth's lower half.
        let (target, donor) = (mouth(20.0), mouth(8.0));
        let warp = OpeningWarp::new(&target, &donor, 4, Some(edges(55.0, 48.0)), None).unwrap();
        let upper = warp.map([100.0, 47.0]).unwrap();
        assert!((upper.at[1] - 53.0).abs() < 0.01, "{upper:?}");
        assert_eq!(upper.cavity, 0.0);
        let above_lower_lip = warp.map([100.0, 58.0]).unwrap();
        assert!(above_lower_lip.cavity > 0.99, "{above_lower_lip:?}");
        // An edge 2 px below the donor's upper lip: 2 px of upper row, 6 px of lower.
        let warp = OpeningWarp::new(&target, &donor, 4, Some(edges(48.0, 42.0)), None).unwrap();
        let lower = warp.map([100.0, 55.0]).unwrap();
        assert!((lower.at[1] - 49.0).abs() < 0.01, "{lower:?}");
        assert_eq!(lower.cavity, 0.0);
        let gap = warp.map([100.0, 45.0]).unwrap();
        assert!(
            gap.cavity > 0.99 && (gap.at[1] - 48.0).abs() < 0.01,
            "{gap:?}"
        );
    }
}
