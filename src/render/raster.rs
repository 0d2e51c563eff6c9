//! The CPU rasteriser: a z-buffered triangle mesh into per-pixel passes — coverage (anti-aliased
//! at the silhouette from four rotated-grid samples per pixel), camera depth, smooth normal and
//! texture coordinate, all interpolated perspective-correctly. Rows are split into bands that
//! rayon renders in parallel, each band walking only the triangles that reach it.

use rayon::prelude::*;

/// A mesh in screen space.
#[derive(Clone, Copy, Debug)]
pub struct ScreenMesh<'a> {
    /// Image position of each vertex, pixels (x right, y down).
    pub xy: &'a [[f32; 2]],
    /// Camera depth of each vertex (distance along the view axis, > 0).
    pub depth: &'a [f32],
    /// Unit normal of each vertex in the camera frame (z toward the viewer).
    pub normals: &'a [[f32; 3]],
    /// Texture coordinate of each vertex.
    pub uvs: &'a [[f32; 2]],
    /// Triangles (vertex indices).
    pub triangles: &'a [[u32; 3]],
}

/// Per-pixel results over the rectangle of the frame the mesh covers (row-major; pixel `i` is
/// frame pixel `(x0 + i % width, y0 + i / width)`), so a face costs what it covers, not what the
/// frame measures.
#[derive(Clone, Debug, PartialEq)]
pub struct Passes {
    /// Frame size, pixels.
    pub frame_size: (u32, u32),
    /// Left edge of the rectangle in the frame.
    pub x0: u32,
    /// Top edge of the rectangle in the frame.
    pub y0: u32,
    /// Rectangle width, pixels.
    pub width: u32,
    /// Rectangle height, pixels.
    pub height: u32,
    /// Fraction of the pixel the mesh covers, 0 … 1.
    pub coverage: Vec<f32>,
    /// Camera depth of the visible surface (`f32::INFINITY` where empty).
    pub depth: Vec<f32>,
    /// Unit normal of the visible surface, camera frame (zero where empty).
    pub normal: Vec<[f32; 3]>,
    /// Texture coordinate of the visible surface (zero where empty).
    pub uv: Vec<[f32; 2]>,
}

impl Passes {
    /// Frame coordinates of pixel `i`.
    pub fn frame_xy(&self, i: usize) -> (u32, u32) {
        let w = self.width as usize;
        (self.x0 + (i % w) as u32, self.y0 + (i / w) as u32)
    }

    /// The pixel at frame coordinates, if inside the rectangle.
    pub fn index(&self, x: u32, y: u32) -> Option<usize> {
        let inside =
            x >= self.x0 && y >= self.y0 && x < self.x0 + self.width && y < self.y0 + self.height;
        inside.then(|| ((y - self.y0) * self.width + (x - self.x0)) as usize)
    }
}

/// Sample positions inside a pixel (rotated grid).
const SAMPLES: [[f32; 2]; 4] = [
    [0.375, 0.125],
    [0.875, 0.375],
    [0.625, 0.875],
    [0.125, 0.625],
];
const BAND: u32 = 16;

struct Prepared {
    /// Screen positions.
    p: [[f32; 2]; 3],
    /// 1 / depth of each corner.
    inv_depth: [f32; 3],
    /// 1 / (twice the signed area).
    inv_area: f32,
    /// Bounding box in pixels (x0, y0, x1, y1), inclusive.
    bbox: [i32; 4],
}

