//! Expression transformation (Eq. 6) on the bundled tracked sample `projects/carphone.ron`: the
//! QP against an exact reference, lip correction, window smoothing, intensity, easing, the
//! timeline checks and the cache.

mod common;

use std::path::Path;

use moodshift::face::rig::Rig;
use moodshift::face::topology::Template;
use moodshift::mapping::ModelSet;
use moodshift::mapping::mlp::Rng;
use moodshift::project::{LipTerm, Project, Segment, TransformSettings};
use moodshift::transform::{self, LipQp, key_rows};

fn sample() -> Project {
    Project::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("projects/carphone.ron")).unwrap()
}

fn segment(start: usize, end: usize, to: &str, intensity: f32) -> Segment {
    Segment {
        start,
        end,
        expression: to.into(),
        intensity,
        ease_in: 0,
        ease_out: 0,
        source: Some("neutral".into()),
    }
}

/// The exact minimiser of `Σ wᵢ(xᵢ − aᵢ)² + α‖B(x − s)‖²` on [0, 1]ⁿ by enumeration: every
/// split of the variables into at-0, at-1 and free, the free ones solved from their normal
/// equations, the best point that respects the bounds kept. Independent of the solver under test.
fn brute_force(b: &[Vec<f64>], alpha: f64, costs: &[f64], a: &[f64], s: &[f64]) -> Vec<f64> {
    let n = a.len();
    // H = 2(W + α BᵀB), linear term c = −2Wa − 2α BᵀB s; f(x) = ½xᵀHx + cᵀx + const.
    let mut h = nalgebra::DMatrix::<f64>::from_diagonal(&nalgebra::DVector::from_iterator(
        n,
        costs.iter().map(|w| 2.0 * w),
    ));
    let mut c =
        nalgebra::DVector::<f64>::from_iterator(n, a.iter().zip(costs).map(|(x, w)| -2.0 * w * x));
    for row in b {
        let bs: f64 = row.iter().zip(s).map(|(x, y)| x * y).sum();
        for i in 0..n {
            c[i] -= 2.0 * alpha * row[i] * bs;
            for j in 0..n {
                h[(i, j)] += 2.0 * alpha * row[i] * row[j];
            }
        }
    }
    let f = |x: &nalgebra::DVector<f64>| 0.5 * (x.transpose() * &h * x)[0] + c.dot(x);
    let mut best: Option<(f64, Vec<f64>)> = None;
    for code in 0..3usize.pow(n as u32) {
        let mut state = vec![0u8; n];
        let mut k = code;
        for s in state.iter_mut() {
            *s = (k % 3) as u8;
            k /= 3;
        }
        let free: Vec<usize> = (0..n).filter(|&i| state[i] == 2).collect();
        let mut x =
            nalgebra::DVector::<f64>::from_iterator(n, state.iter().map(|&s| f64::from(s.min(1))));
        for &i in &free {
            x[i] = 0.0;
        }
        if !free.is_empty() {
            let hff =
                nalgebra::DMatrix::from_fn(free.len(), free.len(), |p, q| h[(free[p], free[q])]);
            let rhs = nalgebra::DVector::from_fn(free.len(), |p, _| {
                -c[free[p]] - (0..n).map(|j| h[(free[p], j)] * x[j]).sum::<f64>()
            });
            let solved = hff.cholesky().unwrap().solve(&rhs);
            for (p, &i) in free.iter().enumerate() {
                x[i] = solved[p];
            }
        }
        if x.iter().any(|&v| !(-1e-12..=1.0 + 1e-12).contains(&v)) {
            continue;
        }
        let value = f(&x);
        if best.as_ref().is_none_or(|b| value < b.0) {
            best = Some((value, x.iter().copied().collect()));
        }
    }
    best.unwrap().1
}

