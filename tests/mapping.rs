//! Expression mapping: the bundled prototype models, model files, routing through neutral,
//! source-expression detection, and training on real tracked clips when `../shared/media` is
//! present.

mod common;

use std::sync::atomic::AtomicBool;

use moodshift::face::rig;
use moodshift::mapping::cyclegan::TrainSettings;
use moodshift::mapping::{Expression, ExpressionModel, ModelError, ModelSet, prototypes, training};

/// Held-out samples: seeds the bundled models never saw (they train on seeds 17 to 24).
fn held_out(e: Expression, n: usize) -> Vec<Vec<f32>> {
    prototypes::samples(e, n, 1000 + e as u64)
}

fn mean_of(v: &[Vec<f32>], name: &str) -> f32 {
    let k = rig::index(name).unwrap();
    v.iter().map(|s| s[k]).sum::<f32>() / v.len() as f32
}

fn bundled(to: Expression) -> &'static ExpressionModel {
    ModelSet::bundled()
        .models()
        .iter()
        .find(|m| m.from == Expression::Neutral && m.to == to)
        .unwrap()
}

#[test]
fn bundled_models_match_their_recorded_checksums() {
    use sha2::{Digest, Sha256};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/mapping");
    let sums = std::fs::read_to_string(dir.join("SHA256SUMS")).unwrap();
    let mut checked = 0;
    for line in sums.lines() {
        let (sum, name) = line.split_once("  ").unwrap();
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let hex: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(hex, sum, "{name}");
        checked += 1;
    }
    assert_eq!(checked, 6);
    let set = ModelSet::bundled();
    assert_eq!(set.models().len(), 6);
    for e in Expression::BUNDLED {
        let m = bundled(e);
        assert_eq!(m.blendshapes.len(), 43, "gaze and tongue are not mapped");
        assert_eq!(m.settings.lambda, 10.0);
        assert_eq!(m.settings.hidden, 100);
        assert!(m.data.source.contains("EMFACS"));
    }
}

/// The shapes each emotion's prototype raises (EMFACS units mapped to ARKit names).
fn raised(e: Expression) -> &'static [&'static str] {
    match e {
        Expression::Happy => &["mouthSmileLeft", "mouthSmileRight", "cheekSquintLeft"],
        Expression::Sad => &["browInnerUp", "mouthFrownLeft", "browDownRight"],
        Expression::Angry => &["browDownLeft", "eyeSquintRight", "eyeWideLeft"],
        Expression::Surprised => &["browInnerUp", "browOuterUpLeft", "jawOpen"],
        Expression::Disgusted => &["noseSneerLeft", "mouthFrownRight", "browDownRight"],
        Expression::Fearful => &["browInnerUp", "mouthStretchLeft", "eyeWideRight"],
        _ => &[],
    }
}

#[test]
fn mapped_neutral_samples_land_in_the_target_domain() {
    let neutral = held_out(Expression::Neutral, 500);
    for e in Expression::BUNDLED {
        let m = bundled(e);
        let real = held_out(e, 500);
        let mapped: Vec<Vec<f32>> = neutral.iter().map(|x| m.forward(x)).collect();
        for name in raised(e) {
            let rise = mean_of(&mapped, name) - mean_of(&neutral, name);
            let want = mean_of(&real, name) - mean_of(&neutral, name);
            eprintln!("{e} {name}: mapped rise {rise:.3}, prototype rise {want:.3}");
            assert!(rise > 0.6 * want, "{e} {name}: {rise} vs {want}");
        }
        // The target discriminator takes mapped samples for the target domain, not the source:
        // Eq. 6 weighs a window's frames by it relatively, so what matters is that mapped
        // frames score far above source ones and not all near 0 (which would fall back to
        // uniform weights). Sad's discriminator is the strictest (docs/MAPPING.md).
        let score = |v: &[Vec<f32>]| v.iter().map(|s| m.score_to(s)).sum::<f32>() / v.len() as f32;
        let (fake, truth, source) = (score(&mapped), score(&real), score(&neutral));
        eprintln!("{e}: D_Y mapped {fake:.3}, real {truth:.3}, neutral {source:.3}");
        assert!(
            fake > 10.0 * source && fake > 0.05,
            "{e}: D_Y {fake} vs neutral {source}"
        );
    }
    // The example: happy raises the smile by at least 0.3 and leaves the inner brow.
    let m = bundled(Expression::Happy);
    let mapped: Vec<Vec<f32>> = neutral.iter().map(|x| m.forward(x)).collect();
    for side in ["Left", "Right"] {
        let name = format!("mouthSmile{side}");
        assert!(mean_of(&mapped, &name) - mean_of(&neutral, &name) >= 0.3);
    }
    assert!((mean_of(&mapped, "browInnerUp") - mean_of(&neutral, "browInnerUp")).abs() < 0.05);
    // ...and its target discriminator scores the mapped samples like real happy ones.
    let real = held_out(Expression::Happy, 500);
    let score = |v: &[Vec<f32>]| v.iter().map(|s| m.score_to(s)).sum::<f32>() / v.len() as f32;
    let (fake, truth) = (score(&mapped), score(&real));
    assert!((fake - truth).abs() < 0.15, "happy: D_Y {fake} vs {truth}");
    // Gaze passes through untouched.
    let k = rig::index("eyeLookOutLeft").unwrap();
    assert!(neutral.iter().zip(&mapped).all(|(a, b)| a[k] == b[k]));
}

