//! Builds `assets/face/ict_teeth.bin` from ICT-FaceKit's compact extract: its teeth rows moved
//! with the lips onto MediaPipe's canonical face (`moodshift::face::ict::transfer`), the lower
//! row's jaw motion at the bundled rig's weight scale. Run by `assets/face/prepare_ict_rig.sh`
//! after the rig:
//!
//!   cargo run --release --example prepare_ict_teeth -- ../shared/face/ict-facekit assets/face/ict_teeth.bin

use std::path::PathBuf;

use moodshift::face::Template;
use moodshift::face::ict::{self, IctModel};
use moodshift::face::rig::{self, Rig};
use moodshift::face::teeth::JAW_SHAPES;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(dir), Some(out)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: prepare_ict_teeth ICT_DIR OUT.bin");
    };
    let model = IctModel::load(&PathBuf::from(&dir)).map_err(anyhow::Error::msg)?;
    let template = Template::bundled();
    let transfer = ict::transfer(&model, &template).map_err(anyhow::Error::msg)?;
    let bundled = Rig::canonical(&template);
    let mut teeth = transfer.teeth;
    // The rig's weight scale of each jaw shape: its bundled magnitude over the transferred one.
    for (name, d) in JAW_SHAPES.iter().zip(&mut teeth.jaw) {
        let k = rig::index(name).expect("ARKit name");
        let norm = |d: &[[f32; 3]]| {
            d.iter()
                .map(|v| v.iter().map(|c| c * c).sum::<f32>())
                .sum::<f32>()
                .sqrt()
        };
        let gain = norm(&bundled.deltas[k][..468]) / norm(&transfer.deltas[k]).max(1e-9);
        println!("{name}: weight scale ×{gain:.2}");
        for v in d.iter_mut().flatten() {
            *v *= gain;
        }
    }
    let bytes = teeth.encode().map_err(anyhow::Error::msg)?;
    let tmp = PathBuf::from(format!("{out}.partial"));
    std::fs::write(&tmp, &bytes)?;
    std::fs::rename(&tmp, &out)?;
    println!(
        "wrote {out}: {} vertices, {} triangles, {} bytes, sha256 {}",
        teeth.positions.len(),
        teeth.triangles.len(),
        bytes.len(),
        moodshift::track::asset_sha256(&bytes)
    );
    Ok(())
}