#[test]
fn the_qp_agrees_with_an_exact_reference_on_small_cases() {
    let mut rng = Rng::new(7);
    let mut worst = 0.0f64;
    for case in 0..120 {
        let n = 2 + case % 5;
        let m = [3, 6, 12][case % 3];
        let alpha = [1.0, 1000.0][case % 2];
        let b: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..n).map(|_| rng.uniform() * 2.0 - 1.0).collect())
            .collect();
        let a: Vec<f64> = (0..n).map(|_| rng.uniform() * 1.6 - 0.3).collect();
        let s: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        // Every other case with a cost per weight (the articulation term's dear shapes).
        let costs: Vec<f64> = (0..n)
            .map(|_| {
                if case % 4 < 2 {
                    1.0
                } else {
                    [1.0, 10.0, 100.0][(rng.uniform() * 2.999) as usize]
                }
            })
            .collect();
        let problem = if case % 4 < 2 {
            LipQp::new(b.clone(), alpha)
        } else {
            LipQp::with_costs(b.clone(), alpha, costs.clone())
        };
        let got = problem.solve(&a, &s).unwrap();
        let want = brute_force(&b, alpha, &costs, &a, &s);
        for (x, y) in got.iter().zip(&want) {
            assert!((0.0..=1.0).contains(x), "bounds: {x}");
            worst = worst.max((x - y).abs());
        }
    }
    eprintln!("largest difference from the exact reference: {worst:.2e}");
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn the_qp_meets_the_optimality_conditions_on_the_real_rig() {
    // The full problem: 52 weights, the four key lip vertices of the canonical rig.
    let rig = Rig::canonical(&Template::bundled());
    let rows = key_rows(&rig, &[0, 13, 14, 17]);
    let problem = LipQp::new(rows.clone(), 1000.0);
    let mut rng = Rng::new(3);
    for _ in 0..20 {
        let a: Vec<f64> = (0..52).map(|_| rng.uniform() * 1.4 - 0.2).collect();
        let s: Vec<f64> = (0..52).map(|_| rng.uniform() * 0.6).collect();
        let x = problem.solve(&a, &s).unwrap();
        assert_projected_optimum(&rows, 1000.0, &vec![1.0; 52], (&[], 0.0), &a, &s, &x);
    }
}

/// Asserts the projected-gradient optimality of `x` (x = clamp(x − g / diag H)) for
/// `Σ cᵢ (xᵢ − aᵢ)² + α ‖B̄ (x − s)‖² + K Σ_{i∈held} max(0, xᵢ − max(aᵢ, sᵢ))²` over [0, 1]: the
/// objective is convex and once differentiable, so the fixed point is its minimum.
fn assert_projected_optimum(
    rows: &[Vec<f64>],
    alpha: f64,
    costs: &[f64],
    (held, k): (&[usize], f64),
    a: &[f64],
    s: &[f64],
    x: &[f64],
) {
    for i in 0..x.len() {
        let mut g = 2.0 * costs[i] * (x[i] - a[i]);
        let mut hii = 2.0 * costs[i];
        for row in rows {
            let r: f64 = row
                .iter()
                .zip(x.iter().zip(s))
                .map(|(b, (p, q))| b * (p - q))
                .sum();
            g += 2.0 * alpha * row[i] * r;
            hii += 2.0 * alpha * row[i] * row[i];
        }
        if held.contains(&i) {
            g += 2.0 * k * (x[i] - a[i].max(s[i])).max(0.0);
            hii += 2.0 * k;
        }
        let projected = (x[i] - g / hii).clamp(0.0, 1.0);
        assert!(
            (projected - x[i]).abs() < 1e-6,
            "weight {i}: {} vs {}",
            x[i],
            projected
        );
    }
}

#[test]
fn held_shapes_do_not_rise_above_source_and_target_at_the_optimum_of_the_real_rig() {
    // The articulation term's problem: the non-articulating shapes dear, the held ones priced
    // above both their source and their target.
    let rig = Rig::canonical(&Template::bundled());
    let rows = key_rows(&rig, &[0, 13, 14, 17]);
    let index = |name: &str| moodshift::face::rig::ARKIT.iter().position(|n| *n == name);
    let held: Vec<usize> = transform::HELD_SHAPES
        .iter()
        .filter_map(|n| index(n))
        .collect();
    let costs: Vec<f64> = (0..52)
        .map(|i| {
            let dear = transform::NON_ARTICULATING.contains(&moodshift::face::rig::ARKIT[i]);
            if dear {
                transform::NON_ARTICULATING_COST
            } else {
                1.0
            }
        })
        .collect();
    let k = transform::HELD_COST;
    let above = |x: &[f64], a: &[f64], s: &[f64]| -> f64 {
        held.iter()
            .map(|&i| (x[i] - a[i].max(s[i])).max(0.0))
            .fold(0.0, f64::max)
    };
    let mut rng = Rng::new(11);
    let (mut free_worst, mut held_worst) = (0.0f64, 0.0f64);
    for _ in 0..40 {
        let a: Vec<f64> = (0..52).map(|_| rng.uniform() * 0.8 - 0.1).collect();
        let s: Vec<f64> = (0..52).map(|_| rng.uniform() * 0.6).collect();
        let free = LipQp::with_costs(rows.clone(), 1000.0, costs.clone())
            .solve(&a, &s)
            .unwrap();
        let problem = LipQp::held(rows.clone(), 1000.0, costs.clone(), held.clone(), k);
        let x = problem.solve(&a, &s).unwrap();
        free_worst = free_worst.max(above(&free, &a, &s));
        held_worst = held_worst.max(above(&x, &a, &s));
        assert_projected_optimum(&rows, 1000.0, &costs, (&held, k), &a, &s, &x);
    }
    eprintln!("largest rise above source and target: {free_worst:.3} free, {held_worst:.3} held");
    // Without the price the correction lifts held shapes above both; with it, by a fraction.
    assert!(free_worst > 0.05, "{free_worst}");
    assert!(
        held_worst < free_worst / 4.0,
        "{held_worst} vs {free_worst}"
    );
}

