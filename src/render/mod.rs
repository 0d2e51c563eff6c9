//! The face renderer: the fitted mesh under a frame's pose and camera, rasterised on the CPU into
//! coverage, depth, normal and UV passes ([`raster`]) and shaded with the SH lighting model of
//! [`shading`].

pub mod exr_passes;
pub mod raster;
pub mod shading;

use nalgebra::Vector3;

use crate::face::topology::Template;
use crate::fit::{Camera, Pose};
pub use raster::{Passes, ScreenMesh, rasterize, rasterize_window, rasterize_with_normals};
pub use shading::{Lighting, sh_basis};

/// Smooth vertex normals (area-weighted) of a mesh, unit length, oriented like the triangles'
/// winding.
pub fn vertex_normals(positions: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Vec<Vector3<f64>> {
    let mut n = vec![Vector3::zeros(); positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let face = (positions[b] - positions[a]).cross(&(positions[c] - positions[a]));
        for v in [a, b, c] {
            n[v] += face;
        }
    }
    n.into_iter()
        .map(|v| v.try_normalize(1e-12).unwrap_or_else(Vector3::z))
        .collect()
}

/// A face mesh under a pose and camera: each of the 468 vertices' image position (pixels),
/// camera depth and outward unit normal in the camera frame.
pub struct PosedMesh {
    /// Image positions, pixels (x right, y down).
    pub xy: Vec<[f32; 2]>,
    /// Distances along the view axis.
    pub depth: Vec<f32>,
    /// Unit normals, camera frame, z toward the viewer, pointing out of the face.
    pub normals: Vec<[f32; 3]>,
}

/// Points (cm, model frame) under `pose`: their camera-frame positions, image positions (pixels)
/// and camera depths.
pub fn pose_points(
    points: &[[f32; 3]],
    pose: &Pose,
    camera: &Camera,
) -> (Vec<Vector3<f64>>, Vec<[f32; 2]>, Vec<f32>) {
    let r = pose.rotation();
    let t = pose.translation();
    let cam: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| r * Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) + t)
        .collect();
    let xy = cam
        .iter()
        .map(|p| {
            let q = camera.project(p);
            [q.x as f32, q.y as f32]
        })
        .collect();
    let depth = cam.iter().map(|p| (-p.z) as f32).collect();
    (cam, xy, depth)
}

/// Poses and projects the mesh `shape` (at least 468 points, cm, model frame).
pub fn pose_mesh(
    template: &Template,
    shape: &[[f32; 3]],
    pose: &Pose,
    camera: &Camera,
) -> PosedMesh {
    let (cam, xy, depth) = pose_points(&shape[..468], pose, camera);
    let normals = vertex_normals(&cam, &template.triangles);
    // The canonical mesh winds its triangles so that normals face out of the face; make sure of
    // it at the nose tip, which always faces the camera more than away from it.
    let nose = crate::face::topology::NOSE_TIP;
    let flip = normals[nose].dot(&-cam[nose]) < 0.0;
    PosedMesh {
        xy,
        depth,
        normals: normals
            .iter()
            .map(|n| {
                let n = if flip { -n } else { *n };
                [n.x as f32, n.y as f32, n.z as f32]
            })
            .collect(),
    }
}

