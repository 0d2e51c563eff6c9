//! Close-up contact sheet of the compositor's eyes and mouth on the bundled astronaut photo:
//! per row one target expression (the bundled neutral → X model on the fitted weights), as
//! source eyes | target eyes | source mouth | target mouth, 4× enlarged.
//!
//! `cargo run --release --example composite_sheet -- docs/composite_sheet.png`

use image::{RgbImage, imageops};
use moodshift::export::still::StillFace;
use moodshift::face::Template;
use moodshift::face::blendshapes::BlendshapeNet;
use moodshift::face::rig::Rig;
use moodshift::face::topology::{
    LEFT_EYE_UPPER, OUTER_LIP_LOWER, OUTER_LIP_UPPER, RIGHT_EYE_UPPER,
};
use moodshift::mapping::{Expression, ModelSet};

/// The box around `ids` of `points`, grown by `pad` pixels: (x, y, width, height).
fn boxed(points: &[[f32; 3]], ids: &[usize], pad: f32) -> (u32, u32, u32, u32) {
    let xs = ids.iter().map(|&i| points[i][0]);
    let ys = ids.iter().map(|&i| points[i][1]);
    let (x0, x1) = xs.fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(x), b.max(x)));
    let (y0, y1) = ys.fold((f32::MAX, f32::MIN), |(a, b), y| (a.min(y), b.max(y)));
    let (x0, y0) = ((x0 - pad).max(0.0), (y0 - pad).max(0.0));
    (
        x0 as u32,
        y0 as u32,
        (x1 + pad - x0) as u32,
        (y1 + pad - y0) as u32,
    )
}

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "composite_sheet.png".into());
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rig = Rig::canonical(&Template::bundled());
    let image = image::open(moodshift::samples::astronaut())?.to_rgb8();
    let face = StillFace::analyse(image, &net, &rig)?;
    let points = face.project(&rig, &face.weights);
    let eyes: Vec<usize> = RIGHT_EYE_UPPER
        .iter()
        .chain(&LEFT_EYE_UPPER)
        .copied()
        .collect();
    let lips: Vec<usize> = OUTER_LIP_UPPER
        .iter()
        .chain(&OUTER_LIP_LOWER)
        .copied()
        .collect();
    let eye_box = boxed(&points, &eyes, 14.0);
    let mouth_box = boxed(&points, &lips, 8.0);
    let crop = |img: &RgbImage, b: (u32, u32, u32, u32)| {
        let c = imageops::crop_imm(img, b.0, b.1, b.2, b.3).to_image();
        imageops::resize(&c, b.2 * 4, b.3 * 4, imageops::FilterType::Nearest)
    };
    let rows = [Expression::Happy, Expression::Surprised, Expression::Angry];
    let (ew, mw) = (eye_box.2 * 4, mouth_box.2 * 4);
    let row_h = eye_box.3.max(mouth_box.3) * 4;
    let mut sheet = RgbImage::from_pixel(
        2 * ew + 2 * mw + 12,
        rows.len() as u32 * (row_h + 4),
        [255; 3].into(),
    );
    for (r, e) in rows.iter().enumerate() {
        let route = ModelSet::bundled()
            .route(Expression::Neutral, *e)
            .map_err(anyhow::Error::msg)?;
        let target = route.map(&face.weights);
        let edited = face.compose(&rig, &target);
        let y = r as u32 * (row_h + 4);
        let tiles = [
            crop(face.image(), eye_box),
            crop(&edited, eye_box),
            crop(face.image(), mouth_box),
            crop(&edited, mouth_box),
        ];
        let mut x = 0;
        for t in tiles {
            imageops::replace(&mut sheet, &t, i64::from(x), i64::from(y));
            x += t.width() + 4;
        }
        println!("row {}: {e}", r + 1);
    }
    sheet.save(&out)?;
    println!("wrote {out}: source eyes | target eyes | source mouth | target mouth");
    Ok(())
}
