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

#[test]
fn fold_guard_keeps_every_triangle_and_leaves_real_faces_alone() {
    use moodshift::face::rig::{FOLD_GUARD_COS, Rig, index};
    use moodshift::mapping::{Expression, ModelSet};
    let template = Template::bundled();
    let generic = Rig::canonical(&template);
    assert_eq!(generic.deltas.len(), 52);
    assert_eq!(generic.neutral.len(), 478);
    // Random sparse mixes (about one shape in eight, mouthClose — a corrective of the open jaw —
    // no larger than jawOpen): the scanned shapes are large, so contradictory mixes (a pucker with
    // a stretch, both mouthLeft and mouthRight) can turn a lip-corner triangle over; the guard
    // never lets one turn past ~87°.
    let mut state = 0x9e37_79b9_u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let (jaw, close) = (index("jawOpen").unwrap(), index("mouthClose").unwrap());
    let mut guarded = 0;
    for _ in 0..1000 {
        let mut w: Vec<f32> = (0..52)
            .map(|_| if next() < 0.125 { next() } else { 0.0 })
            .collect();
        w[close] = w[close].min(w[jaw]);
        let (linear, shape) = (generic.linear_shape(&w), generic.shape(&w));
        if shape != linear {
            guarded += 1;
            // The guard only steps in where the plain blend really folds.
            assert!(generic.worst_normal_cosine(&linear) <= FOLD_GUARD_COS);
        }
        let c = generic.worst_normal_cosine(&shape);
        assert!(c > FOLD_GUARD_COS, "a triangle turned to normal cosine {c}");
    }
    eprintln!("fold guard used in {guarded} of 1000 random sparse mixes");
    // Real faces: every fitted frame of the bundled project, and the same frames mapped to each
    // emotion by the bundled models.
    let project =
        moodshift::project::Project::load(&moodshift::samples::carphone_project()).unwrap();
    let perf = project.performance.unwrap();
    let rig = Rig::for_subject(&template, &perf.identity);
    let models = ModelSet::bundled();
    let (mut frames, mut relaxed, mut scaled) = (0, 0, 0);
    for f in perf.frames.iter().filter(|f| !f.weights.is_empty()) {
        let mut targets = vec![f.weights.clone()];
        for to in Expression::BUNDLED {
            if let Ok(route) = models.route(Expression::Neutral, to) {
                targets.push(route.map(&f.weights));
            }
        }
        for (n, w) in targets.iter().enumerate() {
            frames += 1;
            let (linear, shape) = (rig.linear_shape(w), rig.shape(w));
            assert!(rig.worst_normal_cosine(&shape) > FOLD_GUARD_COS);
            let moved = linear.iter().zip(&shape).filter(|(a, b)| a != b).count();
            relaxed += usize::from(moved > 0);
            // A patch relaxed locally leaves the rest of the face as blended; only the global
            // fallback (the whole mix scaled) moves everything.
            if moved > 200 {
                scaled += 1;
                assert!(n > 0, "a fitted frame needed the whole mix scaled");
            }
        }
    }
    assert!(frames >= 120 * 7, "{frames} weight vectors");
    eprintln!(
        "of {frames} real weight vectors, {relaxed} had a patch relaxed, {scaled} were scaled"
    );
    assert!(scaled * 50 <= frames, "{scaled} of {frames} scaled");
}

/// Shapes MediaPipe's blendshape network never reports on real clips (docs/RIG.md): checked by
/// geometry (`unread_shapes_move_their_region_the_intended_way`).
const UNREAD: [&str; 5] = [
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
];

/// Shapes the network reads, but as a neighbour in the frontal check (docs/RIG.md has each
/// one's largest rise): the scanned frown, press and lower-lip drop read as mouthDimple, the
/// open jaw raises mouthDimple as much as jawOpen, mouthClose over an open jaw reads as
/// mouthShrugLower, and jawForward moves in depth only.
const READ_AS_NEIGHBOUR: [&str; 8] = [
    "jawForward",
    "jawOpen",
    "mouthClose",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthLowerDownLeft",
    "mouthPressLeft",
    "mouthPressRight",
];