/// The 3-D positions (cm) of the key vertices for weights `w` on the subject's rig.
fn key_positions(rig: &Rig, w: &[f32], keys: &[usize]) -> Vec<[f32; 3]> {
    let shape = rig.linear_shape(w);
    keys.iter().map(|&k| shape[k]).collect()
}

fn second_difference_energy(curve: &[f32]) -> f64 {
    curve
        .windows(3)
        .map(|w| f64::from(w[2] - 2.0 * w[1] + w[0]).powi(2))
        .sum()
}

#[test]
fn lip_correction_holds_the_lips_and_the_window_smooths_on_the_sample() {
    let mut p = sample();
    let frames = p.video.frames;
    p.segments.push(segment(0, frames, "happy", 1.0));
    let models = ModelSet::bundled();
    let perf = p.performance.clone().unwrap();
    let rig = Rig::for_subject(&Template::bundled(), &perf.identity);
    let keys = TransformSettings::default().key_vertices;
    // The paper's lip term holds the key vertices where the speech put them.
    let run = |window: usize, alpha: f64| {
        let settings = TransformSettings {
            window,
            alpha,
            lip: LipTerm::Paper,
            ..Default::default()
        };
        transform::transform_with(&p, models, &settings)
            .unwrap()
            .frames
    };
    let (cg, lip_cg, lip_smooth) = (run(0, 0.0), run(0, 1000.0), run(1, 1000.0));
    // Key-vertex displacement from the tracked expression, mm.
    let displacement = |curves: &[Vec<f32>]| {
        let (mut sum, mut n, mut worst) = (0.0f64, 0usize, 0.0f64);
        for (f, out) in perf.frames.iter().zip(curves) {
            if f.weights.is_empty() {
                continue;
            }
            let a = key_positions(&rig, &f.weights, &keys);
            let b = key_positions(&rig, out, &keys);
            for (p, q) in a.iter().zip(&b) {
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                sum += f64::from(d) * 10.0;
                worst = worst.max(f64::from(d) * 10.0);
                n += 1;
            }
        }
        (sum / n as f64, worst)
    };
    let (free_mean, free_max) = displacement(&cg);
    let (held_mean, held_max) = displacement(&lip_smooth);
    let (cg_lip_mean, _) = displacement(&lip_cg);
    eprintln!(
        "key lip vertices moved: cg {free_mean:.2} mm mean / {free_max:.2} max; lip+cg \
         {cg_lip_mean:.3} mm mean; lip+smooth {held_mean:.3} mm mean / {held_max:.3} max"
    );
    assert!(held_max < 0.5, "lip vertices within 0.5 mm: {held_max}");
    assert!(free_mean > 4.0 * held_mean, "{free_mean} vs {held_mean}");
    // The transformed curves still show the target: the smile rises.
    let smile = moodshift::face::rig::index("mouthSmileLeft").unwrap();
    let mean = |c: &[Vec<f32>]| {
        c.iter()
            .filter(|v| !v.is_empty())
            .map(|v| v[smile])
            .sum::<f32>()
            / frames as f32
    };
    let tracked: Vec<Vec<f32>> = perf.frames.iter().map(|f| f.weights.clone()).collect();
    eprintln!(
        "mouthSmileLeft mean: tracked {:.3}, lip+smooth {:.3}",
        mean(&tracked),
        mean(&lip_smooth)
    );
    assert!(mean(&lip_smooth) > mean(&tracked) + 0.2);
    // Smoothing (Figure 8): less second-difference energy than per-frame mapping, per shape summed.
    let energy = |c: &[Vec<f32>]| {
        (0..52)
            .map(|k| second_difference_energy(&c.iter().map(|v| v[k]).collect::<Vec<_>>()))
            .sum::<f64>()
    };
    eprintln!(
        "second-difference energy: tracked {:.4}, cg {:.4}, lip+cg {:.4}, lip+smooth {:.4}",
        energy(&tracked),
        energy(&cg),
        energy(&lip_cg),
        energy(&lip_smooth)
    );
    assert!(energy(&lip_smooth) < energy(&lip_cg));
}

