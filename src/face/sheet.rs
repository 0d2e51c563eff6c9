//! The rig's contact sheet: every shape at weights 0.5 and 1, shaded, front and ¾ view, so a
//! person can judge it (`moodshift rig --sheet rig.png`).

use image::{Rgb, RgbImage};

use super::rig::{ARKIT, NO_GEOMETRY, Rig};
use super::topology::{self, Template};

/// Side of one rendered view in pixels.
pub const VIEW: u32 = 128;

/// What a sheet view shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Framing {
    /// The whole face.
    Face,
    /// A close-up of the mouth (most shapes move only the lips).
    Mouth,
}

impl Framing {
    /// Width of the view in cm and the point (x, y, cm) at its centre, for a view turned by
    /// `(sin, cos)` of the yaw: the mouth close-up centres on the neutral face's mouth corners.
    fn window(self, template: &Template, (s, c): (f32, f32)) -> (f32, [f32; 2]) {
        match self {
            Framing::Face => (19.5, [0.0, -0.6]),
            Framing::Mouth => {
                let [a, b] = topology::MOUTH_CORNERS.map(|i| template.mesh.positions[i]);
                let x = |p: [f32; 3]| p[0] * c + p[2] * s;
                (7.0, [(x(a) + x(b)) / 2.0, (a[1] + b[1]) / 2.0])
            }
        }
    }
}

/// Renders `points` (cm) with the template's triangles into a `VIEW`-sized shaded image, turned
/// by `yaw` radians about the vertical axis (orthographic, light from the viewer, z-buffered).
pub fn render(template: &Template, points: &[[f32; 3]], yaw: f32, framing: Framing) -> RgbImage {
    let (s, c) = yaw.sin_cos();
    let turned: Vec<[f32; 3]> = points
        .iter()
        .map(|p| [p[0] * c + p[2] * s, p[1], -p[0] * s + p[2] * c])
        .collect();
    let (width, centre) = framing.window(template, (s, c));
    let scale = VIEW as f32 / width;
    let screen: Vec<[f32; 3]> = turned
        .iter()
        .map(|p| {
            [
                VIEW as f32 / 2.0 + (p[0] - centre[0]) * scale,
                VIEW as f32 / 2.0 - (p[1] - centre[1]) * scale,
                p[2],
            ]
        })
        .collect();
    // Smooth vertex normals from the turned mesh.
    let mut normals = vec![[0f32; 3]; points.len()];
    for t in &template.triangles {
        let [a, b, cc] = t.map(|i| turned[i as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [cc[0] - a[0], cc[1] - a[1], cc[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in t {
            for k in 0..3 {
                normals[i as usize][k] += n[k];
            }
        }
    }
    for n in &mut normals {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-9);
        for k in n.iter_mut() {
            *k /= len;
        }
    }
    let mut img = RgbImage::from_pixel(VIEW, VIEW, Rgb([40, 40, 48]));
    let mut depth = vec![f32::MIN; (VIEW * VIEW) as usize];
    for t in &template.triangles {
        let idx = t.map(|i| i as usize);
        let [p0, p1, p2] = idx.map(|i| screen[i]);
        let area = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p2[0] - p0[0]) * (p1[1] - p0[1]);
        if area.abs() < 1e-9 {
            continue;
        }
        let (x0, x1) = (
            p0[0].min(p1[0]).min(p2[0]).floor().max(0.0) as u32,
            p0[0].max(p1[0]).max(p2[0]).ceil().min(VIEW as f32 - 1.0) as u32,
        );
        let (y0, y1) = (
            p0[1].min(p1[1]).min(p2[1]).floor().max(0.0) as u32,
            p0[1].max(p1[1]).max(p2[1]).ceil().min(VIEW as f32 - 1.0) as u32,
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let w0 = ((p1[0] - px) * (p2[1] - py) - (p2[0] - px) * (p1[1] - py)) / area;
                let w1 = ((p2[0] - px) * (p0[1] - py) - (p0[0] - px) * (p2[1] - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * p0[2] + w1 * p1[2] + w2 * p2[2];
                let slot = (y * VIEW + x) as usize;
                if z <= depth[slot] {
                    continue;
                }
                depth[slot] = z;
                let n: Vec<f32> = (0..3)
                    .map(|k| {
                        w0 * normals[idx[0]][k] + w1 * normals[idx[1]][k] + w2 * normals[idx[2]][k]
                    })
                    .collect();
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-9);
                let shade = 0.15 + 0.85 * (n[2] / len).abs();
                let skin = [222.0, 184.0, 160.0];
                img.put_pixel(x, y, Rgb(skin.map(|c: f32| (c * shade) as u8)));
            }
        }
    }
    img
}

/// The sheet: the neutral, then every shape with geometry, four views each (front 0.5, front 1,
/// ¾ 0.5, ¾ 1), in [`ARKIT`] order, four shapes per row. Returns the image and the names in order.
pub fn contact_sheet(
    template: &Template,
    rig: &Rig,
    framing: Framing,
) -> (RgbImage, Vec<&'static str>) {
    let mut names = vec!["neutral"];
    names.extend(ARKIT.iter().copied().filter(|n| !NO_GEOMETRY.contains(n)));
    let per_row = 4u32;
    let cell_w = 4 * VIEW + 8;
    let rows = (names.len() as u32).div_ceil(per_row);
    let mut sheet = RgbImage::from_pixel(per_row * cell_w, rows * (VIEW + 8), Rgb([20, 20, 24]));
    let yaw = 35f32.to_radians();
    for (n, name) in names.iter().enumerate() {
        let k = ARKIT.iter().position(|a| a == name);
        let (cx, cy) = (
            (n as u32 % per_row) * cell_w,
            (n as u32 / per_row) * (VIEW + 8),
        );
        for (v, (w, turn)) in [(0.5, 0.0), (1.0, 0.0), (0.5, yaw), (1.0, yaw)]
            .iter()
            .enumerate()
        {
            let mut weights = [0f32; 52];
            if let Some(k) = k {
                weights[k] = *w;
            }
            let view = render(template, &rig.shape(&weights), *turn, framing);
            image::imageops::overlay(
                &mut sheet,
                &view,
                i64::from(cx + v as u32 * VIEW),
                i64::from(cy),
            );
        }
    }
    (sheet, names)
}