#[test]
fn network_reads_the_scanned_shapes_as_themselves_rising_with_the_weight() {
    use moodshift::face::blendshapes::BlendshapeNet;
    use moodshift::face::check;
    use moodshift::face::rig::{ARKIT, Rig};
    let rig = Rig::canonical(&Template::bundled());
    let net = BlendshapeNet::load().unwrap();
    let rows = check::response_table(&net, &rig).unwrap();
    assert_eq!(rows.len(), 43, "shapes with geometry");
    let mut at_one = Vec::new();
    for r in &rows {
        let name = ARKIT[r.shape];
        if UNREAD.contains(&name) {
            continue;
        }
        assert!(r.monotonic(), "{name}: {:?}", r.own_curve);
        at_one.push(r.own_curve[4]);
        if !READ_AS_NEIGHBOUR.contains(&name) {
            assert!(
                r.recognised(),
                "{name}: largest rise is {} ({:+.2}) not its own ({:+.2})",
                ARKIT[r.top()],
                r.rise[r.top()],
                r.rise[r.shape]
            );
        }
    }
    at_one.sort_by(f32::total_cmp);
    let median = (at_one[at_one.len() / 2] + at_one[(at_one.len() - 1) / 2]) / 2.0;
    eprintln!(
        "median own score at weight 1: {median:.2} over {} shapes",
        at_one.len()
    );
    assert!(median >= 0.8, "median own score at weight 1: {median}");
}

#[test]
fn unread_shapes_move_their_region_the_intended_way() {
    use moodshift::face::rig::{self, Rig};
    let rig = Rig::canonical(&Template::bundled());
    let delta = |name: &str, v: usize| rig.deltas[rig::index(name).unwrap()][v];
    // cheekPuff: both cheeks forward and out.
    for (v, side) in [(425, 1.0), (205, -1.0)] {
        let d = delta("cheekPuff", v);
        assert!(d[0] * side > 0.05 && d[2] > 0.4, "cheekPuff {v}: {d:?}");
    }
    // cheekSquint: the cheek below the eye rises on its own side only.
    assert!(delta("cheekSquintLeft", 346)[1] > 0.2);
    assert!(delta("cheekSquintLeft", 117)[1].abs() < 0.02);
    assert!(delta("cheekSquintRight", 117)[1] > 0.2);
    // noseSneer: the nostril wing rises on its own side.
    assert!(delta("noseSneerLeft", 358)[1] > 0.2);
    assert!(delta("noseSneerLeft", 129)[1].abs() < 0.05);
    assert!(delta("noseSneerRight", 129)[1] > 0.2);
    // jawForward: the chin comes forward, the upper lip stays.
    assert!(delta("jawForward", 152)[2] > 0.4);
    assert!(delta("jawForward", 0)[2].abs() < 0.1);
}

#[test]
fn bundled_rig_is_the_recorded_file_of_scanned_magnitudes() {
    use moodshift::face::rig::{self, Rig};
    assert_eq!(
        moodshift::track::asset_sha256(rig::ICT_RIG),
        rig::ICT_RIG_SHA256
    );
    let deltas = rig::decode_deltas(rig::ICT_RIG).unwrap();
    assert_eq!(deltas.len(), 52);
    assert!(deltas.iter().all(|d| d.len() == 468));
    // The file format round-trips (2 µm steps).
    let again = rig::decode_deltas(&rig::encode_deltas(&deltas).unwrap()).unwrap();
    assert_eq!(again, deltas);
    assert!(rig::decode_deltas(&rig::ICT_RIG[..1000]).is_err());
    // ICT-FaceKit's measured magnitudes (cm at weight 1, its README) at least: the scanned shapes
    // move as far as a real face does.
    let rig = Rig::canonical(&Template::bundled());
    for (name, scanned) in [
        ("mouthSmileLeft", 1.58),
        ("browDownLeft", 0.65),
        ("cheekSquintLeft", 0.63),
        ("eyeSquintLeft", 0.37),
        ("mouthUpperUpLeft", 0.88),
        ("noseSneerLeft", 1.03),
    ] {
        let m = rig.magnitude(rig::index(name).unwrap());
        assert!(m >= 0.95 * scanned, "{name}: {m:.2} cm, scanned {scanned}");
    }
    // No geometry where the mesh has none to move.
    for name in rig::NO_GEOMETRY {
        assert_eq!(rig.magnitude(rig::index(name).unwrap()), 0.0, "{name}");
    }
}

