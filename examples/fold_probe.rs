//! Developer tool: makes the calibrated shapes combine without folding. Counts, over 1,000
//! random weight vectors in [0,1]^52 (seeded differently from the test), the vectors in which a
//! triangle inverts, blames the calibrated shapes whose removal helps most, and shrinks the most
//! blamed one by 15 % while it stays recognised by the blendshape network; repeats until no
//! vector folds. Rewrites `assets/face/calibrated_shapes.json`. Usage:
//!
//!   cargo run --release --example fold_probe

use std::collections::BTreeMap;

use anyhow::Result;
use moodshift::face::Template;
use moodshift::face::blendshapes::BlendshapeNet;
use moodshift::face::calibrated::Calibrated;
use moodshift::face::check;
use moodshift::face::rig::{self, Rig};

fn recognised(net: &BlendshapeNet, rig: &Rig, k: usize) -> bool {
    let base = check::scores(net, rig, &[0.0; 52]).expect("network");
    let s = check::scores(net, rig, &check::single(k, 1.0)).expect("network");
    let top = (0..52)
        .max_by(|&a, &b| (s[a] - base[a]).total_cmp(&(s[b] - base[b])))
        .unwrap_or(0);
    let mut last = base[k];
    let monotonic = [0.25f32, 0.5, 0.75, 1.0].iter().all(|&w| {
        let v = check::scores(net, rig, &check::single(k, w)).expect("network")[k];
        let ok = v >= last - 1e-4;
        last = v;
        ok
    });
    top == k && monotonic
}

fn main() -> Result<()> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/face/calibrated_shapes.json"
    );
    let mut table: BTreeMap<String, Calibrated> =
        serde_json::from_str(&std::fs::read_to_string(path)?)?;
    let template = Template::bundled();
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let mut state = 0x0f01_d5ee_u64;
    let vectors: Vec<Vec<f32>> = (0..1000)
        .map(|_| {
            (0..52)
                .map(|_| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    (state >> 40) as f32 / (1u64 << 24) as f32
                })
                .collect()
        })
        .collect();
    let mut frozen: Vec<String> = Vec::new();
    for round in 0..40 {
        let rig = Rig::build(&template, &table);
        let worst_cos = |w: &[f32]| rig.worst_normal_cosine(&rig.linear_shape(w));
        let mut blame: BTreeMap<String, f32> = BTreeMap::new();
        let mut folds = 0;
        for w in &vectors {
            let c = worst_cos(w);
            if c > 0.0 {
                continue;
            }
            folds += 1;
            for name in table.keys() {
                for side in [name.clone(), name.replace("Left", "Right")] {
                    let k = rig::index(&side).expect("name");
                    let mut v = w.clone();
                    v[k] = 0.0;
                    *blame.entry(name.clone()).or_default() += worst_cos(&v) - c;
                }
            }
        }
        println!("round {round}: {folds} of 1000 fold");
        if folds == 0 {
            break;
        }
        let Some((name, _)) = blame
            .iter()
            .filter(|(n, _)| !frozen.contains(n))
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            println!("every shape is at its smallest recognised size");
            break;
        };
        let name = name.clone();
        let before = table[&name].clone();
        for h in &mut table.get_mut(&name).expect("entry").handles {
            h.move_cm = h.move_cm.map(|m| (m * 0.85 * 1e4).round() / 1e4);
        }
        let rig = Rig::build(&template, &table);
        let sides = [name.clone(), name.replace("Left", "Right")];
        if sides
            .iter()
            .all(|s| recognised(&net, &rig, rig::index(s).expect("name")))
        {
            println!("  shrank {name}");
        } else {
            println!("  {name} would no longer be recognised; kept");
            table.insert(name.clone(), before);
            frozen.push(name);
        }
    }
    std::fs::write(path, serde_json::to_string_pretty(&table)? + "\n")?;
    Ok(())
}
