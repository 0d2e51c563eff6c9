//! The canonical face mesh and its template.

use std::collections::BTreeSet;

use moodshift::face::topology::{self, FACE_OVAL, JAW_LINE, LIP_KEY_VERTICES};
use moodshift::face::{CanonicalMesh, Template, canonical};

#[test]
fn bundled_mesh_is_the_recorded_file() {
    assert_eq!(
        moodshift::track::asset_sha256(canonical::BINARYPB),
        canonical::BINARYPB_SHA256
    );
    let mesh = CanonicalMesh::bundled();
    assert_eq!(mesh.positions.len(), 468);
    assert_eq!(mesh.uvs.len(), 468);
    assert_eq!(mesh.triangles.len(), 898);
    assert_eq!(mesh.procrustes_basis.len(), 33);
    // Spot checks against the published table (weights rounded to 4 decimals).
    let weight = |id: usize| mesh.procrustes_basis.iter().find(|b| b.0 == id).unwrap().1;
    for (id, w) in [
        (4, 0.0709),
        (129, 0.1206),
        (358, 0.1206),
        (33, 0.0587),
        (425, 0.0473),
    ] {
        assert!(
            (weight(id) - w).abs() < 6e-5,
            "basis weight of {id}: {}",
            weight(id)
        );
    }
    assert!(
        mesh.uvs
            .iter()
            .all(|uv| (0.0..=1.0).contains(&uv[0]) && (0.0..=1.0).contains(&uv[1]))
    );
}

#[test]
fn geometry_conventions() {
    let p = CanonicalMesh::bundled().positions;
    // cm, y up, z toward the camera, +x the subject's left.
    assert!((p[1][2] - 7.48).abs() < 0.01, "nose tip z {}", p[1][2]);
    assert!((p[263][0] - 4.45).abs() < 0.01 && (p[33][0] + 4.45).abs() < 0.01);
    assert!(p[10][1] > p[152][1], "forehead above chin");
    let front = (0..468)
        .max_by(|&a, &b| p[a][2].total_cmp(&p[b][2]))
        .unwrap();
    assert_eq!(front, 4, "most forward vertex");
    // The neutral has parted lips: 13–14 about 5.8 mm apart.
    let gap = (p[13][1] - p[14][1]).abs();
    assert!((gap - 0.58).abs() < 0.05, "lip gap {gap} cm");
}

#[test]
fn openings_are_cut() {
    let t = Template::bundled();
    assert_eq!(
        t.triangles.len(),
        852,
        "46 triangles over the mouth and eyes removed"
    );
    let loops = t.boundary_loops();
    let mut sizes: Vec<usize> = loops.iter().map(Vec::len).collect();
    sizes.sort_unstable();
    assert_eq!(sizes, vec![16, 16, 20, 36]);
    let as_set = |v: &[usize]| v.iter().copied().collect::<BTreeSet<usize>>();
    let sets: Vec<BTreeSet<usize>> = loops.iter().map(|l| as_set(l)).collect();
    assert!(
        sets.contains(&as_set(&FACE_OVAL)),
        "outer boundary is the face oval"
    );
    assert!(sets.contains(&topology::inner_lip_ring()), "mouth opening");
    assert!(sets.contains(&topology::eye_ring(true)) && sets.contains(&topology::eye_ring(false)));
}

#[test]
fn named_sets_are_consistent() {
    let t = Template::bundled();
    let p = &t.mesh.positions;
    let oval = FACE_OVAL.iter().copied().collect::<BTreeSet<_>>();
    assert!(
        JAW_LINE.iter().all(|v| oval.contains(v)),
        "jaw line lies on the contour"
    );
    // Key lip vertices on the midline, ordered top to bottom.
    for &v in &LIP_KEY_VERTICES {
        assert!(p[v][0].abs() < 1e-3, "vertex {v} on the midline");
    }
    assert!(LIP_KEY_VERTICES.windows(2).all(|w| p[w[0]][1] > p[w[1]][1]));
    // Eye regions: around each eye, on its own side, disjoint.
    let (left, right) = (t.eye_region(true), t.eye_region(false));
    assert!(left.is_disjoint(&right));
    assert!(left.iter().all(|&v| p[v][0] > 0.0) && right.iter().all(|&v| p[v][0] < 0.0));
    assert!(
        left.len() > 30 && left.len() < 90,
        "left eye region of {} vertices",
        left.len()
    );
}