#[test]
fn lids_meet_at_a_blink_and_the_inner_lips_part_with_the_jaw() {
    use moodshift::face::rig::{self, Rig};
    let rig = Rig::canonical(&Template::bundled());
    let at = |name: &str| {
        let mut w = [0f32; 52];
        w[rig::index(name).unwrap()] = 1.0;
        rig.linear_shape(&w)
    };
    for (name, upper, lower) in [
        (
            "eyeBlinkLeft",
            topology::LEFT_EYE_UPPER,
            topology::LEFT_EYE_LOWER,
        ),
        (
            "eyeBlinkRight",
            topology::RIGHT_EYE_UPPER,
            topology::RIGHT_EYE_LOWER,
        ),
    ] {
        let p = at(name);
        for (&u, &l) in upper.iter().zip(&lower) {
            let gap = (0..3)
                .map(|a| (p[u][a] - p[l][a]).powi(2))
                .sum::<f32>()
                .sqrt();
            assert!(gap < 0.005, "{name}: lids {u}/{l} {gap} cm apart");
        }
    }
    // jawOpen: the lower inner lip drops (centre the most), the upper one barely moves.
    let (open, rest) = (at("jawOpen"), rig.neutral.clone());
    let drop = |v: usize| rest[v][1] - open[v][1];
    assert!(drop(14) > 2.0, "lower lip centre drops {} cm", drop(14));
    assert!(drop(13) < 0.5, "upper lip centre drops {} cm", drop(13));
    for w in topology::INNER_LIP_LOWER[1..6].windows(2) {
        assert!(drop(w[1]) >= drop(w[0]) - 0.05, "{w:?}");
    }
}

