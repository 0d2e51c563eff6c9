//! Eye gaze from the iris landmarks (478-point model): each iris centre's offset from its eye,
//! in the eye's own axes and relative to the clip's median, turned into yaw/pitch angles of an
//! eyeball and into the eight `eyeLook*` weights (the mesh has no eyeballs, so these come from
//! the irises rather than from the rig).

/// Eye fissure width over eyeball radius (about 3 cm over 1.2 cm).
const WIDTH_OVER_RADIUS: f64 = 2.5;
/// Gaze angle that reads as weight 1, degrees.
pub const FULL_LOOK_DEG: f64 = 30.0;

/// (iris centre, image-left corner, image-right corner, upper lid, lower lid) of the subject's
/// left and right eye.
const LEFT: [usize; 5] = [473, 362, 263, 386, 374];
const RIGHT: [usize; 5] = [468, 33, 133, 159, 145];

/// Iris offsets of one frame: (x, y) per eye as a fraction of the eye's width, x toward the
/// image right, y up; `[left x, left y, right x, right y]`. `None` without iris points.
pub fn iris_offsets(points: &[[f32; 3]]) -> Option<[f64; 4]> {
    if points.len() < 478 {
        return None;
    }
    let p = |i: usize| (f64::from(points[i][0]), f64::from(points[i][1]));
    let one = |ids: [usize; 5]| {
        let (iris, a, b, up, low) = (p(ids[0]), p(ids[1]), p(ids[2]), p(ids[3]), p(ids[4]));
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let width = (dx * dx + dy * dy).sqrt().max(1e-6);
        let (ux, uy) = (dx / width, dy / width);
        // "Up" in the image is −y; the eye's up axis is u turned a quarter.
        let (nx, ny) = (uy, -ux);
        let centre = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
        let lids = ((up.0 + low.0) / 2.0, (up.1 + low.1) / 2.0);
        let x = ((iris.0 - centre.0) * ux + (iris.1 - centre.1) * uy) / width;
        let y = ((iris.0 - lids.0) * nx + (iris.1 - lids.1) * ny) / width;
        (x, y)
    };
    let (l, r) = (one(LEFT), one(RIGHT));
    Some([l.0, l.1, r.0, r.1])
}

/// The irises of one frame as image disks `[x, y, radius]`, pixels, `[subject's left, right]`:
/// each iris landmark's centre and the mean distance of its four rim points. `None` without
/// iris points.
pub fn iris_disks(points: &[[f32; 3]]) -> Option<[[f32; 3]; 2]> {
    if points.len() < 478 {
        return None;
    }
    let disk = |centre: usize| {
        let c = points[centre];
        let radius = (centre + 1..centre + 5)
            .map(|k| ((points[k][0] - c[0]).powi(2) + (points[k][1] - c[1]).powi(2)).sqrt())
            .sum::<f32>()
            / 4.0;
        [c[0], c[1], radius]
    };
    Some([disk(LEFT[0]), disk(RIGHT[0])])
}

/// Per frame the eye angles in degrees, `[left yaw, left pitch, right yaw, right pitch]`, relative
/// to the clip's median gaze; yaw positive toward the subject's left, pitch positive up.
pub fn eye_angles(frames: &[Option<&[[f32; 3]]>]) -> Vec<Option<[f64; 4]>> {
    let offsets: Vec<Option<[f64; 4]>> = frames.iter().map(|f| f.and_then(iris_offsets)).collect();
    let mut median = [0.0; 4];
    for (axis, m) in median.iter_mut().enumerate() {
        let mut column: Vec<f64> = offsets.iter().flatten().map(|o| o[axis]).collect();
        if column.is_empty() {
            continue;
        }
        column.sort_by(f64::total_cmp);
        *m = column[column.len() / 2];
    }
    offsets
        .iter()
        .map(|o| {
            o.map(|o| {
                std::array::from_fn(|k| {
                    let s = ((o[k] - median[k]) * WIDTH_OVER_RADIUS).clamp(-1.0, 1.0);
                    s.asin().to_degrees()
                })
            })
        })
        .collect()
}

/// The eight eyeLook weights for eye angles, as (ARKit name, weight).
pub fn look_weights(angles: &[f64; 4]) -> [(&'static str, f64); 8] {
    let w = |deg: f64| (deg / FULL_LOOK_DEG).clamp(0.0, 1.0);
    let [ly, lp, ry, rp] = *angles;
    [
        ("eyeLookOutLeft", w(ly)),
        ("eyeLookInLeft", w(-ly)),
        ("eyeLookInRight", w(ry)),
        ("eyeLookOutRight", w(-ry)),
        ("eyeLookUpLeft", w(lp)),
        ("eyeLookDownLeft", w(-lp)),
        ("eyeLookUpRight", w(rp)),
        ("eyeLookDownRight", w(-rp)),
    ]
}
