//! `rig`: the rig's table, contact sheets and photo round trips.

use std::path::Path;

use anyhow::Context;

pub(super) fn run_rig(
    table: bool,
    sheet: Option<&Path>,
    framing: moodshift::face::sheet::Framing,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::face::{Template, blendshapes::BlendshapeNet, check, rig};
    let template = Template::bundled();
    let rig = rig::Rig::canonical(&template);
    if let Some(path) = sheet {
        let out = moodshift::media::OutputFile::create(path, &[], overwrite)?;
        let (image, names) = moodshift::face::sheet::contact_sheet(&template, &rig, framing);
        image
            .save_with_format(out.temp_path(), image::ImageFormat::Png)
            .with_context(|| format!("writing {}", path.display()))?;
        out.commit()?;
        println!(
            "{}: {} shapes, 4 per row, each as front 0.5 | front 1 | 3/4 0.5 | 3/4 1: {}",
            path.display(),
            names.len(),
            names.join(", ")
        );
        return Ok(());
    }
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rows = check::response_table(&net, &rig).map_err(anyhow::Error::msg)?;
    println!(
        "| shape | own score 0 → 1 | own rise | largest rise | recognised | monotonic | max move cm |"
    );
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        let curve: Vec<String> = r.own_curve.iter().map(|v| format!("{v:.2}")).collect();
        println!(
            "| {} | {} | {:+.2} | {} {:+.2} | {} | {} | {:.2} |",
            rig::ARKIT[r.shape],
            curve.join(" "),
            r.rise[r.shape],
            rig::ARKIT[r.top()],
            r.rise[r.top()],
            if r.recognised() { "yes" } else { "no" },
            if r.monotonic() { "yes" } else { "no" },
            r.magnitude
        );
    }
    let ok = rows
        .iter()
        .filter(|r| r.recognised() && r.monotonic())
        .count();
    println!(
        "\n{ok} of {} geometric shapes recognised and monotonic",
        rows.len()
    );
    if table {
        let names: Vec<&str> = rig::ARKIT[..51].to_vec();
        println!("\n| shape \\ output | {} |", names.join(" | "));
        println!("|---|{}", "---|".repeat(names.len()));
        for r in &rows {
            let cells: Vec<String> = (0..51).map(|i| format!("{:+.2}", r.rise[i])).collect();
            println!("| {} | {} |", rig::ARKIT[r.shape], cells.join(" | "));
        }
    }
    Ok(())
}

pub(super) fn run_rig_image(
    input: &Path,
    composites: Option<&Path>,
    overwrite: bool,
) -> anyhow::Result<()> {
    use moodshift::export::still::{StillFace, round_trip};
    use moodshift::face::blendshapes::BlendshapeNet;
    let out = composites
        .map(|p| moodshift::media::OutputFile::create(p, &[input], overwrite))
        .transpose()?;
    let image = image::open(input)
        .with_context(|| format!("{}: not a readable image", input.display()))?
        .to_rgb8();
    let net = BlendshapeNet::load().map_err(anyhow::Error::msg)?;
    let rig = moodshift::face::rig::Rig::canonical(&moodshift::face::Template::bundled());
    let face =
        StillFace::analyse(image, &net, &rig).with_context(|| input.display().to_string())?;
    let rows = round_trip(&face, &rig, &net)?;
    println!("| shape | network before | after (re-tracked) | rise |");
    println!("|---|---|---|---|");
    for r in &rows {
        match r.after {
            Some(a) => println!(
                "| {} | {:.2} | {a:.2} | {:+.2} |",
                r.shape,
                r.before,
                a - r.before
            ),
            None => println!("| {} | {:.2} | face lost | – |", r.shape, r.before),
        }
    }
    if let (Some(out), Some(path)) = (out, composites) {
        let (w, h) = face.image().dimensions();
        let mut sheet = image::RgbImage::new(w * (rows.len() as u32 + 1), h);
        image::imageops::overlay(&mut sheet, face.image(), 0, 0);
        for (i, r) in rows.iter().enumerate() {
            image::imageops::overlay(&mut sheet, &r.image, i64::from(w) * (i as i64 + 1), 0);
        }
        sheet
            .save_with_format(out.temp_path(), image::ImageFormat::Png)
            .with_context(|| format!("writing {}", path.display()))?;
        out.commit()?;
        let names: Vec<&str> = rows.iter().map(|r| r.shape).collect();
        println!("{}: untouched, then {}", path.display(), names.join(", "));
    }
    Ok(())
}