#[test]
fn the_rig_script_reproduces_the_bundled_rig() {
    // Needs ICT-FaceKit's extract; CI has none and skips.
    let ict = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/face/ict-facekit");
    if !ict.exists() {
        eprintln!("skipped: {} is absent", ict.display());
        return;
    }
    use moodshift::face::ict::IctModel;
    use moodshift::face::rig;
    let prepared = moodshift::export::still::prepare_rig(&IctModel::load(&ict).unwrap()).unwrap();
    let r = &prepared.report;
    assert!(
        r.registered_distance.0 < 0.1,
        "mean distance {} cm",
        r.registered_distance.0
    );
    assert!(r.blink_gap.1 < 1e-3);
    let bytes = rig::encode_deltas(&prepared.deltas).unwrap();
    assert_eq!(moodshift::track::asset_sha256(&bytes), rig::ICT_RIG_SHA256);
    // The teeth script (examples/prepare_ict_teeth.rs) reproduces the bundled teeth.
    let out = std::env::temp_dir().join(format!("moodshift-teeth-{}.bin", std::process::id()));
    let status = std::process::Command::new(env!("CARGO"))
        .args([
            "run",
            "--release",
            "--quiet",
            "--example",
            "prepare_ict_teeth",
            "--",
        ])
        .arg(&ict)
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .unwrap();
    assert!(status.success());
    let teeth = std::fs::read(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    assert_eq!(
        moodshift::track::asset_sha256(&teeth),
        moodshift::face::teeth::ICT_TEETH_SHA256
    );
}

#[test]
fn single_shapes_keep_every_triangle() {
    use moodshift::face::check::check_weights;
    use moodshift::face::rig::{ARKIT, Rig};
    let template = Template::bundled();
    let rig = Rig::canonical(&template);
    for (k, name) in ARKIT.iter().enumerate() {
        // mouthClose at weight 1 over the opened jaw it corrects.
        let c = rig.worst_normal_cosine(&rig.linear_shape(&check_weights(k, 1.0)));
        assert!(c >= 0.2, "{name}: a triangle turns to normal cosine {c}");
    }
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

#[test]
fn shapes_composited_into_photos_read_back_as_themselves() {
    use moodshift::export::still::{StillFace, round_trip};
    use moodshift::face::blendshapes::BlendshapeNet;
    use moodshift::face::rig::Rig;
    let net = BlendshapeNet::load().unwrap();
    let rig = Rig::canonical(&Template::bundled());
    let astronaut = image::open(moodshift::samples::astronaut())
        .unwrap()
        .to_rgb8();
    let carphone = moodshift::media::decode::FrameReader::open(&moodshift::samples::carphone())
        .unwrap()
        .frame(15)
        .unwrap()
        .image;
    for (name, image) in [("astronaut", astronaut), ("carphone 15", carphone)] {
        let face = StillFace::analyse(image, &net, &rig).unwrap();
        for r in round_trip(&face, &rig, &net).unwrap() {
            let after = r
                .after
                .unwrap_or_else(|| panic!("{name} {}: face lost", r.shape));
            eprintln!("{name} {}: {:.2} → {after:.2}", r.shape, r.before);
            // The frown and the press read weakly even on real posed faces, and an opened jaw
            // shows nothing where the photo's mouth is closed (docs/RIG.md); the astronaut
            // already smiles at 0.89. The network reads lids weakly too (posed surprise raises
            // eyeWide by 0.06–0.16): the eyes are checked by their re-tracked aperture
            // (`lid_apertures_follow_the_target_in_photos`).
            let skip = ["mouthFrown", "mouthPress", "jawOpen"].contains(&r.shape)
                || r.shape.starts_with("eye")
                || r.before > 0.8;
            if !skip {
                assert!(
                    after - r.before >= 0.4,
                    "{name} {}: {:.2} → {after:.2}",
                    r.shape,
                    r.before
                );
            }
        }
    }
}

/// Mean lid aperture of both eyes (upper to lower lid mid-point), pixels.
fn aperture(points: &[[f32; 3]]) -> f32 {
    let d = |a: usize, b: usize| {
        let (p, q) = (points[a], points[b]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
    };
    0.5 * (d(159, 145) + d(386, 374))
}

#[test]
fn lid_apertures_follow_the_target_in_photos() {
    use moodshift::export::still::StillFace;
    use moodshift::face::blendshapes::BlendshapeNet;
    use moodshift::face::rig::Rig;
    use moodshift::face::rig::slots;
    use moodshift::track::{FaceTracker, TrackerSettings};
    let net = BlendshapeNet::load().unwrap();
    let rig = Rig::canonical(&Template::bundled());
    let image = image::open(moodshift::samples::astronaut())
        .unwrap()
        .to_rgb8();
    let face = StillFace::analyse(image, &net, &rig).unwrap();
    let mut tracker = FaceTracker::new(TrackerSettings::default()).unwrap();
    let before = aperture(&tracker.track(face.image()).unwrap().unwrap().points);
    let mesh_before = aperture(&face.project(&rig, &face.weights));
    let mut changes = Vec::new();
    for shape in ["eyeSquint", "eyeWide"] {
        for w in [0.5f32, 1.0] {
            let mut target = face.weights.clone();
            for k in slots(shape) {
                target[k] = w;
            }
            let wanted = aperture(&face.project(&rig, &target)) - mesh_before;
            let out = face.compose(&rig, &target);
            let seen = aperture(&tracker.track(&out).unwrap().unwrap().points) - before;
            eprintln!("{shape} {w}: aperture change {seen:+.2} px, mesh {wanted:+.2} px");
            changes.push((shape, w, seen, wanted));
        }
    }
    // A squint narrows the re-tracked lids as much as the mesh (issue 18 asks ≥ 70 %). A widened
    // eye reads 32–49 % of the mesh's opening on this 512-pixel portrait (7-pixel apertures), now
    // that the uncovered eyeball is the tracked iris's disk and the white above it (FACS AU 5's
    // sign), the white averaged over neighbouring columns; the iris smeared upward read 47–68 %,
    // the tracker taking the dark smear for an open eye. Below the 70 %, which stays
    // open: the tracker's own prior caps it — the real eye stretched geometrically to such
    // openings reads 30–46 % (docs/COMPOSITE.md, "What the re-tracking can see"); this guards
    // what it does.
    for (shape, w, seen, wanted) in changes {
        assert!(wanted.abs() > 0.5, "{shape} {w}: the mesh barely moves");
        let floor = if shape == "eyeSquint" { 0.7 } else { 0.3 };
        assert!(seen / wanted >= floor, "{shape} {w}: {seen} of {wanted}");
    }
}
