//! MediaPipe's three custom TFLite ops of the attention face-mesh model, written here and
//! registered with tract-onnx through its public `op_register` (the converted ONNX file keeps them
//! as `TFL_*` nodes with their options as attributes).
//!
//! Semantics follow MediaPipe's `landmarks_to_transform_matrix.cc`, `transform_tensor_bilinear.cc`
//! and `transform_landmarks.cc` (version 2 of each), as documented in
//! `../shared/reference/mediapipe-models.md` §7.

use tract_onnx::model::ParsingContext;
use tract_onnx::pb::NodeProto;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;
use tract_onnx::tract_hir::tract_ndarray::{Array, Array3, Array4};

/// Registers the three ops on an ONNX framework value.
pub fn register(onnx: &mut tract_onnx::Onnx) {
    onnx.op_register.insert(
        "TFL_Landmarks2TransformMatrix",
        landmarks_to_transform_matrix,
    );
    onnx.op_register
        .insert("TFL_TransformTensorBilinear", transform_tensor_bilinear);
    onnx.op_register
        .insert("TFL_TransformLandmarks", transform_landmarks);
}

/// A row-major 4×4 matrix as the ops exchange it.
type Mat4 = [f32; 16];

/// Builds the matrix mapping crop pixels to landmark space (see [`Landmarks2TransformMatrix`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Landmarks2TransformMatrix {
    subset: Vec<usize>,
    left: usize,
    right: usize,
    out_w: usize,
    out_h: usize,
    scale_x: f32,
    scale_y: f32,
    target_rotation: f32,
}

impl Eq for Landmarks2TransformMatrix {}

impl Landmarks2TransformMatrix {
    /// The transform for landmarks given as `(x, y)` pairs (row `i` = landmark `i`).
    pub fn compute(&self, xy: impl Fn(usize) -> (f32, f32)) -> Mat4 {
        let (lx, ly) = xy(self.left);
        let (rx, ry) = xy(self.right);
        let rotation = self.target_rotation - (ry - ly).atan2(rx - lx);
        let (sin, cos) = rotation.sin_cos();
        let rotate = |x: f32, y: f32, s: f32| (x * cos - y * s, x * s + y * cos);
        let (mut min_x, mut min_y, mut max_x, mut max_y) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for &i in &self.subset {
            let (x, y) = xy(i);
            let (u, v) = rotate(x, y, sin);
            min_x = min_x.min(u);
            max_x = max_x.max(u);
            min_y = min_y.min(v);
            max_y = max_y.max(v);
        }
        let (w, h) = (max_x - min_x, max_y - min_y);
        let (mx, my) = ((min_x + max_x) / 2.0, (min_y + max_y) / 2.0);
        // Centre back in landmark space: rotate by −rotation.
        let (cx, cy) = rotate(mx, my, -sin);
        let sx = self.scale_x * w / self.out_w as f32;
        let sy = self.scale_y * h / self.out_h as f32;
        let (hw, hh) = (self.out_w as f32 / 2.0, self.out_h as f32 / 2.0);
        // Shift(c) · Rot(−r) · Scale(sx, sy) · Shift(−w/2, −h/2); Rot(−r) = [[cos, sin], [−sin, cos]].
        let (a, b, c, d) = (cos * sx, sin * sy, -sin * sx, cos * sy);
        [
            a,
            b,
            0.0,
            cx - a * hw - b * hh,
            c,
            d,
            0.0,
            cy - c * hw - d * hh,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
        ]
    }
}

impl Op for Landmarks2TransformMatrix {
    fn name(&self) -> StaticName {
        "Landmarks2TransformMatrix".into()
    }
    op_as_typed_op!();
}

impl EvalOp for Landmarks2TransformMatrix {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let input = args_1!(inputs);
        let lm = input.to_plain_array_view::<f32>()?;
        ensure!(
            lm.ndim() == 3 && lm.shape()[0] == 1,
            "landmarks must be [1, N, D]"
        );
        let n = lm.shape()[1];
        ensure!(
            self.subset
                .iter()
                .chain([&self.left, &self.right])
                .all(|&i| i < n),
            "landmark index out of range"
        );
        let m = self.compute(|i| (lm[[0, i, 0]], lm[[0, i, 1]]));
        let out = Array3::from_shape_vec((1, 4, 4), m.to_vec())?;
        Ok(tvec!(out.into_tvalue()))
    }
}

impl TypedOp for Landmarks2TransformMatrix {
    as_op!();

    fn output_facts(&self, _inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        Ok(tvec!(f32::fact([1usize, 4, 4])))
    }
}

fn landmarks_to_transform_matrix(
    _ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let index =
        |name: &str| -> TractResult<usize> { Ok(node.get_attr::<i64>(name)?.max(0) as usize) };
    let op = Landmarks2TransformMatrix {
        subset: node
            .get_attr_vec::<i64>("subset_idxs")?
            .into_iter()
            .map(|i| i.max(0) as usize)
            .collect(),
        left: index("left_rotation_idx")?,
        right: index("right_rotation_idx")?,
        out_w: index("output_width")?,
        out_h: index("output_height")?,
        scale_x: node.get_attr::<f32>("scale_x")?,
        scale_y: node.get_attr::<f32>("scale_y")?,
        target_rotation: node
            .get_attr_opt::<f32>("target_rotation_radians")?
            .unwrap_or(0.0),
    };
    Ok((inference_wrap(op, 1, matrix_rules), vec![]))
}