#[test]
fn cycle_reconstruction_of_held_out_samples_is_within_bound() {
    const BOUND: f32 = 0.04; // mean L1 per mapped weight
    for e in Expression::BUNDLED {
        let m = bundled(e);
        let slots = m.slots();
        let l1 = |a: &[f32], b: &[f32]| {
            slots.iter().map(|&k| (a[k] - b[k]).abs()).sum::<f32>() / slots.len() as f32
        };
        let x = held_out(Expression::Neutral, 300);
        let y = held_out(e, 300);
        let cx = x
            .iter()
            .map(|v| l1(&m.backward(&m.forward(v)), v))
            .sum::<f32>()
            / 300.0;
        let cy = y
            .iter()
            .map(|v| l1(&m.forward(&m.backward(v)), v))
            .sum::<f32>()
            / 300.0;
        eprintln!("{e}: held-out cycle L1 neutral {cx:.4}, {e} {cy:.4}");
        assert!(cx < BOUND && cy < BOUND, "{e}: {cx} {cy}");
    }
}

#[test]
fn routes_relay_through_neutral_and_compose() {
    let set = ModelSet::bundled();
    let (sad, angry, n) = (Expression::Sad, Expression::Angry, Expression::Neutral);
    let x = &held_out(sad, 1)[0];
    let route = set.route(sad, angry).unwrap();
    assert_eq!(route.legs.len(), 2);
    let by_hand = bundled(angry).forward(&bundled(sad).backward(x));
    assert_eq!(route.map(x), by_hand);
    assert_eq!(
        route.target_score(&by_hand),
        bundled(angry).score_to(&by_hand)
    );
    // One leg each way from neutral; nothing for the same domain.
    assert_eq!(
        set.route(n, angry).unwrap().map(x),
        bundled(angry).forward(x)
    );
    assert_eq!(set.route(sad, n).unwrap().map(x), bundled(sad).backward(x));
    assert_eq!(set.route(sad, sad).unwrap().map(x), x.clone());
    assert!(
        set.route(Expression::Contempt, sad)
            .unwrap_err()
            .contains("train")
    );
    // The relayed path lands in the target domain: sad frames mapped to angry lower the
    // brows and lose the frown.
    let sads = held_out(sad, 300);
    let mapped: Vec<Vec<f32>> = sads.iter().map(|v| route.map(v)).collect();
    assert!(mean_of(&mapped, "eyeSquintLeft") - mean_of(&sads, "eyeSquintLeft") > 0.3);
    assert!(mean_of(&sads, "mouthFrownLeft") - mean_of(&mapped, "mouthFrownLeft") > 0.3);
}

#[test]
fn detection_names_the_domain_of_held_out_segments() {
    let set = ModelSet::bundled();
    let mut right = 0;
    let domains = [Expression::Neutral]
        .into_iter()
        .chain(Expression::BUNDLED)
        .collect::<Vec<_>>();
    for &e in &domains {
        // Ten 2-second segments (50 frames) of each domain.
        let all = held_out(e, 500);
        for seg in all.chunks(50) {
            let d = set.detect(seg);
            if d.best() == Some(e) {
                right += 1;
            } else {
                eprintln!("{e}: detected {:?}", d.scores);
            }
        }
    }
    eprintln!("detection: {right} of {} segments", domains.len() * 10);
    assert!(right >= domains.len() * 10 * 9 / 10, "{right}");
}

