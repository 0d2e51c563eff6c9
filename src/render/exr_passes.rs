//! Render passes as one multi-layer OpenEXR file of the whole frame: `colour` (R, G, B, A =
//! coverage), `depth` (Z, camera depth in cm, 0 where empty), `normal` (X, Y, Z, camera frame) and
//! `uv` (U, V), all 32-bit float, lossless ZIP compression; zero outside the face.

use std::path::Path;

use exr::prelude::*;

use super::Passes;

/// Writes `passes` with the shaded `colour` (RGB per pixel of the passes' rectangle) to `path`.
pub fn write_passes(
    path: &Path,
    passes: &Passes,
    colour: &[[f32; 3]],
) -> std::result::Result<(), String> {
    let (fw, fh) = passes.frame_size;
    let size = Vec2(fw as usize, fh as usize);
    let channel = |name: &str, values: Vec<f32>| AnyChannel::new(name, FlatSamples::F32(values));
    let layer = |name: &str, channels: Vec<AnyChannel<FlatSamples>>| {
        Layer::new(
            size,
            LayerAttributes::named(name),
            Encoding::SMALL_LOSSLESS,
            AnyChannels::sort(SmallVec::from_vec(channels)),
        )
    };
    let empty = |i: usize| passes.coverage[i] <= 0.0;
    // Frame pixel → value of the passes' pixel there, 0 outside the rectangle.
    let pick = |f: &dyn Fn(usize) -> f32| {
        (0..fw * fh)
            .map(|p| passes.index(p % fw, p / fw).map_or(0.0, f))
            .collect::<Vec<f32>>()
    };
    let layers = vec![
        layer(
            "colour",
            vec![
                channel("R", pick(&|i| colour[i][0])),
                channel("G", pick(&|i| colour[i][1])),
                channel("B", pick(&|i| colour[i][2])),
                channel("A", pick(&|i| passes.coverage[i])),
            ],
        ),
        layer(
            "depth",
            vec![channel(
                "Z",
                pick(&|i| if empty(i) { 0.0 } else { passes.depth[i] }),
            )],
        ),
        layer(
            "normal",
            vec![
                channel("X", pick(&|i| passes.normal[i][0])),
                channel("Y", pick(&|i| passes.normal[i][1])),
                channel("Z", pick(&|i| passes.normal[i][2])),
            ],
        ),
        layer(
            "uv",
            vec![
                channel("U", pick(&|i| passes.uv[i][0])),
                channel("V", pick(&|i| passes.uv[i][1])),
            ],
        ),
    ];
    let image = Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions(size)),
        SmallVec::<[_; 2]>::from_vec(layers),
    );
    image
        .write()
        .to_file(path)
        .map_err(|e| format!("writing {}: {e}", path.display()))
}

/// Reads a file written by [`write_passes`]: (layer name, channel name, samples) in file order.
pub fn read_layers(path: &Path) -> std::result::Result<Vec<(String, String, Vec<f32>)>, String> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(|e| format!("reading {}: {e}", path.display()))?;
    let mut out = Vec::new();
    for layer in &image.layer_data {
        let name = layer
            .attributes
            .layer_name
            .as_ref()
            .map(|t| t.to_string())
            .unwrap_or_default();
        for ch in &layer.channel_data.list {
            let values: Vec<f32> = ch.sample_data.values_as_f32().collect();
            out.push((name.clone(), ch.name.to_string(), values));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::face::Template;
    use crate::fit::{Camera, Pose};

    #[test]
    fn passes_survive_an_exr_round_trip() {
        let template = Template::bundled();
        let camera = Camera::centred(500.0, 160, 120);
        let pose = Pose {
            rotation_deg: [10.0, -5.0, 3.0],
            translation_cm: [0.0, 0.0, -45.0],
        };
        let passes = crate::render::render_face(
            &template,
            &template.mesh.positions,
            &pose,
            &camera,
            160,
            120,
        );
        let colour: Vec<[f32; 3]> = passes
            .normal
            .iter()
            .map(|n| [n[2] * 0.8, 0.5 * n[2], 0.25])
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("passes.exr");
        write_passes(&path, &passes, &colour).unwrap();
        let layers = read_layers(&path).unwrap();
        let get = |layer: &str, ch: &str| {
            layers
                .iter()
                .find(|(l, c, _)| l == layer && c == ch)
                .map(|(_, _, v)| v.clone())
                .unwrap_or_else(|| panic!("{layer}.{ch} missing"))
        };
        let (a, r, z, ny, v) = (
            get("colour", "A"),
            get("colour", "R"),
            get("depth", "Z"),
            get("normal", "Y"),
            get("uv", "V"),
        );
        assert_eq!(a.len(), 160 * 120);
        for p in 0..160 * 120 {
            let (x, y) = ((p % 160) as u32, (p / 160) as u32);
            match passes.index(x, y) {
                Some(i) => {
                    assert_eq!(a[p], passes.coverage[i]);
                    assert_eq!(r[p], colour[i][0]);
                    let d = if passes.coverage[i] > 0.0 {
                        passes.depth[i]
                    } else {
                        0.0
                    };
                    assert_eq!(z[p], d);
                    assert_eq!(ny[p], passes.normal[i][1]);
                    assert_eq!(v[p], passes.uv[i][1]);
                }
                None => assert_eq!((a[p], z[p]), (0.0, 0.0)),
            }
        }
        assert!(passes.coverage.iter().any(|&c| c > 0.0));
    }
}