fn matrix_rules<'p>(
    _op: &dyn Op,
    s: &mut Solver,
    inputs: &'p [TensorProxy],
    outputs: &'p [TensorProxy],
) -> InferenceResult {
    check_input_arity(inputs, 1)?;
    check_output_arity(outputs, 1)?;
    s.equals(&outputs[0].datum_type, f32::datum_type())?;
    s.equals(
        &outputs[0].shape,
        ShapeFactoid::from(tvec![1.to_dim(), 4.to_dim(), 4.to_dim()]),
    )?;
    Ok(())
}

/// The first two rows of a 4×4 matrix, as `(a, b, tx, c, d, ty)`: `x' = a·x + b·y + tx`.
fn affine_rows(m: &[f32]) -> (f32, f32, f32, f32, f32, f32) {
    (m[0], m[1], m[3], m[4], m[5], m[7])
}

/// Samples a feature map on an `out_h × out_w` grid through a matrix (see
/// [`TransformTensorBilinear`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TransformTensorBilinear {
    out_w: usize,
    out_h: usize,
}

impl TransformTensorBilinear {
    /// Resamples `map` ([1, H, W, C]) through `matrix` (row-major 4×4).
    pub fn apply(&self, map: &[f32], h: usize, w: usize, c: usize, matrix: &[f32]) -> Vec<f32> {
        let (a, b, mut tx, cc, d, mut ty) = affine_rows(matrix);
        // Half-pixel correction of MediaPipe's kernel.
        tx += 0.5 * a + 0.5 * b - 0.5;
        ty += 0.5 * cc + 0.5 * d - 0.5;
        let mut out = vec![0.0f32; self.out_h * self.out_w * c];
        let (wm, hm) = ((w - 1) as f32, (h - 1) as f32);
        for oy in 0..self.out_h {
            for ox in 0..self.out_w {
                let (x, y) = (ox as f32, oy as f32);
                let sx = a * x + b * y + tx;
                let sy = cc * x + d * y + ty;
                if !(0.0..=wm).contains(&sx) || !(0.0..=hm).contains(&sy) {
                    continue;
                }
                let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = (sx - x0 as f32, sy - y0 as f32);
                let at = |yy: usize, xx: usize| &map[(yy * w + xx) * c..][..c];
                let (p00, p01, p10, p11) = (at(y0, x0), at(y0, x1), at(y1, x0), at(y1, x1));
                let dst = &mut out[(oy * self.out_w + ox) * c..][..c];
                for k in 0..c {
                    let top = p00[k] + (p01[k] - p00[k]) * fx;
                    let bottom = p10[k] + (p11[k] - p10[k]) * fx;
                    dst[k] = top + (bottom - top) * fy;
                }
            }
        }
        out
    }
}

impl Op for TransformTensorBilinear {
    fn name(&self) -> StaticName {
        "TransformTensorBilinear".into()
    }
    op_as_typed_op!();
}

impl EvalOp for TransformTensorBilinear {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let (map, matrix) = args_2!(inputs);
        let map = map.to_plain_array_view::<f32>()?;
        let matrix = matrix.to_plain_array_view::<f32>()?;
        ensure!(
            map.ndim() == 4 && map.shape()[0] == 1,
            "feature map must be [1, H, W, C]"
        );
        ensure!(matrix.len() == 16, "matrix must be [1, 4, 4]");
        let (h, w, c) = (map.shape()[1], map.shape()[2], map.shape()[3]);
        let data: Vec<f32> = map.iter().copied().collect();
        let m: Vec<f32> = matrix.iter().copied().collect();
        let out = self.apply(&data, h, w, c, &m);
        let out = Array4::from_shape_vec((1, self.out_h, self.out_w, c), out)?;
        Ok(tvec!(out.into_tvalue()))
    }
}

impl TypedOp for TransformTensorBilinear {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let c = inputs[0].shape[3].clone();
        Ok(tvec!(f32::fact([
            1.to_dim(),
            self.out_h.to_dim(),
            self.out_w.to_dim(),
            c
        ])))
    }
}

fn transform_tensor_bilinear(
    _ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let op = TransformTensorBilinear {
        out_w: node.get_attr::<i64>("output_width")?.max(1) as usize,
        out_h: node.get_attr::<i64>("output_height")?.max(1) as usize,
    };
    Ok((inference_wrap(op, 1, bilinear_rules), vec![]))
}

