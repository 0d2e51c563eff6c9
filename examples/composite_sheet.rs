//! Close-up contact sheet of the compositor's eyes and mouth on the bundled astronaut photo
//! (her mouth open in a smile) and the bundled carphone clip's frame 15 (mouth closed): per row
//! one target expression (the bundled neutral → X model on the fitted weights), as source eyes |
//! target eyes | source mouth | target mouth, enlarged 4× (astronaut) and 8× (carphone).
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

/// The sheet of one face: rows happy, surprised, angry; tiles enlarged `zoom` times.
fn sheet_for(
    image: RgbImage,
    zoom: u32,
    net: &BlendshapeNet,
    rig: &Rig,
) -> anyhow::Result<RgbImage> {
    let face = StillFace::analyse(image, net, rig)?;
    let points = face.project(rig, &face.weights);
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
    let pad = 56.0 / zoom as f32;
    let eye_box = boxed(&points, &eyes, pad);
    let mouth_box = boxed(&points, &lips, pad / 1.75);
    let crop = |img: &RgbImage, b: (u32, u32, u32, u32)| {
        let c = imageops::crop_imm(img, b.0, b.1, b.2, b.3).to_image();
        imageops::resize(&c, b.2 * zoom, b.3 * zoom, imageops::FilterType::Nearest)
    };
    let rows = [Expression::Happy, Expression::Surprised, Expression::Angry];
    let (ew, mw) = (eye_box.2 * zoom, mouth_box.2 * zoom);
    let row_h = eye_box.3.max(mouth_box.3) * zoom;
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
        let edited = face.compose(rig, &target);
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
    Ok(sheet)
}

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "composite_sheet.png".into());
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rig = Rig::canonical(&Template::bundled());
    let astronaut = image::open(moodshift::samples::astronaut())?.to_rgb8();
    let carphone = moodshift::media::decode::FrameReader::open(&moodshift::samples::carphone())?
        .frame(15)?
        .image;
    let sheets = [
        sheet_for(astronaut, 4, &net, &rig)?,
        sheet_for(carphone, 8, &net, &rig)?,
    ];
    let width = sheets.iter().map(RgbImage::width).max().unwrap_or(1);
    let height = sheets.iter().map(|s| s.height() + 8).sum();
    let mut sheet = RgbImage::from_pixel(width, height, [255; 3].into());
    let mut y = 0;
    for s in &sheets {
        imageops::replace(&mut sheet, s, 0, i64::from(y));
        y += s.height() + 8;
    }
    sheet.save(&out)?;
    println!("wrote {out}: source eyes | target eyes | source mouth | target mouth");
    Ok(())
}