/// Renders the face mesh `shape` (at least 468 points, cm, model frame) under `pose` and
/// `camera` into a `width` × `height` image's passes. Normals are in the camera frame, z toward
/// the viewer; UVs are the canonical mesh's.
pub fn render_face(
    template: &Template,
    shape: &[[f32; 3]],
    pose: &Pose,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Passes {
    let posed = pose_mesh(template, shape, pose, camera);
    let mesh = ScreenMesh {
        xy: &posed.xy,
        depth: &posed.depth,
        normals: &posed.normals,
        uvs: &template.mesh.uvs,
        triangles: &template.triangles,
    };
    rasterize(&mesh, width, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_quad_interpolates_uv_perspective_correctly() {
        // A square 20 cm wide in the plane z = −50 − 0.5 x (tilted), u along x, v along y.
        let camera = Camera::centred(400.0, 200, 200);
        let corners = [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)];
        let cam: Vec<Vector3<f64>> = corners
            .iter()
            .map(|&(x, y)| Vector3::new(x, y, -50.0 - 0.5 * x))
            .collect();
        let xy: Vec<[f32; 2]> = cam
            .iter()
            .map(|p| {
                let q = camera.project(p);
                [q.x as f32, q.y as f32]
            })
            .collect();
        let depth: Vec<f32> = cam.iter().map(|p| (-p.z) as f32).collect();
        let normals = vec![[0.0, 0.0, 1.0]; 4];
        let uvs: Vec<[f32; 2]> = corners
            .iter()
            .map(|&(x, y)| [((x + 10.0) / 20.0) as f32, ((y + 10.0) / 20.0) as f32])
            .collect();
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let mesh = ScreenMesh {
            xy: &xy,
            depth: &depth,
            normals: &normals,
            uvs: &uvs,
            triangles: &triangles,
        };
        let passes = rasterize(&mesh, 200, 200);
        let mut checked = 0;
        for py in (20..180).step_by(7) {
            for px in (20..180).step_by(7) {
                let Some(i) = passes.index(px as u32, py as u32) else {
                    continue;
                };
                if passes.coverage[i] < 1.0 {
                    continue;
                }
                // The ray through the pixel centre meets the plane at depth d.
                let (u, v) = (px as f64 + 0.5 - 100.0, 100.0 - (py as f64 + 0.5));
                // x = u d / f, z = −d, z = −50 − 0.5 x → d = 50 / (1 − 0.5 u / f).
                let d = 50.0 / (1.0 - 0.5 * u / 400.0);
                let (x, y) = (u * d / 400.0, v * d / 400.0);
                assert!(
                    (f64::from(passes.depth[i]) - d).abs() < 1e-3 * d,
                    "depth at {px},{py}"
                );
                assert!((f64::from(passes.uv[i][0]) - (x + 10.0) / 20.0).abs() < 1e-3);
                assert!((f64::from(passes.uv[i][1]) - (y + 10.0) / 20.0).abs() < 1e-3);
                checked += 1;
            }
        }
        assert!(checked > 200, "{checked}");
        // Anti-aliased edges: pixels on the silhouette are partly covered.
        let partial = passes
            .coverage
            .iter()
            .filter(|&&c| c > 0.0 && c < 1.0)
            .count();
        assert!(partial > 100, "{partial}");
    }

    #[test]
    fn the_frontal_face_faces_the_camera() {
        let template = Template::bundled();
        let camera = Camera::centred(800.0, 400, 400);
        let pose = Pose {
            rotation_deg: [0.0; 3],
            translation_cm: [0.0, 0.0, -40.0],
        };
        let passes = render_face(
            &template,
            &template.mesh.positions,
            &pose,
            &camera,
            400,
            400,
        );
        let covered = passes.coverage.iter().filter(|&&c| c > 0.0).count();
        assert!(covered > 20_000, "{covered}");
        // The centre of the image (near the nose) faces the viewer and sits about 40 cm away.
        let i = passes.index(200, 200).unwrap();
        assert!(passes.coverage[i] == 1.0);
        assert!(passes.normal[i][2] > 0.8, "{:?}", passes.normal[i]);
        assert!((passes.depth[i] - 40.0).abs() < 8.0, "{}", passes.depth[i]);
        // The mouth and eye openings are holes.
        let mouth = template.mesh.positions[13];
        let q = camera.project(
            &(pose.apply(&Vector3::new(
                f64::from(mouth[0]),
                f64::from(mouth[1] - 0.1),
                f64::from(mouth[2]),
            ))),
        );
        let at = passes.index(q.x as u32, q.y as u32).unwrap();
        assert!(passes.coverage[at] < 1.0, "mouth opening covered");
        // The passes cover the face's rectangle only.
        assert!(passes.width < 400 && passes.height < 400);
    }

    #[test]
    fn a_window_and_a_second_normal_set_change_no_pixel() {
        // The face at a slant, rasterised whole, within a window over its mouth, and with the
        // flipped normals as a second set: each pixel the same, bit for bit.
        let template = Template::bundled();
        let camera = Camera::centred(800.0, 400, 400);
        let pose = Pose {
            rotation_deg: [12.0, -20.0, 4.0],
            translation_cm: [1.0, -2.0, -40.0],
        };
        let posed = pose_mesh(&template, &template.mesh.positions, &pose, &camera);
        let flipped: Vec<[f32; 3]> = posed.normals.iter().map(|n| n.map(|c| -c)).collect();
        let mesh = |normals| ScreenMesh {
            xy: &posed.xy,
            depth: &posed.depth,
            normals,
            uvs: &template.mesh.uvs,
            triangles: &template.triangles,
        };
        let whole = rasterize(&mesh(&posed.normals[..]), 400, 400);
        let (paired, other) = rasterize_with_normals(&mesh(&posed.normals[..]), &flipped, 400, 400);
        assert_eq!(paired, whole);
        assert_eq!(other, rasterize(&mesh(&flipped[..]), 400, 400).normal);
        let mouth = posed.xy[13].map(|v| v as u32);
        let window = [mouth[0] - 40, mouth[1] - 20, mouth[0] + 40, mouth[1] + 20];
        let part = rasterize_window(&mesh(&posed.normals[..]), 400, 400, window);
        assert!(
            part.width <= 81 && part.height <= 41,
            "{}x{}",
            part.width,
            part.height
        );
        let mut covered = 0;
        for y in window[1]..=window[3] {
            for x in window[0]..=window[2] {
                let (i, j) = (whole.index(x, y).unwrap(), part.index(x, y).unwrap());
                assert_eq!(part.coverage[j], whole.coverage[i], "coverage at {x},{y}");
                assert_eq!(part.depth[j], whole.depth[i]);
                assert_eq!(part.normal[j], whole.normal[i]);
                assert_eq!(part.uv[j], whole.uv[i]);
                covered += usize::from(part.coverage[j] > 0.0);
            }
        }
        assert!(covered > 1000, "{covered}");
    }
}