/// `window`: the pixels (x0, y0, x1, y1, inclusive) to cover.
fn prepare(mesh: &ScreenMesh, t: [u32; 3], window: [i32; 4]) -> Option<Prepared> {
    let idx = t.map(|i| i as usize);
    if idx
        .iter()
        .any(|&i| i >= mesh.xy.len() || mesh.depth[i] <= 0.0)
    {
        return None;
    }
    let p = idx.map(|i| mesh.xy[i]);
    let area =
        (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
    if area.abs() < 1e-12 || !area.is_finite() {
        return None;
    }
    let x0 = p.iter().map(|q| q[0]).fold(f32::MAX, f32::min).floor() as i32;
    let x1 = p.iter().map(|q| q[0]).fold(f32::MIN, f32::max).ceil() as i32;
    let y0 = p.iter().map(|q| q[1]).fold(f32::MAX, f32::min).floor() as i32;
    let y1 = p.iter().map(|q| q[1]).fold(f32::MIN, f32::max).ceil() as i32;
    let bbox = [
        x0.max(window[0]),
        y0.max(window[1]),
        x1.min(window[2]),
        y1.min(window[3]),
    ];
    if bbox[0] > bbox[2] || bbox[1] > bbox[3] {
        return None;
    }
    Some(Prepared {
        p,
        inv_depth: idx.map(|i| 1.0 / mesh.depth[i]),
        inv_area: 1.0 / area,
        bbox,
    })
}

impl Prepared {
    /// Screen-space barycentric coordinates of a point.
    fn barycentric(&self, x: f32, y: f32) -> [f32; 3] {
        let [a, b, c] = self.p;
        let w0 = ((b[0] - x) * (c[1] - y) - (c[0] - x) * (b[1] - y)) * self.inv_area;
        let w1 = ((c[0] - x) * (a[1] - y) - (a[0] - x) * (c[1] - y)) * self.inv_area;
        [w0, w1, 1.0 - w0 - w1]
    }

    /// At each of pixel (x, y)'s [`SAMPLES`]: 1 / depth, and whether the triangle covers it —
    /// inside where all three barycentric coordinates are ≥ 0, four samples side by side (the
    /// compiler vectorises the lanes).
    fn sample_depths(&self, x: i32, y: i32) -> ([f32; SAMPLES.len()], [bool; SAMPLES.len()]) {
        let [a, b, c] = self.p;
        let (mut inv, mut inside) = ([0.0f32; SAMPLES.len()], [false; SAMPLES.len()]);
        for (s, off) in SAMPLES.iter().enumerate() {
            let (x, y) = (x as f32 + off[0], y as f32 + off[1]);
            let w0 = ((b[0] - x) * (c[1] - y) - (c[0] - x) * (b[1] - y)) * self.inv_area;
            let w1 = ((c[0] - x) * (a[1] - y) - (a[0] - x) * (c[1] - y)) * self.inv_area;
            let w2 = 1.0 - w0 - w1;
            inside[s] = w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0;
            inv[s] = w0 * self.inv_depth[0] + w1 * self.inv_depth[1] + w2 * self.inv_depth[2];
        }
        (inv, inside)
    }

    /// Perspective-correct weights from screen-space ones, and 1 / depth.
    fn perspective(&self, w: [f32; 3]) -> ([f32; 3], f32) {
        let q = [
            w[0] * self.inv_depth[0],
            w[1] * self.inv_depth[1],
            w[2] * self.inv_depth[2],
        ];
        let inv = q[0] + q[1] + q[2];
        ([q[0] / inv, q[1] / inv, q[2] / inv], inv)
    }
}

/// Rasterises `mesh` into a `width` × `height` frame (passes cover the mesh's rectangle).
pub fn rasterize(mesh: &ScreenMesh, width: u32, height: u32) -> Passes {
    rasterize_with(mesh, None, width, height, None).0
}

/// Rasterises `mesh` like [`rasterize`], only the frame pixels in `window` (x0, y0, x1, y1,
/// inclusive): each of them exactly as [`rasterize`] would, none outside (a caller that reads a
/// small part of a large mesh pays for that part).
pub fn rasterize_window(mesh: &ScreenMesh, width: u32, height: u32, window: [u32; 4]) -> Passes {
    rasterize_with(mesh, None, width, height, Some(window)).0
}

/// Rasterises `mesh` like [`rasterize`] and interpolates a second set of vertex normals,
/// `other_normals`, over the same visible surface (the compositor relights a warped source pixel
/// by its normal in the target and in the source frame): one pass instead of two.
pub fn rasterize_with_normals(
    mesh: &ScreenMesh,
    other_normals: &[[f32; 3]],
    width: u32,
    height: u32,
) -> (Passes, Vec<[f32; 3]>) {
    rasterize_with(mesh, Some(other_normals), width, height, None)
}

fn rasterize_with(
    mesh: &ScreenMesh,
    other_normals: Option<&[[f32; 3]]>,
    width: u32,
    height: u32,
    window: Option<[u32; 4]>,
) -> (Passes, Vec<[f32; 3]>) {
    let frame = [0, 0, width as i32 - 1, height as i32 - 1];
    let window = window.map_or(frame, |w| {
        [
            (w[0] as i32).max(frame[0]),
            (w[1] as i32).max(frame[1]),
            (w[2] as i32).min(frame[2]),
            (w[3] as i32).min(frame[3]),
        ]
    });
    let prepared: Vec<(usize, Prepared)> = mesh
        .triangles
        .iter()
        .enumerate()
        .filter_map(|(k, &t)| prepare(mesh, t, window).map(|p| (k, p)))
        .collect();
    let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, -1, -1);
    for (_, t) in &prepared {
        x0 = x0.min(t.bbox[0]);
        y0 = y0.min(t.bbox[1]);
        x1 = x1.max(t.bbox[2]);
        y1 = y1.max(t.bbox[3]);
    }
    let (rx, ry, rw, rh) = if x1 < x0 {
        (0, 0, 0, 0)
    } else {
        (
            x0 as u32,
            y0 as u32,
            (x1 - x0 + 1) as u32,
            (y1 - y0 + 1) as u32,
        )
    };
    let n = (rw * rh) as usize;
    let mut passes = Passes {
        frame_size: (width, height),
        x0: rx,
        y0: ry,
        width: rw,
        height: rh,
        coverage: vec![0.0; n],
        depth: vec![f32::INFINITY; n],
        normal: vec![[0.0; 3]; n],
        uv: vec![[0.0; 2]; n],
    };
    let mut other = vec![[0.0f32; 3]; if other_normals.is_some() { n } else { 0 }];
    if n == 0 {
        return (passes, other);
    }
    let w = rw as usize;
    let band_px = BAND as usize * w;
    let bands = n.div_ceil(band_px);
    let origin = (rx as i32, ry as i32);
    let mut other_bands: Vec<&mut [[f32; 3]]> = if other.is_empty() {
        (0..bands).map(|_| &mut [][..]).collect()
    } else {
        other.chunks_mut(band_px).collect()
    };
    let outs: Vec<BandOut> = passes
        .coverage
        .chunks_mut(band_px)
        .zip(passes.depth.chunks_mut(band_px))
        .zip(passes.normal.chunks_mut(band_px))
        .zip(passes.uv.chunks_mut(band_px))
        .zip(other_bands.drain(..))
        .map(|((((coverage, depth), normal), uv), other)| BandOut {
            coverage,
            depth,
            normal,
            uv,
            other,
        })
        .collect();
    outs.into_par_iter().enumerate().for_each(|(band, out)| {
        let y_start = origin.1 + band as i32 * BAND as i32;
        let rows = (out.coverage.len() / w) as i32;
        render_band(
            mesh,
            other_normals,
            &prepared,
            w,
            origin.0,
            y_start,
            rows,
            out,
        );
    });
    (passes, other)
}