#[test]
fn intensity_zero_keeps_the_tracked_curves_and_eases_are_continuous() {
    let mut p = sample();
    let tracked: Vec<Vec<f32>> = p
        .performance
        .as_ref()
        .unwrap()
        .frames
        .iter()
        .map(|f| f.weights.clone())
        .collect();
    p.segments.push(segment(20, 80, "happy", 0.0));
    let out = transform::transform(&p, ModelSet::bundled()).unwrap();
    assert_eq!(
        out.frames, tracked,
        "intensity 0 reproduces the tracking exactly"
    );
    // Full intensity without easing jumps at the border; with easing the step is small.
    let smile = moodshift::face::rig::index("mouthSmileLeft").unwrap();
    let step_at = |p: &Project, f: usize| {
        let out = transform::transform(p, ModelSet::bundled()).unwrap().frames;
        (out[f][smile] - out[f - 1][smile]).abs()
    };
    p.segments[0].intensity = 1.0;
    let hard = step_at(&p, 20);
    p.segments[0].ease_in = 12;
    p.segments[0].ease_out = 12;
    let eased_in = step_at(&p, 20);
    let eased_out = step_at(&p, 80);
    let tracked_steps: f32 = (1..tracked.len())
        .map(|f| (tracked[f][smile] - tracked[f - 1][smile]).abs())
        .fold(0.0, f32::max);
    eprintln!(
        "smile step at the border: hard {hard:.3}, eased in {eased_in:.3}, out {eased_out:.3}; largest tracked step {tracked_steps:.3}"
    );
    assert!(hard > 0.15, "{hard}");
    assert!(eased_in <= tracked_steps + 0.05 && eased_out <= tracked_steps + 0.05);
    // Outside the segment nothing changes.
    let out = transform::transform(&p, ModelSet::bundled())
        .unwrap()
        .frames;
    assert_eq!(out[..20], tracked[..20]);
    assert_eq!(out[80..], tracked[80..]);
}

#[test]
fn overlapping_or_bad_segments_are_refused_with_a_message() {
    let mut p = sample();
    p.segments.push(segment(10, 50, "happy", 1.0));
    p.segments.push(segment(40, 60, "sad", 1.0));
    let e = transform::transform(&p, ModelSet::bundled())
        .unwrap_err()
        .to_string();
    assert!(e.contains("overlaps"), "{e}");
    p.segments[1].start = 50; // touching is fine
    transform::transform(&p, ModelSet::bundled()).unwrap();
    p.segments[1].end = 500;
    let e = transform::transform(&p, ModelSet::bundled())
        .unwrap_err()
        .to_string();
    assert!(e.contains("only 120 frames"), "{e}");
    p.segments[1].end = 60;
    p.segments[1].expression = "smug".into();
    let e = transform::transform(&p, ModelSet::bundled())
        .unwrap_err()
        .to_string();
    assert!(e.contains("segment 2"), "{e}");
}

