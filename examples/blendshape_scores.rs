//! Developer tool: the largest score of every MediaPipe blendshape output over the frames of
//! real clips, to tell shapes the network hardly ever reports from shapes our rig gets wrong.
//! Usage: cargo run --release --example blendshape_scores -- CLIP...

use moodshift::face::blendshapes::{BlendshapeNet, NAMES};
use moodshift::track::{self, TrackerSettings};

fn main() -> anyhow::Result<()> {
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let never = std::sync::atomic::AtomicBool::new(false);
    for clip in std::env::args().skip(1) {
        let t = track::track_video(
            clip.as_ref(),
            TrackerSettings::default(),
            &|_, _| {},
            &never,
        )?;
        let mut max = [0f32; 52];
        for face in t.frames.iter().flatten() {
            let s = net
                .scores_for_landmarks(&face.points)
                .map_err(anyhow::Error::msg)?;
            for (m, v) in max.iter_mut().zip(s) {
                *m = m.max(v);
            }
        }
        let line: Vec<String> = (1..52)
            .map(|k| format!("{} {:.2}", NAMES[k], max[k]))
            .collect();
        println!("{clip}: {}", line.join(", "));
    }
    Ok(())
}
