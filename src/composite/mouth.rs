//! Mouth interiors retrieved from the clip itself (Face2Face's mouth retrieval, Thies et al.
//! 2016): where the target opens the lips beyond the source frame, the interior (teeth, tongue,
//! cavity) comes from the clip's frame whose inner-lip shape and head pose match the target best,
//! warped into the target's inner-lip contour and colour-matched to the frame.
//!
//! A bank holds a few donor frames spread over the clip's mouth shapes (farthest-point sampling
//! from the widest opening). Which donor a frame takes depends on nothing but its target shape
//! and pose, and the two best donors cross-fade where their costs meet, so the choice changes
//! only as smoothly as the target does: preview and export agree, and a switch never flickers.

use image::RgbImage;

use crate::face::rig::Rig;
use crate::face::topology::{INNER_LIP_LOWER, INNER_LIP_UPPER, OUTER_LIP_LOWER, OUTER_LIP_UPPER};
use crate::fit::Pose;

use super::interior::cavity;
use super::opening::{Incisors, OpeningWarp, Warped};

/// Donor frames a bank keeps at most.
pub const DONORS: usize = 8;

/// A donor opens its lips at least this fraction of the clip's widest opening.
const MIN_OPENING: f32 = 0.3;

/// The smallest inner-lip area (model space, cm²) that counts as open lips.
pub const OPEN_AREA_CM2: f32 = 0.05;

/// Head rotation difference (degrees) that costs as much as 1 mm of mean contour distance.
const DEGREES_PER_MM: f32 = 5.0;

/// Two donors cross-fade while the second's cost exceeds the best's by less than this fraction of it.
const FADE_BAND: f32 = 3.0;

/// The index of the second mouth corner in [`inner_lip_loop`] (the first is 0).
pub const INNER_CORNER: usize = INNER_LIP_UPPER.len() - 1;

/// The inner-lip contour as one closed loop of vertex ids (upper lip left → right, lower lip
/// right → left).
pub fn inner_lip_loop() -> Vec<usize> {
    closed_loop(&INNER_LIP_UPPER, &INNER_LIP_LOWER)
}

/// The outer-lip contour as one closed loop of vertex ids.
pub fn outer_lip_loop() -> Vec<usize> {
    closed_loop(&OUTER_LIP_UPPER, &OUTER_LIP_LOWER)
}

/// A closed loop of vertex ids: `upper` corner to corner, then `lower` back without its corners.
pub fn closed_loop(upper: &[usize], lower: &[usize]) -> Vec<usize> {
    let mut ids = upper.to_vec();
    ids.extend(lower.iter().rev().skip(1).take(lower.len() - 2));
    ids
}

/// Area of a closed polygon.
pub fn polygon_area(p: &[[f32; 2]]) -> f32 {
    let mut a = 0.0;
    for i in 0..p.len() {
        let (u, v) = (p[i], p[(i + 1) % p.len()]);
        a += u[0] * v[1] - v[0] * u[1];
    }
    0.5 * a.abs()
}

/// Whether `q` lies inside the polygon `p` (even-odd rule).
pub fn inside(q: [f32; 2], p: &[[f32; 2]]) -> bool {
    let mut odd = false;
    let mut j = p.len() - 1;
    for i in 0..p.len() {
        let (a, b) = (p[i], p[j]);
        if (a[1] > q[1]) != (b[1] > q[1])
            && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            odd = !odd;
        }
        j = i;
    }
    odd
}

/// A face's mouth shape in its own (unposed) frame: the inner-lip contour's x, y in cm.
#[derive(Clone, Debug, PartialEq)]
pub struct MouthShape {
    /// Inner-lip contour ([`inner_lip_loop`] order), model space, cm.
    pub contour: Vec<[f32; 2]>,
    /// Head yaw and pitch, degrees.
    pub turn: [f32; 2],
}