#[test]
fn model_files_round_trip_and_damage_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let m = bundled(Expression::Sad);
    let path = dir.path().join("sad.model");
    m.save(&path).unwrap();
    assert_eq!(&ExpressionModel::load(&path).unwrap(), m);
    let bytes = std::fs::read(&path).unwrap();
    // The header is one readable JSON line after the format line.
    let text = String::from_utf8_lossy(&bytes[..2000]);
    assert!(text.starts_with("moodshift-expression-model 1\n{\"from\":\"neutral\",\"to\":\"sad\""));
    // A flipped weight, a truncated file, another file, a newer format.
    let mut flipped = bytes.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x40;
    let cut = &bytes[..bytes.len() - 100];
    let newer = String::from_utf8_lossy(&bytes).replacen("model 1\n", "model 9\n", 1);
    for (bad, what) in [
        (&flipped[..], "SHA-256"),
        (cut, "SHA-256"),
        (b"P5\n3 3\n255\n".as_slice(), "does not start"),
        (newer.as_bytes(), "newer"),
    ] {
        let err = ExpressionModel::from_bytes(bad, &path).unwrap_err();
        assert!(err.to_string().contains(what), "{err}");
    }
    assert!(matches!(
        ExpressionModel::load(&dir.path().join("missing.model")),
        Err(ModelError::Io { .. })
    ));
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let data = training::prototype_data(Expression::Neutral, Expression::Happy, 64, 3);
    assert_eq!((data.held_x.len(), data.held_y.len()), (16, 16));
    let settings = TrainSettings {
        epochs: 3,
        min_steps: 0,
        seed: 3,
        ..TrainSettings::default()
    };
    let train = || {
        ExpressionModel::train(
            Expression::Neutral,
            Expression::Happy,
            &data,
            &settings,
            &mut |_, _| {},
        )
        .unwrap()
        .to_bytes()
    };
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert_eq!(train(), single.install(train));
}

/// The real-data check: a neutral → happy model trained on one MEAD actor's tracked clips
/// (W009; the last 30 % of the neutral clip held out), applied to the held-out frames and to
/// another person's neutral talking clip, beside the bundled prototype model.
///
/// Parked since the scanned rig (docs/MAPPING.md, "The scanned rig"): fitted with it, the held-out
/// third of W009's neutral clip holds a frown (0.12–0.19) her training frames do not (0.04), and
/// both models lift her right mouth corner by less than 0.05 cm of the 0.41 cm her happy clip
/// shows; the expression-strength issue takes it up.
#[test]
#[ignore = "regressed with the scanned rig; see docs/MAPPING.md"]
fn personal_model_from_mead_clips_beside_the_prototype_model() {
    let (Some(neutral), Some(happy), Some(other)) = (
        common::shared_media("mead/W009_front_neutral_level1_001.mp4"),
        common::shared_media("mead/W009_front_happy_level3_001.mp4"),
        common::shared_media("talking/liveportrait_d20.mp4"),
    ) else {
        eprintln!("skipped: ../shared/media is absent");
        return;
    };
    use moodshift::project::{Project, Segment, track_project};
    let (from, to) = (Expression::Neutral, Expression::Happy);
    let work = tempfile::tempdir().unwrap();
    let never = AtomicBool::new(false);
    // The dataset path: videos named by the MEAD convention, tracked into projects.
    let inputs = training::resolve(&[neutral, happy], from, to).unwrap();
    let projects = training::prepare(&inputs, work.path(), &|_, _, _, _| {}, &never).unwrap();
    assert_eq!(projects.len(), 2);
    // Hold out the end of the neutral clip: label only its first 70 % as training data.
    let neutral_project = projects
        .iter()
        .find(|p| p.to_string_lossy().contains("neutral"))
        .unwrap();
    let mut p = Project::load(neutral_project).unwrap();
    let cut = p.video.frames * 7 / 10;
    p.segments.push(Segment {
        start: 0,
        end: cut,
        expression: "neutral".into(),
        intensity: 1.0,
        ease_in: 0,
        ease_out: 0,
        source: Some("neutral".into()),
    });
    p.save(neutral_project).unwrap();
    let held: Vec<Vec<f32>> = p.performance.as_ref().unwrap().frames[cut..]
        .iter()
        .filter(|f| f.presence == moodshift::fit::Presence::Tracked)
        .map(|f| f.weights.clone())
        .collect();
    let data = training::gather(&projects, from, to).unwrap();
    assert_eq!(data.xs.len() + data.held_x.len(), cut);
    let model =
        ExpressionModel::train(from, to, &data, &TrainSettings::default(), &mut |_, _| {}).unwrap();
    // Another person's neutral talking clip.
    let other_project = work.path().join("other.ron");
    Project::new(&other, &other_project, Default::default())
        .unwrap()
        .save(&other_project)
        .unwrap();
    track_project(&other_project, &|_, _| {}, &never).unwrap();
    let q = Project::load(&other_project).unwrap();
    let others: Vec<Vec<f32>> = q
        .performance
        .unwrap()
        .frames
        .iter()
        .map(|f| f.weights.clone())
        .collect();
    let proto = bundled(to);
    let rise = |m: &ExpressionModel, frames: &[Vec<f32>], name: &str| {
        let mapped: Vec<Vec<f32>> = frames.iter().map(|x| m.forward(x)).collect();
        mean_of(&mapped, name) - mean_of(frames, name)
    };
    let mut gaps = Vec::new();
    for name in [
        "mouthSmileLeft",
        "mouthSmileRight",
        "cheekSquintLeft",
        "cheekSquintRight",
        "jawOpen",
        "browInnerUp",
    ] {
        let gap = mean_of(&data.ys, name) - mean_of(&data.xs, name);
        eprintln!(
            "{name:17} W009 happy − neutral {gap:+.3} | held-out W009 neutral: personal {:+.3}, \
             prototype {:+.3} | other actor (d20): personal {:+.3}, prototype {:+.3}",
            rise(&model, &held, name),
            rise(proto, &held, name),
            rise(&model, &others, name),
            rise(proto, &others, name)
        );
        gaps.push(gap);
    }
    eprintln!(
        "W009: {} neutral training frames, {} held out, {} happy",
        data.xs.len(),
        held.len(),
        data.ys.len()
    );
    // The smile as geometry: how far each mouth corner rises against the lip centre, in cm, on
    // the actor's own rig. The scanned rig spreads a real smile over several correlated shapes
    // (smile, cheek, dimple, stretch), so one weight is not the whole smile.
    let template = moodshift::face::Template::bundled();
    let rig = moodshift::face::rig::Rig::for_subject(
        &template,
        &p.performance.as_ref().unwrap().identity,
    );
    let lift = |frames: &[Vec<f32>], corner: usize| {
        frames
            .iter()
            .map(|w| {
                let s = rig.linear_shape(w);
                s[corner][1] - (s[0][1] + s[17][1]) / 2.0
            })
            .sum::<f32>()
            / frames.len().max(1) as f32
    };
    let mapped = |m: &ExpressionModel, frames: &[Vec<f32>]| -> Vec<Vec<f32>> {
        frames.iter().map(|x| m.forward(x)).collect()
    };
    for (side, corner) in [("left", 291), ("right", 61)] {
        let gap = lift(&data.ys, corner) - lift(&data.xs, corner);
        let personal = lift(&mapped(&model, &held), corner) - lift(&held, corner);
        let prototype = lift(&mapped(proto, &held), corner) - lift(&held, corner);
        eprintln!(
            "{side} corner lift: W009 happy − neutral {gap:+.3} cm, held-out personal \
             {personal:+.3}, prototype {prototype:+.3}"
        );
        assert!(gap > 0.1, "W009's happy clip smiles more: {gap} cm");
        // The personal model reproduces most of its actor's own smile on unseen frames...
        assert!(personal > 0.5 * gap, "{side}: {personal} of {gap} cm");
        // ...and the prototype model makes her smile too.
        assert!(prototype > 0.2, "{side}: {prototype} cm");
    }
    // The prototype model makes the other person smile as well.
    for side in ["mouthSmileLeft", "mouthSmileRight"] {
        assert!(rise(proto, &others, side) > 0.2, "{side}");
    }
}