#[test]
fn the_cache_is_reused_until_segments_or_models_change_and_survives_a_save() {
    let mut p = sample();
    p.segments.push(segment(0, 60, "happy", 0.8));
    let models = ModelSet::bundled();
    assert!(transform::ensure_transformed(&mut p, models).unwrap());
    assert!(
        !transform::ensure_transformed(&mut p, models).unwrap(),
        "current cache reused"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.ron");
    p.save(&path).unwrap();
    let mut back = Project::load(&path).unwrap();
    assert_eq!(back.transformed, p.transformed);
    assert!(!transform::ensure_transformed(&mut back, models).unwrap());
    back.segments[0].intensity = 0.5;
    assert!(
        transform::ensure_transformed(&mut back, models).unwrap(),
        "segments changed"
    );
    // Another model set (one model fewer) invalidates it too.
    let fewer = ModelSet::new(models.models()[..5].to_vec());
    assert_ne!(
        transform::fingerprint(&back, &fewer),
        transform::fingerprint(&back, models)
    );
}

#[test]
fn windows_stop_at_segment_borders_and_where_the_face_is_lost() {
    let mut p = sample();
    // Frame 30 without a face: frame 29's window must end at 29, as if the segment ended there.
    {
        let f = &mut p.performance.as_mut().unwrap().frames[30];
        f.presence = moodshift::fit::Presence::Absent;
        f.weights.clear();
        f.pose = None;
    }
    p.segments.push(segment(0, 60, "happy", 1.0));
    let across_gap = transform::transform(&p, ModelSet::bundled())
        .unwrap()
        .frames;
    assert!(
        across_gap[30].is_empty(),
        "a frame without a face stays without weights"
    );
    p.segments[0].end = 30;
    let to_border = transform::transform(&p, ModelSet::bundled())
        .unwrap()
        .frames;
    assert_eq!(across_gap[29], to_border[29]);
    // And frame 31's window starts at 31, as if a segment started there.
    p.segments[0] = segment(31, 60, "happy", 1.0);
    let from_border = transform::transform(&p, ModelSet::bundled())
        .unwrap()
        .frames;
    assert_eq!(across_gap[31], from_border[31]);
    // Inside, the window does reach the neighbours: frame 10 differs from a per-frame solve.
    let mut single = p.clone();
    single.segments[0] = segment(0, 30, "happy", 1.0);
    single.transform.window = 0;
    let per_frame = transform::transform(&single, ModelSet::bundled())
        .unwrap()
        .frames;
    assert_ne!(per_frame[10], to_border[10]);
}

#[test]
fn the_articulation_lip_term_keeps_the_speech_and_lets_the_expression_through() {
    let mut p = sample();
    let frames = p.video.frames;
    p.segments.push(segment(0, frames, "happy", 1.0));
    let perf = p.performance.clone().unwrap();
    let rig = Rig::for_subject(&Template::bundled(), &perf.identity);
    let keys = TransformSettings::default().key_vertices;
    let run = |lip: LipTerm| {
        let settings = TransformSettings {
            lip,
            ..Default::default()
        };
        transform::transform_with(&p, ModelSet::bundled(), &settings)
            .unwrap()
            .frames
    };
    let (paper, articulation) = (run(LipTerm::Paper), run(LipTerm::Articulation));
    assert_eq!(TransformSettings::default().lip, LipTerm::Articulation);
    // Inner-lip gap (13 over 14) and the upper lip's centre height, cm.
    let gap = |w: &[f32]| {
        let k = key_positions(&rig, w, &keys);
        (k[1][1] - k[2][1], k[0][1])
    };
    let (mut src, mut out) = (Vec::new(), Vec::new());
    let (mut raise_paper, mut raise_art) = (0.0f32, 0.0f32);
    for ((f, a), b) in perf.frames.iter().zip(&articulation).zip(&paper) {
        if f.weights.is_empty() {
            continue;
        }
        let (g0, u0) = gap(&f.weights);
        let (g1, u1) = gap(a);
        raise_art += (u1 - u0) / frames as f32;
        raise_paper += (gap(b).1 - u0) / frames as f32;
        src.push(f64::from(g0));
        out.push(f64::from(g1));
    }
    // The tracker's gap for this person's touching lips: the clip's closed reading.
    let mut sorted = src.clone();
    sorted.sort_by(f64::total_cmp);
    let closed = sorted[((sorted.len() - 1) as f64 * transform::CLOSED_SHARE).round() as usize];
    let touching: Vec<usize> = (0..src.len())
        .filter(|&i| src[i] <= closed + 0.05)
        .collect();
    let kept = touching.iter().filter(|&&i| out[i] <= closed + 0.1).count();
    let touching = touching.len();
    assert!(
        touching >= 5,
        "the sample closes its lips in {touching} frames"
    );
    let r = common::pearson(&src, &out);
    eprintln!(
        "lips touching in {touching} source frames, still touching in {kept}; opening r {r:.3}; \
         upper-lip centre raised {:.2} mm (paper's term {:.2} mm)",
        raise_art * 10.0,
        raise_paper * 10.0
    );
    // Closures stay closed, the opening keeps the speech's timing, and the expression moves
    // the lips where the paper's term held them.
    assert!(kept * 100 >= touching * 95, "{kept} of {touching}");
    assert!(r >= 0.9, "opening correlation {r}");
    assert!(
        raise_art.abs() > raise_paper.abs() + 0.02,
        "{raise_art} vs {raise_paper}"
    );
}
