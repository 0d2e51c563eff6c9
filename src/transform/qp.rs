//! The per-frame problem of Eq. 6, a box-constrained least squares:
//! `min Σ cᵢ (vᵢ − aᵢ)² + α ‖B̄ (v − v_src) − o‖² + K Σ_{i∈H} max(0, vᵢ − max(aᵢ, srcᵢ))²
//! s.t. 0 ≤ v ≤ 1`, solved by clarabel (o = 0, every cᵢ = 1 and H empty in the paper; the
//! articulation lip term lets the key vertices carry the expression's offset o, makes the
//! shapes that do not articulate dearer to move, and holds some of them down: a held shape of H
//! pays K for every squared unit it rises above both its target and its source).
//!
//! Clarabel gets the lifted form (`../shared/reference/stack.md` §5): variables `[v; r; s]` with
//! `r = B̄ v − B̄ v_src` as equality rows and one slack `s ≥ vᵢ − max(aᵢ, srcᵢ)` per held shape
//! (the cost makes it `max(0, …)`), so the quadratic term is diagonal (2c for v, 2α for r, 2K
//! for s) and the solver's objective stays on the scale of the residuals — the dense form loses
//! up to 1e-2 in v to its relative tolerances.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::{NonnegativeConeT, ZeroConeT},
};

/// Eq. 6 for one subject: the key-vertex rows B̄ (3 per key vertex, one column per weight) and α,
/// with the solver's constant matrices built once (only q and b change from frame to frame).
#[derive(Clone, Debug)]
pub struct LipQp {
    /// B̄, row-major: `rows × weights`.
    rows: Vec<Vec<f64>>,
    weights: usize,
    alpha: f64,
    /// The cost cᵢ of moving each weight away from its target.
    costs: Vec<f64>,
    /// The held shapes H (weight indices), whose slack is priced K in P.
    held: Vec<usize>,
    /// The quadratic term P and constraint matrix A of the lifted form.
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
}

/// Clarabel did not reach a solution.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the lip-correction problem was not solved (clarabel: {0})")]
pub struct QpError(pub String);

impl LipQp {
    /// The problem for key-vertex rows `rows` (each `weights` long) and lip weight `alpha`,
    /// every weight moved at the same cost (the paper's Eq. 6).
    pub fn new(rows: Vec<Vec<f64>>, alpha: f64) -> Self {
        let n = rows.first().map_or(0, Vec::len);
        Self::with_costs(rows, alpha, vec![1.0; n])
    }

    /// [`LipQp::new`] with a cost per weight (`costs[i] > 0`) for moving it away from its
    /// target: a dear shape gives way to the others when the key vertices need a correction.
    pub fn with_costs(rows: Vec<Vec<f64>>, alpha: f64, costs: Vec<f64>) -> Self {
        Self::held(rows, alpha, costs, Vec::new(), 0.0)
    }

    /// [`LipQp::with_costs`] where each weight of `held` also pays `held_cost` per squared unit
    /// it rises above both its target and its source: the key vertices' correction may take a
    /// held shape down, not add one that neither the speech nor the expression holds.
    pub fn held(
        rows: Vec<Vec<f64>>,
        alpha: f64,
        costs: Vec<f64>,
        held: Vec<usize>,
        held_cost: f64,
    ) -> Self {
        let n = rows.first().map_or(0, Vec::len);
        let m = rows.len();
        let k = held.len();
        assert_eq!(costs.len(), n, "one cost per weight");
        assert!(held.iter().all(|&i| i < n), "held shapes are weights");
        // Objective ½ zᵀPz + qᵀz over z = [v; r; s]: P = diag(2c, 2α, …, 2α, 2K, …, 2K).
        let p = CscMatrix::new(
            n + m + k,
            n + m + k,
            (0..=n + m + k).collect(),
            (0..n + m + k).collect(),
            (0..n + m + k)
                .map(|i| match i {
                    i if i < n => 2.0 * costs[i],
                    i if i < n + m => 2.0 * alpha,
                    _ => 2.0 * held_cost,
                })
                .collect(),
        );
        // Rows: m equalities B̄v − r = B̄·source (zero cone), then v ≤ 1, −v ≤ 0, and per held
        // shape i: vᵢ − s ≤ max(aᵢ, srcᵢ) (nonnegative cone).
        let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
        for j in 0..n {
            for (i, row) in rows.iter().enumerate() {
                if row[j] != 0.0 {
                    rowval.push(i);
                    nzval.push(row[j]);
                }
            }
            rowval.push(m + j);
            nzval.push(1.0);
            rowval.push(m + n + j);
            nzval.push(-1.0);
            if let Some(h) = held.iter().position(|&i| i == j) {
                rowval.push(m + 2 * n + h);
                nzval.push(1.0);
            }
            colptr.push(rowval.len());
        }
        for i in 0..m {
            rowval.push(i);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        for h in 0..k {
            rowval.push(m + 2 * n + h);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m + 2 * n + k, n + m + k, colptr, rowval, nzval);
        LipQp {
            rows,
            weights: n,
            alpha,
            costs,
            held,
            p,
            a,
        }
    }

    /// Solves for the weights closest to `a` (the window's weighted mean of mapped weights) whose
    /// key vertices stay near those of `source` (the tracked weights), all in [0, 1].
    pub fn solve(&self, a: &[f64], source: &[f64]) -> Result<Vec<f64>, QpError> {
        self.solve_offset(a, source, &vec![0.0; self.rows.len()])
    }

    /// [`LipQp::solve`] with the key vertices held at those of `source` moved by `offset`
    /// (one value per row of B̄, cm): `min Σ cᵢ (vᵢ − aᵢ)² + α ‖B̄ v − (B̄ v_src + offset)‖²`.
    pub fn solve_offset(
        &self,
        a: &[f64],
        source: &[f64],
        offset: &[f64],
    ) -> Result<Vec<f64>, QpError> {
        let n = self.weights;
        let m = self.rows.len();
        assert_eq!(a.len(), n, "target length");
        assert_eq!(source.len(), n, "source length");
        assert_eq!(offset.len(), m, "offset length");
        if m == 0 || self.alpha == 0.0 {
            return Ok(a.iter().map(|x| x.clamp(0.0, 1.0)).collect());
        }
        let k = self.held.len();
        // q = [−2ca; 0; 0].
        let mut q: Vec<f64> = a
            .iter()
            .zip(&self.costs)
            .map(|(x, c)| -2.0 * c * x)
            .collect();
        q.resize(n + m + k, 0.0);
        let mut b: Vec<f64> = self
            .rows
            .iter()
            .zip(offset)
            .map(|(row, o)| row.iter().zip(source).map(|(x, s)| x * s).sum::<f64>() + o)
            .collect();
        b.extend(std::iter::repeat_n(1.0, n));
        b.extend(std::iter::repeat_n(0.0, n));
        b.extend(self.held.iter().map(|&i| a[i].max(source[i])));
        let cones = [ZeroConeT(m), NonnegativeConeT(2 * n + k)];
        let mut solver = DefaultSolver::new(&self.p, &q, &self.a, &b, &cones, settings())
            .map_err(|e| QpError(format!("{e:?}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x[..n]
                .iter()
                .map(|x| x.clamp(0.0, 1.0))
                .collect()),
            other => Err(QpError(format!("{other:?}"))),
        }
    }
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-10)
        .max_iter(100)
        .build()
        .expect("valid clarabel settings")
}