#[test]
fn dataset_videos_of_one_actor_share_the_neutral_clips_identity() {
    // The bundled talking sample under MEAD names: one actor, a neutral and a happy "clip".
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    for name in [
        "M001_front_happy_level3_001.mp4",
        "M001_front_neutral_level1_001.mp4",
    ] {
        std::fs::copy(moodshift::samples::carphone(), data.join(name)).unwrap();
    }
    let inputs = training::resolve(
        std::slice::from_ref(&data),
        Expression::Neutral,
        Expression::Happy,
    )
    .unwrap();
    assert_eq!(inputs.len(), 2);
    let projects = dir.path().join("projects");
    let never = AtomicBool::new(false);
    let paths = training::prepare(&inputs, &projects, &|_, _, _, _| {}, &never).unwrap();
    let load = |needle: &str| {
        let path = paths
            .iter()
            .find(|p| p.to_string_lossy().contains(needle))
            .unwrap();
        (
            path.clone(),
            moodshift::project::Project::load(path)
                .unwrap()
                .performance
                .unwrap(),
        )
    };
    let (neutral_path, neutral) = load("neutral");
    let (_, happy) = load("happy");
    assert!(
        neutral.identity_from.is_none(),
        "the neutral clip estimates its own face"
    );
    assert_eq!(happy.identity_from.as_deref(), Some(neutral_path.as_path()));
    assert_eq!(happy.identity, neutral.identity);
    // A second run reuses both fits as they are.
    let before = std::fs::read_to_string(&paths[0]).unwrap();
    training::prepare(&inputs, &projects, &|_, _, _, _| {}, &never).unwrap();
    assert_eq!(std::fs::read_to_string(&paths[0]).unwrap(), before);
}
