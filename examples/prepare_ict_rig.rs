//! Builds `assets/face/ict_rig.bin` from ICT-FaceKit's compact extract: its 53 scanned
//! expressions transferred onto MediaPipe's canonical mesh (`moodshift::face::ict`), and prints
//! the registration report of docs/RIG.md. Run by `assets/face/prepare_ict_rig.sh`:
//!
//!   cargo run --release --example prepare_ict_rig -- ../shared/face/ict-facekit assets/face/ict_rig.bin

use std::path::PathBuf;

use moodshift::export::still;
use moodshift::face::Template;
use moodshift::face::ict::IctModel;
use moodshift::face::rig;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(dir), Some(out)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: prepare_ict_rig ICT_DIR OUT.bin");
    };
    let model = IctModel::load(&PathBuf::from(&dir)).map_err(anyhow::Error::msg)?;
    let prepared = still::prepare_rig(&model)?;
    let gains = &prepared.gains;
    let bytes = rig::encode_deltas(&prepared.deltas).map_err(anyhow::Error::msg)?;
    let r = &prepared.report;
    println!("similarity scale {:.4}", r.scale);
    for (name, w) in &r.pose {
        println!("posed with {name} {w:.3}");
    }
    println!(
        "canonical vertices to the aligned ICT surface: mean {:.2} mm, max {:.2} mm",
        r.rigid_distance.0 * 10.0,
        r.rigid_distance.1 * 10.0
    );
    println!(
        "registered vertices to the ICT surface: mean {:.3} mm, max {:.2} mm",
        r.registered_distance.0 * 10.0,
        r.registered_distance.1 * 10.0
    );
    println!(
        "largest lid gap at eyeBlink = 1: {:.2} mm before the closure correction, {:.3} mm after",
        r.blink_gap.0 * 10.0,
        r.blink_gap.1 * 10.0
    );
    println!(
        "inner-lip contour vs ICT's lip margins at jawOpen = 1: mean {:.2} mm, max {:.2} mm",
        r.jaw_contour.0 * 10.0,
        r.jaw_contour.1 * 10.0
    );
    for (name, n) in &r.repaired {
        println!("smoothed where triangles turned over: {name} ({n} vertices)");
    }
    println!(
        "landmark residuals (Multi-PIE number, MediaPipe vertex, mm after similarity, mm after registration):"
    );
    for (i, (mp, rigid, registered)) in r.landmarks.iter().enumerate() {
        println!(
            "  {i:2} {mp:3} {:.2} {:.2}",
            rigid * 10.0,
            registered * 10.0
        );
    }
    let scaled: Vec<String> = gains
        .iter()
        .filter(|(_, g)| *g != 1.0)
        .map(|(n, g)| format!("{n} ×{g:.1}"))
        .collect();
    println!("weight-scale gains (others 1): {}", scaled.join(", "));
    let template = Template::bundled();
    let built = rig::Rig::from_deltas(&template, &prepared.deltas);
    let folds: Vec<String> = (0..52)
        .filter_map(|k| {
            let mut w = [0f32; 52];
            w[k] = 1.0;
            // mouthClose is a corrective of jawOpen (it closes an opened jaw's lips).
            if rig::ARKIT[k] == "mouthClose" {
                w[rig::index("jawOpen").expect("ARKit name")] = 1.0;
            }
            let c = built.worst_normal_cosine(&built.linear_shape(&w));
            (c < 0.2).then(|| format!("{} {c:.2}", rig::ARKIT[k]))
        })
        .collect();
    println!(
        "shapes whose worst triangle turns past ~78° at weight 1 (normal cosine): {}",
        if folds.is_empty() {
            "none".to_string()
        } else {
            folds.join(", ")
        }
    );
    let tmp = PathBuf::from(format!("{out}.partial"));
    std::fs::write(&tmp, &bytes)?;
    std::fs::rename(&tmp, &out)?;
    println!(
        "wrote {out}: {} bytes, sha256 {}",
        bytes.len(),
        moodshift::track::asset_sha256(&bytes)
    );
    Ok(())
}