impl MouthShape {
    /// The mouth shape of `weights` on `rig` under `pose`.
    pub fn of(rig: &Rig, weights: &[f32], pose: &Pose) -> Self {
        Self::of_vertices(&rig.shape(weights), pose)
    }

    /// The mouth shape of a face's vertices (model space) under `pose`.
    pub fn of_vertices(shape: &[[f32; 3]], pose: &Pose) -> Self {
        MouthShape {
            contour: inner_lip_loop()
                .iter()
                .map(|&i| [shape[i][0], shape[i][1]])
                .collect(),
            turn: [pose.rotation_deg[0] as f32, pose.rotation_deg[1] as f32],
        }
    }

    /// The opening's area, cm².
    pub fn area(&self) -> f32 {
        polygon_area(&self.contour)
    }

    /// How unlike `other` this shape is, in mm: the contours' root-mean-square distance plus
    /// the head rotation difference at [`DEGREES_PER_MM`].
    pub fn cost(&self, other: &MouthShape) -> f32 {
        let n = self.contour.len().max(1) as f32;
        let sq: f32 = self
            .contour
            .iter()
            .zip(&other.contour)
            .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
            .sum();
        let contour_mm = 10.0 * (sq / n).sqrt();
        let turn = ((self.turn[0] - other.turn[0]).powi(2)
            + (self.turn[1] - other.turn[1]).powi(2))
        .sqrt();
        contour_mm + turn / DEGREES_PER_MM
    }
}