#[test]
fn blendshape_network_matches_the_tflite_runtime() {
    use moodshift::face::blendshapes::{self, BlendshapeNet};
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/blendshapes_reference.json"),
    )
    .unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let subset: Vec<usize> = reference["subset"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(subset, blendshapes::SUBSET.to_vec());
    let net = BlendshapeNet::load().unwrap();
    for name in ["astronaut", "astronaut_rot28"] {
        let r = &reference[name];
        let pts: Vec<[f32; 2]> = r["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [p[0].as_f64().unwrap() as f32, p[1].as_f64().unwrap() as f32])
            .collect();
        let points: [[f32; 2]; 146] = pts.try_into().unwrap();
        let ours = net.scores(&points).unwrap();
        let max = ours
            .iter()
            .zip(r["scores"].as_array().unwrap())
            .map(|(a, b)| (a - b.as_f64().unwrap() as f32).abs())
            .fold(0f32, f32::max);
        assert!(max < 1e-4, "{name}: max score difference {max}");
        // The astronaut smiles.
        let smile = |n: &str| ours[blendshapes::NAMES.iter().position(|x| *x == n).unwrap()];
        assert!(
            smile("mouthSmileLeft") > 0.8 && smile("mouthSmileRight") > 0.8,
            "{name}"
        );
    }
}

use moodshift::face::rig::triangle_normal as normal;

#[test]
fn no_triangle_inverts_for_random_weights() {
    use moodshift::face::rig::Rig;
    let template = Template::bundled();
    let rig = Rig::canonical(&template);
    assert_eq!(rig.deltas.len(), 52);
    assert_eq!(rig.neutral.len(), 478);
    let n0: Vec<[f32; 3]> = template
        .triangles
        .iter()
        .map(|&t| normal(&rig.neutral, t))
        .collect();
    let worst_cos = |shape: &[[f32; 3]]| {
        template
            .triangles
            .iter()
            .zip(&n0)
            .map(|(t, a)| {
                let b = normal(shape, *t);
                (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
                    / ((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
                        * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt())
            })
            .fold(f32::MAX, f32::min)
    };
    let mut state = 0x9e37_79b9_u64;
    let mut worst = f32::MAX;
    let mut guarded = 0;
    for _ in 0..1000 {
        let w: Vec<f32> = (0..52)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                (state >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect();
        let linear = rig.linear_shape(&w);
        let shape = rig.shape(&w);
        if shape != linear {
            guarded += 1;
            // The guard only steps in where the plain blend really folds.
            assert!(worst_cos(&linear) <= moodshift::face::rig::FOLD_GUARD_COS);
        }
        worst = worst.min(worst_cos(&shape));
    }
    eprintln!(
        "worst normal cosine over 1000 random weight vectors: {worst:.3}; fold guard used in {guarded}"
    );
    assert!(worst > 0.0, "a triangle inverted (normal cosine {worst})");
    // The guard is a safety net for dense, contradictory mixes, not how shapes combine.
    assert!(
        guarded <= 20,
        "fold guard used in {guarded} of 1000 random mixes"
    );
}

/// Shapes MediaPipe's blendshape network cannot verify: on real clips it never reports them above
/// 0.01 (docs/RIG.md), so neither "top score" nor "≥ 0.5" is reachable. They are checked by
/// geometry instead (`weak_shapes_move_their_region_the_intended_way`).
const WEAK: [&str; 6] = [
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "jawForward",
    "noseSneerLeft",
    "noseSneerRight",
];

#[test]
fn recognised_shapes_score_as_themselves_and_rise_with_the_weight() {
    use moodshift::face::blendshapes::BlendshapeNet;
    use moodshift::face::check;
    use moodshift::face::rig::{self, Rig};
    let rig = Rig::canonical(&Template::bundled());
    let net = BlendshapeNet::load().unwrap();
    let base = check::scores(&net, &rig, &[0.0; 52]).unwrap();
    let checked = rig::ARKIT
        .iter()
        .filter(|n| !rig::NO_GEOMETRY.contains(n) && !WEAK.contains(n));
    assert_eq!(checked.clone().count(), 43 - WEAK.len());
    for &name in checked {
        let k = rig::index(name).unwrap();
        let s = check::scores(&net, &rig, &check::single(k, 1.0)).unwrap();
        let rise = |i: usize| s[i] - base[i];
        let top = (0..52)
            .max_by(|&a, &b| rise(a).total_cmp(&rise(b)))
            .unwrap();
        assert!(
            top == k,
            "{name}: largest rise is {} ({:+.2}) not its own ({:+.2})",
            rig::ARKIT[top],
            rise(top),
            rise(k)
        );
        let mut last = base[k];
        for w in [0.25f32, 0.5, 0.75, 1.0] {
            let v = check::scores(&net, &rig, &check::single(k, w)).unwrap()[k];
            assert!(
                v >= last - 1e-4,
                "{name}: score falls from {last} to {v} at weight {w}"
            );
            last = v;
        }
    }
}

#[test]
fn weak_shapes_move_their_region_the_intended_way() {
    use moodshift::face::rig::{self, Rig};
    let rig = Rig::canonical(&Template::bundled());
    let delta = |name: &str, v: usize| rig.deltas[rig::index(name).unwrap()][v];
    // cheekPuff: both cheeks out and forward.
    for (v, side) in [(280, 1.0), (50, -1.0)] {
        let d = delta("cheekPuff", v);
        assert!(d[0] * side > 0.3 && d[2] > 0.1, "cheekPuff {v}: {d:?}");
    }
    // cheekSquint: the cheek below the eye rises on its own side only.
    assert!(delta("cheekSquintLeft", 346)[1] > 0.25);
    assert!(delta("cheekSquintLeft", 117)[1].abs() < 0.01);
    assert!(delta("cheekSquintRight", 117)[1] > 0.1);
    // noseSneer: the nostril wing rises on its own side.
    assert!(delta("noseSneerLeft", 358)[1] > 0.25);
    assert!(delta("noseSneerLeft", 129)[1].abs() < 0.05);
    assert!(delta("noseSneerRight", 129)[1] > 0.1);
    // jawForward: the chin comes forward, the upper lip stays.
    assert!(delta("jawForward", 152)[2] > 0.4);
    assert!(delta("jawForward", 0)[2].abs() < 0.05);
}

#[test]
fn calibration_table_is_well_formed() {
    use moodshift::face::calibrated;
    let table = calibrated::table().unwrap();
    assert!(!table.is_empty());
    for (name, entry) in &table {
        assert!(moodshift::face::rig::index(name).is_some(), "{name}");
        assert!(
            !name.ends_with("Right"),
            "{name}: right shapes are mirrors of left ones"
        );
        assert!(entry.radius > 0.0);
        for h in &entry.handles {
            assert!(h.vertex < 468, "{name}: vertex {}", h.vertex);
            assert!(
                h.move_cm.iter().all(|m| m.abs() <= 1.5),
                "{name}: {:?}",
                h.move_cm
            );
        }
    }
}

#[test]
fn single_shapes_and_all_shapes_at_once_keep_every_triangle() {
    use moodshift::face::rig::{ARKIT, Rig};
    let template = Template::bundled();
    let rig = Rig::canonical(&template);
    let flipped = |w: &[f32]| {
        let shape = rig.linear_shape(w);
        template
            .triangles
            .iter()
            .filter(|&&t| {
                let (a, b) = (normal(&rig.neutral, t), normal(&shape, t));
                a[0] * b[0] + a[1] * b[1] + a[2] * b[2] <= 0.0
            })
            .count()
    };
    for k in 0..52 {
        let mut w = [0f32; 52];
        w[k] = 1.0;
        assert_eq!(flipped(&w), 0, "{} folds triangles", ARKIT[k]);
    }
    assert_eq!(flipped(&[1.0; 52]), 0, "all shapes at once");
}

#[test]
fn contact_sheet_shows_every_shape() {
    use moodshift::face::rig::Rig;
    use moodshift::face::sheet::{Framing, VIEW, contact_sheet};
    let template = Template::bundled();
    let rig = Rig::canonical(&template);
    let (sheet, names) = contact_sheet(&template, &rig, Framing::Face);
    assert_eq!(names.len(), 44, "neutral and 43 shapes with geometry");
    assert_eq!(sheet.width(), 4 * (4 * VIEW + 8));
    // The face covers a good part of a view, and jawOpen at weight 1 differs from the neutral.
    let cell = |n: usize, view: u32| {
        let (x, y) = (
            (n as u32 % 4) * (4 * VIEW + 8) + view * VIEW,
            (n as u32 / 4) * (VIEW + 8),
        );
        image::imageops::crop_imm(&sheet, x, y, VIEW, VIEW).to_image()
    };
    let neutral = cell(0, 1);
    let lit = neutral.pixels().filter(|p| p[0] > 80).count();
    assert!(
        lit > (VIEW * VIEW / 3) as usize,
        "face covers the view ({lit} px)"
    );
    let jaw = cell(names.iter().position(|n| *n == "jawOpen").unwrap(), 1);
    let changed = neutral
        .pixels()
        .zip(jaw.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 300, "jawOpen changes {changed} px");
}

/// A synthetic subject: larger, taller, wider jaw, narrower forehead, longer nose.
fn synthetic_subject(mesh: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let tip = mesh[1];
    mesh.iter()
        .map(|p| {
            let mut q = [p[0] * 1.08, p[1] * 1.08 * 1.06, p[2] * 1.08];
            if p[1] < -4.0 {
                q[0] *= 1.0 + 0.1 * ((-4.0 - p[1]) / 5.0).min(1.0);
            }
            if p[1] > 4.0 {
                q[0] *= 1.0 - 0.08 * ((p[1] - 4.0) / 4.0).min(1.0);
            }
            let d = ((p[0] - tip[0]).powi(2) + (p[1] - tip[1]).powi(2)).sqrt();
            q[2] += 0.6 * (1.0 - d / 2.5).max(0.0);
            q
        })
        .collect()
}

#[test]
fn deformation_transfer_distorts_less_than_copying_deltas() {
    use moodshift::face::rig::{self, Rig};
    use moodshift::face::transfer::{strain_error, transfer};
    let template = Template::bundled();
    let generic = Rig::canonical(&template);
    let subject = synthetic_subject(&template.mesh.positions);
    let adapted = transfer(&template, &generic, &subject);
    assert_eq!(adapted.deltas.len(), 52);
    for name in [
        "jawOpen",
        "mouthSmileLeft",
        "mouthPucker",
        "browInnerUp",
        "eyeBlinkLeft",
    ] {
        let k = rig::index(name).unwrap();
        let mut w = [0f32; 52];
        w[k] = 1.0;
        let source = generic.shape(&w);
        let copied: Vec<[f32; 3]> = subject
            .iter()
            .zip(&generic.deltas[k])
            .map(|(p, d)| [p[0] + d[0], p[1] + d[1], p[2] + d[2]])
            .collect();
        let moved = adapted.shape(&w);
        let naive = strain_error(&template, &generic.neutral, &source, &subject, &copied);
        let dt = strain_error(
            &template,
            &generic.neutral,
            &source,
            &adapted.neutral,
            &moved,
        );
        eprintln!("{name}: strain error naive {naive:.4}, transfer {dt:.4}");
        assert!(dt < naive, "{name}: transfer {dt} vs copy {naive}");
    }
    // Shapes without geometry stay without geometry.
    let look = rig::index("eyeLookUpLeft").unwrap();
    assert!(
        adapted.magnitude(look) < 1e-3,
        "{}",
        adapted.magnitude(look)
    );
}

#[test]
fn subject_neutral_from_a_real_clip_fits_it_better_than_the_canonical_face() {
    use moodshift::face::identity::{align, estimate_neutral, model_frame};
    use moodshift::track::{self, TrackerSettings};
    use nalgebra::Vector3;
    let never = std::sync::atomic::AtomicBool::new(false);
    let clip = moodshift::samples::carphone();
    let tracked =
        track::track_video(&clip, TrackerSettings::default(), &|_, _| {}, &never).unwrap();
    let frames: Vec<&[[f32; 3]]> = tracked
        .frames
        .iter()
        .flatten()
        .map(|f| f.points.as_slice())
        .collect();
    let canonical = CanonicalMesh::bundled();
    let estimate = estimate_neutral(&frames, &canonical).unwrap();
    assert_eq!(estimate.frames_seen, 120);
    assert_eq!(estimate.frames_used, 30);
    let to_v = |p: &[[f32; 3]]| -> Vec<Vector3<f64>> {
        p.iter()
            .map(|q| Vector3::new(f64::from(q[0]), f64::from(q[1]), f64::from(q[2])))
            .collect()
    };
    let (subject, generic) = (to_v(&estimate.neutral), to_v(&canonical.positions));
    // Mean landmark distance (cm) of every frame, aligned by the rigid basis, to each neutral.
    let fit = |neutral: &[Vector3<f64>]| {
        let mut total = 0.0;
        for f in &frames {
            let pts = model_frame(&f[..468]);
            let sim = align(&pts, neutral, &canonical.procrustes_basis);
            total += pts
                .iter()
                .zip(neutral)
                .map(|(p, q)| (sim.apply(*p) - q).norm())
                .sum::<f64>()
                / 468.0;
        }
        total / frames.len() as f64
    };
    let (with_subject, with_canonical) = (fit(&subject), fit(&generic));
    eprintln!(
        "mean landmark distance: subject neutral {with_subject:.3} cm, canonical {with_canonical:.3} cm"
    );
    assert!(
        with_subject < 0.8 * with_canonical,
        "{with_subject} vs {with_canonical}"
    );
}