struct BandOut<'a> {
    coverage: &'a mut [f32],
    depth: &'a mut [f32],
    normal: &'a mut [[f32; 3]],
    uv: &'a mut [[f32; 2]],
    /// The second normals' pass (empty when there are none).
    other: &'a mut [[f32; 3]],
}

/// The unit normal interpolated with weights `pw` from the corners `t` of `normals`.
fn interpolated_normal(normals: &[[f32; 3]], t: [usize; 3], pw: [f32; 3]) -> [f32; 3] {
    let mut nrm = [0.0f32; 3];
    for (corner, &v) in t.iter().enumerate() {
        for (acc, &x) in nrm.iter_mut().zip(&normals[v]) {
            *acc += pw[corner] * x;
        }
    }
    let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2])
        .sqrt()
        .max(1e-12);
    nrm.map(|c| c / len)
}

/// Renders rows `y_start ..` (frame coordinates) of a band whose pixels start at frame column
/// `x_origin`, `w` pixels wide.
#[allow(clippy::too_many_arguments)]
fn render_band(
    mesh: &ScreenMesh,
    other_normals: Option<&[[f32; 3]]>,
    prepared: &[(usize, Prepared)],
    w: usize,
    x_origin: i32,
    y_start: i32,
    rows: i32,
    out: BandOut,
) {
    let BandOut {
        coverage,
        depth,
        normal,
        uv,
        other,
    } = out;
    let y_end = y_start + rows - 1;
    let samples = coverage.len() * SAMPLES.len();
    // Per sample: 1 / depth of the nearest surface (0 = empty) and its triangle.
    let mut nearest = vec![0.0f32; samples];
    let mut owner = vec![u32::MAX; samples];
    let mut touched = false;
    for (slot, (_, tri)) in prepared.iter().enumerate() {
        let [x0, y0, x1, y1] = tri.bbox;
        if y1 < y_start || y0 > y_end {
            continue;
        }
        touched = true;
        for y in y0.max(y_start)..=y1.min(y_end) {
            let row = (y - y_start) as usize * w;
            for x in x0..=x1 {
                let k0 = (row + (x - x_origin) as usize) * SAMPLES.len();
                let (inv, inside) = tri.sample_depths(x, y);
                let near = &mut nearest[k0..k0 + SAMPLES.len()];
                let own = &mut owner[k0..k0 + SAMPLES.len()];
                for s in 0..SAMPLES.len() {
                    if inside[s] && inv[s] > near[s] {
                        near[s] = inv[s];
                        own[s] = slot as u32;
                    }
                }
            }
        }
    }
    if !touched {
        return;
    }
    for pixel in 0..coverage.len() {
        let ks = pixel * SAMPLES.len()..(pixel + 1) * SAMPLES.len();
        let covered = owner[ks.clone()].iter().filter(|&&o| o != u32::MAX).count();
        if covered == 0 {
            continue;
        }
        coverage[pixel] = covered as f32 / SAMPLES.len() as f32;
        // The front-most sample's triangle, evaluated at the pixel centre.
        let front = ks
            .filter(|&k| owner[k] != u32::MAX)
            .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]))
            .expect("a covered sample");
        let (tri_index, tri) = &prepared[owner[front] as usize];
        let (x, y) = (
            (pixel % w) as f32 + x_origin as f32 + 0.5,
            (pixel / w) as f32 + y_start as f32 + 0.5,
        );
        let (pw, inv) = tri.perspective(tri.barycentric(x, y));
        depth[pixel] = 1.0 / inv.max(1e-12);
        let t = mesh.triangles[*tri_index].map(|i| i as usize);
        let mut tex = [0.0f32; 2];
        for (corner, &v) in t.iter().enumerate() {
            for (acc, &x) in tex.iter_mut().zip(&mesh.uvs[v]) {
                *acc += pw[corner] * x;
            }
        }
        normal[pixel] = interpolated_normal(mesh.normals, t, pw);
        uv[pixel] = tex;
        if let Some(normals) = other_normals {
            other[pixel] = interpolated_normal(normals, t, pw);
        }
    }
}