fn bilinear_rules<'p>(
    op: &dyn Op,
    s: &mut Solver,
    inputs: &'p [TensorProxy],
    outputs: &'p [TensorProxy],
) -> InferenceResult {
    check_input_arity(inputs, 2)?;
    check_output_arity(outputs, 1)?;
    let op = op
        .downcast_ref::<TransformTensorBilinear>()
        .ok_or_else(|| format_err!("unexpected op"))?;
    s.equals(&outputs[0].datum_type, f32::datum_type())?;
    s.equals(&outputs[0].rank, 4)?;
    s.equals(&outputs[0].shape[0], 1.to_dim())?;
    s.equals(&outputs[0].shape[1], op.out_h.to_dim())?;
    s.equals(&outputs[0].shape[2], op.out_w.to_dim())?;
    s.equals(&outputs[0].shape[3], &inputs[0].shape[3])?;
    Ok(())
}

/// Applies a matrix to 2-D landmarks (see [`TransformLandmarks`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TransformLandmarks;

impl Op for TransformLandmarks {
    fn name(&self) -> StaticName {
        "TransformLandmarks".into()
    }
    op_as_typed_op!();
}

impl EvalOp for TransformLandmarks {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let (lm, matrix) = args_2!(inputs);
        let lm = lm.to_plain_array_view::<f32>()?;
        let m: Vec<f32> = matrix
            .to_plain_array_view::<f32>()?
            .iter()
            .copied()
            .collect();
        ensure!(m.len() == 16, "matrix must be [1, 4, 4]");
        ensure!(
            lm.ndim() == 3 && lm.shape()[2] >= 2,
            "landmarks must be [1, N, D≥2]"
        );
        let (a, b, tx, c, d, ty) = affine_rows(&m);
        let mut out = lm.to_owned();
        for mut p in out.rows_mut() {
            let (x, y) = (p[0], p[1]);
            p[0] = a * x + b * y + tx;
            p[1] = c * x + d * y + ty;
        }
        let out: Array<f32, _> = out;
        Ok(tvec!(out.into_tvalue()))
    }
}

impl TypedOp for TransformLandmarks {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        Ok(tvec!(f32::fact(inputs[0].shape.clone())))
    }
}

fn transform_landmarks(
    _ctx: &ParsingContext,
    _node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    Ok((
        inference_wrap(TransformLandmarks, 1, landmarks_rules),
        vec![],
    ))
}

fn landmarks_rules<'p>(
    _op: &dyn Op,
    s: &mut Solver,
    inputs: &'p [TensorProxy],
    outputs: &'p [TensorProxy],
) -> InferenceResult {
    check_input_arity(inputs, 2)?;
    check_output_arity(outputs, 1)?;
    s.equals(&outputs[0].datum_type, f32::datum_type())?;
    s.equals(&outputs[0].shape, &inputs[0].shape)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrix_maps_the_crop_onto_the_rotated_box() {
        // Four landmarks on a square rotated by 30°, centred at (10, 20), side 4.
        let angle = 30f32.to_radians();
        let (s, c) = angle.sin_cos();
        let corners = [(-2.0f32, -2.0f32), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)];
        let pts: Vec<(f32, f32)> = corners
            .iter()
            .map(|&(x, y)| (10.0 + x * c - y * s, 20.0 + x * s + y * c))
            .collect();
        let op = Landmarks2TransformMatrix {
            subset: vec![0, 1, 2, 3],
            left: 0,
            right: 1,
            out_w: 8,
            out_h: 8,
            scale_x: 1.0,
            scale_y: 1.0,
            target_rotation: 0.0,
        };
        let m = op.compute(|i| pts[i]);
        let (a, b, tx, cc, d, ty) = affine_rows(&m);
        let map = |x: f32, y: f32| (a * x + b * y + tx, cc * x + d * y + ty);
        // Crop corners land on the square's corners, the crop centre on its centre.
        for (&(u, v), &p) in [(0.0, 0.0), (8.0, 0.0), (8.0, 8.0), (0.0, 8.0)]
            .iter()
            .zip(&pts)
        {
            let q = map(u, v);
            assert!(
                (q.0 - p.0).abs() < 1e-4 && (q.1 - p.1).abs() < 1e-4,
                "{q:?} vs {p:?}"
            );
        }
        let centre = map(4.0, 4.0);
        assert!((centre.0 - 10.0).abs() < 1e-4 && (centre.1 - 20.0).abs() < 1e-4);
    }

    #[test]
    fn bilinear_identity_and_border() {
        let op = TransformTensorBilinear { out_w: 3, out_h: 2 };
        let (h, w, c) = (2, 3, 1);
        let map: Vec<f32> = (0..6).map(|v| v as f32).collect();
        // Identity with the half-pixel correction undone.
        let mut m = [0.0f32; 16];
        m[0] = 1.0;
        m[5] = 1.0;
        m[10] = 1.0;
        m[15] = 1.0;
        assert_eq!(op.apply(&map, h, w, c, &m), map);
        // Shifted by half a pixel right: interpolates; the last column falls outside (zero).
        m[3] = 0.5;
        assert_eq!(
            op.apply(&map, h, w, c, &m),
            vec![0.5, 1.5, 0.0, 3.5, 4.5, 0.0]
        );
    }
}