/// The donors of a clip among its tracked frames (`(frame, shape)`): up to [`DONORS`] frames
/// whose lips open at least [`MIN_OPENING`] of the widest opening, spread over the shapes by
/// farthest-point sampling from the widest. Empty when the clip never opens its mouth.
pub fn choose_donors(frames: &[(usize, MouthShape)]) -> Vec<usize> {
    let widest = frames.iter().map(|(_, s)| s.area()).fold(0.0f32, f32::max);
    let floor = (MIN_OPENING * widest).max(OPEN_AREA_CM2);
    let open: Vec<&(usize, MouthShape)> =
        frames.iter().filter(|(_, s)| s.area() >= floor).collect();
    let Some(first) = open.iter().max_by(|a, b| a.1.area().total_cmp(&b.1.area())) else {
        return Vec::new();
    };
    let mut chosen = vec![*first];
    while chosen.len() < DONORS {
        let far = open
            .iter()
            .map(|c| {
                let d = chosen
                    .iter()
                    .map(|p| p.1.cost(&c.1))
                    .fold(f32::MAX, f32::min);
                (c, d)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match far {
            // Shapes within a millimetre of a chosen one add nothing.
            Some((c, d)) if d > 1.0 => chosen.push(*c),
            _ => break,
        }
    }
    let mut ids: Vec<usize> = chosen.iter().map(|(i, _)| *i).collect();
    ids.sort_unstable();
    ids
}

/// One donor frame's mouth.
#[derive(Clone, Debug)]
pub struct MouthDonor {
    /// The donor's frame number.
    pub frame: usize,
    /// Its mouth shape.
    pub shape: MouthShape,
    /// The frame cropped around its mouth.
    crop: RgbImage,
    /// The inner-lip contour in crop pixels.
    contour: Vec<[f32; 2]>,
    /// The upper incisors' edge in crop pixels (where its upper teeth row ends).
    incisors: [f32; 2],
    /// Mean colour of the lips (between the inner and the outer contour).
    lips: [f32; 3],
}

impl MouthDonor {
    /// A donor from its decoded frame, its shape, its posed mesh's image points and where its
    /// upper incisors' edge is in the image.
    pub fn new(
        frame: usize,
        image: &RgbImage,
        shape: MouthShape,
        xy: &[[f32; 2]],
        incisors: [f32; 2],
    ) -> Self {
        let outer: Vec<[f32; 2]> = outer_lip_loop().iter().map(|&i| xy[i]).collect();
        let inner: Vec<[f32; 2]> = inner_lip_loop().iter().map(|&i| xy[i]).collect();
        let (lo, hi) = super::bounds(&outer);
        let pad = 4.0;
        let x0 = (lo[0] - pad).floor().max(0.0) as u32;
        let y0 = (lo[1] - pad).floor().max(0.0) as u32;
        let x1 = ((hi[0] + pad).ceil() as u32).clamp(x0 + 1, image.width());
        let y1 = ((hi[1] + pad).ceil() as u32).clamp(y0 + 1, image.height());
        let crop = image::imageops::crop_imm(image, x0, y0, x1 - x0, y1 - y0).to_image();
        let origin = [x0 as f32, y0 as f32];
        MouthDonor {
            frame,
            shape,
            lips: lip_colour(image, &outer, &inner),
            contour: inner
                .iter()
                .map(|q| [q[0] - origin[0], q[1] - origin[1]])
                .collect(),
            incisors: [incisors[0] - origin[0], incisors[1] - origin[1]],
            crop,
        }
    }

    /// The donor's colour at point `p` of its crop, scaled by `gain`.
    fn colour_at(&self, p: [f32; 2], gain: [f32; 3]) -> [f32; 3] {
        let s = super::bilinear(&self.crop, p[0], p[1]);
        std::array::from_fn(|k| s[k] * gain[k])
    }
}

/// Mean colour of the pixels inside `outer` and outside `inner` (the lips).
pub fn lip_colour(image: &RgbImage, outer: &[[f32; 2]], inner: &[[f32; 2]]) -> [f32; 3] {
    let (lo, hi) = super::bounds(outer);
    let (mut sum, mut n) = ([0.0f32; 3], 0.0f32);
    let x0 = lo[0].floor().max(0.0) as u32;
    let y0 = lo[1].floor().max(0.0) as u32;
    let x1 = (hi[0].ceil().max(0.0) as u32).min(image.width());
    let y1 = (hi[1].ceil().max(0.0) as u32).min(image.height());
    for y in y0..y1 {
        for x in x0..x1 {
            let q = [x as f32 + 0.5, y as f32 + 0.5];
            if inside(q, outer) && !inside(q, inner) {
                let p = image.get_pixel(x, y).0;
                for k in 0..3 {
                    sum[k] += f32::from(p[k]);
                }
                n += 1.0;
            }
        }
    }
    if n == 0.0 {
        return [128.0; 3];
    }
    sum.map(|s| s / n)
}

/// A clip's donor mouths.
#[derive(Clone, Debug, Default)]
pub struct MouthBank {
    donors: Vec<MouthDonor>,
}

/// The donors one frame's interior comes from, with their weights (summing to 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Retrieval {
    /// (donor index, weight), best first.
    pub donors: Vec<(usize, f32)>,
}

impl MouthBank {
    /// A bank of these donors.
    pub fn new(donors: Vec<MouthDonor>) -> Self {
        MouthBank { donors }
    }

    /// The bank's donors.
    pub fn donors(&self) -> &[MouthDonor] {
        &self.donors
    }

    /// The donors whose interior best fits `target`: the best, cross-faded with the second
    /// while its cost is within [`FADE_BAND`] of the best's. None when the bank is empty.
    pub fn retrieve(&self, target: &MouthShape) -> Option<Retrieval> {
        let mut costs: Vec<(usize, f32)> = self
            .donors
            .iter()
            .enumerate()
            .map(|(i, d)| (i, d.shape.cost(target)))
            .collect();
        costs.sort_by(|a, b| a.1.total_cmp(&b.1));
        let &(best, c1) = costs.first()?;
        let Some(&(second, c2)) = costs.get(1) else {
            return Some(Retrieval {
                donors: vec![(best, 1.0)],
            });
        };
        // At equal costs the two share evenly; the second fades out as its cost grows to
        // (1 + FADE_BAND) times the best's.
        let gap = (c2 - c1) / (FADE_BAND * c1).max(1e-3);
        let w2 = 0.5 * (1.0 - gap).clamp(0.0, 1.0);
        let mut donors = vec![(best, 1.0 - w2)];
        if w2 > 0.0 {
            donors.push((second, w2));
        }
        Some(Retrieval { donors })
    }

    /// The warps of a target opening (`target`: its inner-lip contour in image pixels, with
    /// its upper incisors' edge at `incisors`) into the retrieved donors' openings, one per
    /// donor of `r`.
    pub fn warps(
        &self,
        r: &Retrieval,
        target: &[[f32; 2]],
        incisors: [f32; 2],
    ) -> Vec<Option<OpeningWarp>> {
        r.donors
            .iter()
            .map(|&(i, _)| {
                let d = &self.donors[i];
                let edges = Incisors {
                    donor: d.incisors,
                    target: incisors,
                };
                OpeningWarp::new(target, &d.contour, INNER_CORNER, Some(edges), None)
            })
            .collect()
    }

    /// The colour of the retrieved interior at target pixel `q`, each donor's colour scaled so
    /// that its lips match `lips` (the frame's own lip colour); where the target opens beyond a
    /// donor, the cavity between its rows, and `teeth` where its raised lip uncovers bare teeth.
    pub fn sample(
        &self,
        r: &Retrieval,
        warps: &[Option<OpeningWarp>],
        q: [f32; 2],
        lips: [f32; 3],
        teeth: [f32; 3],
    ) -> [f32; 3] {
        let mut out = [0.0f32; 3];
        for (&(i, w), warp) in r.donors.iter().zip(warps) {
            let d = &self.donors[i];
            let gain = std::array::from_fn(|k| (lips[k] / d.lips[k].max(1.0)).clamp(0.6, 1.6));
            let c = match warp.as_ref().and_then(|warp| warp.map(q)) {
                Some(m) => mix(
                    mix(
                        d.colour_at(m.at, gain),
                        gap_colour(|p| d.colour_at(p, gain), &m, lips),
                        m.cavity,
                    ),
                    teeth,
                    m.teeth,
                ),
                None => cavity(0.5, lips),
            };
            for k in 0..3 {
                out[k] += w * c[k];
            }
        }
        out
    }
}

/// How far (pixels, up and down the image) around a donor's split line the cavity's colour is
/// averaged.
const GAP_SEARCH_PX: i32 = 2;

/// The lightest a cavity taken from a donor may be, as a fraction of the lips' colour per
/// channel (a real open mouth on d20 reads about half its lips' red).
const GAP_LIGHTEST: f32 = 0.6;

/// The gap's shade, as a fraction of the lips' colour, where the donor's split lies on its
/// teeth (its mean there as light as the lips or lighter: no darkness of its own to show): a dark
/// line between parted teeth rows. Capped at [`GAP_LIGHTEST`] instead, the gap between the
/// bundled astronaut's parted teeth was a flat mauve-grey band.
const GAP_BETWEEN_TEETH: f32 = 0.3;

/// Gap heights (target pixels) up to which the cavity is the donor's own colour, and from which
/// it takes the synthesised cavity's shading down the opening (the dark under the upper lip of
/// a dropped jaw's deep mouth).
const GAP_DEEP_PX: [f32; 2] = [3.0, 8.0];

/// The colour of the cavity a target opening wider than its donor shows at `m` (`sample` reads
/// the donor). Between the donor's rows it is the donor's own mean colour within
/// [`GAP_SEARCH_PX`] of its split line (the real mouth's darkness in this light), no lighter than
/// [`GAP_LIGHTEST`] of the lips (a split on the teeth does not smear them into the gap, and
/// takes [`GAP_BETWEEN_TEETH`] of the lips as the split turns from cavity to teeth); a deeper
/// gap ([`GAP_DEEP_PX`]) takes the synthesised cavity's shading down the opening on that colour
/// (under the upper lip 0.44 of it, from halfway down the colour itself); where the donor's lips
/// meet, the synthesised shade itself. The synthesised shade alone drew a gap of a pixel or two
/// as a black line across a real open mouth, whose darkness reads several times lighter, and
/// made the interior flicker as gaps opened and closed under speech.
pub fn gap_colour(sample: impl Fn([f32; 2]) -> [f32; 3], m: &Warped, lips: [f32; 3]) -> [f32; 3] {
    if !m.cavity_from_donor {
        return cavity(m.down, lips);
    }
    let mut sum = [0.0f32; 3];
    for dy in -GAP_SEARCH_PX..=GAP_SEARCH_PX {
        let c = sample([m.at[0], m.at[1] + dy as f32]);
        for k in 0..3 {
            sum[k] += c[k];
        }
    }
    let n = (2 * GAP_SEARCH_PX + 1) as f32;
    let mean = sum.map(|v| v / n);
    // How teeth-like the split is: 0 at the lightest cavity, 1 from the lips' own luminance up.
    let ratio = super::luminance(mean) / super::luminance(lips).max(1e-3);
    let teeth = ((ratio - GAP_LIGHTEST) / (1.0 - GAP_LIGHTEST)).clamp(0.0, 1.0);
    let own: [f32; 3] = std::array::from_fn(|k| {
        let capped = mean[k].min(GAP_LIGHTEST * lips[k]);
        capped + teeth * (GAP_BETWEEN_TEETH * lips[k] - capped)
    });
    let deep = ((m.gap - GAP_DEEP_PX[0]) / (GAP_DEEP_PX[1] - GAP_DEEP_PX[0])).clamp(0.0, 1.0);
    let shading = (cavity(m.down, [1.0; 3])[0] / cavity(0.5, [1.0; 3])[0]).min(1.0);
    own.map(|c| c * (1.0 - deep * (1.0 - shading)))
}

/// `a` with a share `t` of `b`.
pub fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    std::array::from_fn(|k| a[k] + t * (b[k] - a[k]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(open: f32, yaw: f32) -> MouthShape {
        // A diamond opening `open` cm tall and 4 cm wide around the origin.
        let n = inner_lip_loop().len();
        let contour = (0..n)
            .map(|i| {
                let a = std::f32::consts::TAU * i as f32 / n as f32;
                [2.0 * a.cos(), 0.5 * open * a.sin()]
            })
            .collect();
        MouthShape {
            contour,
            turn: [yaw, 0.0],
        }
    }

    #[test]
    fn donors_spread_over_the_open_shapes_and_skip_closed_mouths() {
        let frames: Vec<(usize, MouthShape)> = (0..100)
            .map(|i| (i, shape(0.02 * (i % 50) as f32, 0.0)))
            .collect();
        let donors = choose_donors(&frames);
        assert!(donors.len() >= 2 && donors.len() <= DONORS);
        let open: Vec<f32> = donors.iter().map(|&i| frames[i].1.area()).collect();
        let widest = frames.iter().map(|f| f.1.area()).fold(0.0, f32::max);
        assert!(open.iter().all(|&a| a >= MIN_OPENING * widest));
        assert!(open.contains(&widest));
        let closed: Vec<(usize, MouthShape)> = (0..10).map(|i| (i, shape(0.0, 0.0))).collect();
        assert!(choose_donors(&closed).is_empty());
    }

    #[test]
    fn a_gap_between_the_rows_takes_the_donors_own_darkness() {
        let lips = [110.0, 50.0, 45.0];
        let gap = |at: [f32; 2], from_donor: bool| Warped {
            at,
            cavity: 1.0,
            cavity_from_donor: from_donor,
            gap: 2.0,
            teeth: 0.0,
            down: 0.05,
        };
        // A real open mouth's darkness, rows 8–12 (about half the lips' red), lighter than the
        // synthesised cavity's shade under the upper lip, which drew a black line across it.
        let donor = |p: [f32; 2]| {
            if (8.0..13.0).contains(&p[1]) {
                [55.0, 12.0, 13.0]
            } else {
                [230.0, 225.0, 215.0]
            }
        };
        let dark = gap_colour(donor, &gap([4.0, 10.0], true), lips);
        assert_eq!(dark, [55.0, 12.0, 13.0]);
        assert!(dark[0] > 3.0 * cavity(0.05, lips)[0]);
        // A split on the teeth does not smear them into the gap: a dark line between the rows,
        // 30 % of the lips (capped at 60 % of them it was a flat grey band).
        let toothy = gap_colour(donor, &gap([4.0, 20.0], true), lips);
        assert!(
            toothy
                .iter()
                .zip([33.0, 15.0, 13.5])
                .all(|(a, b)| (a - b).abs() < 1e-4),
            "{toothy:?}"
        );
        // Where the donor's lips meet there is nothing to take: the synthesised shade.
        assert_eq!(
            gap_colour(donor, &gap([4.0, 10.0], false), lips),
            cavity(0.05, lips)
        );
        // A dropped jaw's deep gap is shaded down the opening: darker under the upper lip,
        // the donor's own colour from the middle down.
        let deep = |height, down| Warped {
            gap: height,
            down,
            ..gap([4.0, 10.0], true)
        };
        let under_lip = cavity(0.05, lips)[0] / cavity(0.5, lips)[0];
        assert!(under_lip > 0.4 && under_lip < 0.5);
        let top = gap_colour(donor, &deep(8.0, 0.05), lips);
        assert!((top[0] - under_lip * 55.0).abs() < 1e-3, "{top:?}");
        assert_eq!(gap_colour(donor, &deep(8.0, 0.7), lips), dark);
        let half = gap_colour(donor, &deep(5.5, 0.05), lips);
        assert!(
            (half[0] - 0.5 * (1.0 + under_lip) * 55.0).abs() < 1e-3,
            "{half:?}"
        );
    }

    #[test]
    fn retrieval_is_continuous_in_the_target_shape() {
        assert!(MouthBank::default().retrieve(&shape(0.5, 0.0)).is_none());
        let donor = |frame, open| MouthDonor {
            frame,
            shape: shape(open, 0.0),
            crop: RgbImage::new(8, 8),
            contour: vec![[0.0, 0.0]; inner_lip_loop().len()],
            incisors: [0.0, 0.0],
            lips: [128.0; 3],
        };
        let bank = MouthBank::new(vec![donor(3, 0.4), donor(9, 0.9)]);
        // A target sweeping from one donor's shape to the other's moves the weight over
        // without a jump, and each end takes its own donor alone.
        let weight_of_first = |open: f32| {
            let r = bank.retrieve(&shape(open, 0.0)).unwrap();
            let total: f32 = r.donors.iter().map(|d| d.1).sum();
            assert!((total - 1.0).abs() < 1e-5);
            r.donors.iter().find(|d| d.0 == 0).map_or(0.0, |d| d.1)
        };
        assert_eq!(weight_of_first(0.4), 1.0);
        assert_eq!(weight_of_first(0.9), 0.0);
        let mut last = 1.0;
        for k in 1..=50 {
            let w = weight_of_first(0.4 + 0.01 * k as f32);
            assert!(w <= last + 1e-6 && last - w < 0.2, "step {k}: {last} → {w}");
            last = w;
        }
        // A turned head prefers a donor seen from the same side.
        let turned = MouthBank::new(vec![donor(3, 0.6), {
            let mut d = donor(9, 0.6);
            d.shape.turn = [20.0, 0.0];
            d
        }]);
        let mut t = shape(0.6, 0.0);
        t.turn = [18.0, 0.0];
        assert_eq!(turned.retrieve(&t).unwrap().donors[0].0, 1);
    }
}
