//! A planar pose graph and its least-squares solution (Grisetti, Kümmerle, Stachniss &
//! Burgard, "A tutorial on graph-based SLAM", 2010): nodes are scan poses, each edge a
//! measured relative pose `Z_ij` between two of them with a 3x3 information matrix.
//! Gauss-Newton minimises `sum e_ij^T Ω_ij e_ij` with
//! `e_ij = t2v(Z_ij^-1 (X_i^-1 X_j))`; the first pose is held fixed.
//!
//! The normal equations are block-sparse (a 3x3 block per node and per edge), so they
//! are solved by conjugate gradients preconditioned with the inverse diagonal blocks,
//! matrix-free: a product costs O(edges), the graph of a 5,000-scan log solves in
//! milliseconds. Edges marked robust (loop closures) are weighted by the Cauchy kernel
//! `w = 1 / (1 + χ²/c²)` recomputed every iteration, so a wrong loop closure that
//! disagrees with the rest loses its pull. Everything runs in a fixed order on one
//! thread: the result does not depend on the number of threads.

use nalgebra::{Matrix3, Vector3};

use super::{compose, inverse};
use crate::geom::wrap_angle;
use crate::scan::Pose2;

/// A measured relative pose between nodes `from` and `to`.
#[derive(Debug, Clone)]
pub(crate) struct Edge {
    pub from: usize,
    pub to: usize,
    /// `X_from^-1 X_to` as measured.
    pub z: Pose2,
    /// Information (inverse covariance) of `z` in (x, y, θ).
    pub info: Matrix3<f64>,
    /// Weighted by the Cauchy kernel (loop closures).
    pub robust: bool,
}

/// Width of the Cauchy kernel, in units of χ (standard deviations).
const CAUCHY_C: f64 = 3.0;

/// The error of `edge` at poses `x` and its Jacobians with respect to `x_from`, `x_to`.
fn linearise(edge: &Edge, x: &[Pose2]) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (xi, xj, z) = (&x[edge.from], &x[edge.to], &edge.z);
    let (si, ci) = xi.theta_rad.sin_cos();
    let (sz, cz) = z.theta_rad.sin_cos();
    let (dx, dy) = (xj.x_m - xi.x_m, xj.y_m - xi.y_m);
    // R_i^T (t_j - t_i) and its derivative by θ_i.
    let (lx, ly) = (ci * dx + si * dy, -si * dx + ci * dy);
    let (dlx, dly) = (-si * dx + ci * dy, -ci * dx - si * dy);
    let (ex, ey) = (lx - z.x_m, ly - z.y_m);
    let e = Vector3::new(
        cz * ex + sz * ey,
        -sz * ex + cz * ey,
        wrap_angle(xj.theta_rad - xi.theta_rad - z.theta_rad),
    );
    // R_z^T R_i^T.
    let (a00, a01) = (cz * ci - sz * si, cz * si + sz * ci);
    let (a10, a11) = (-sz * ci - cz * si, -sz * si + cz * ci);
    let b = Matrix3::new(a00, a01, 0.0, a10, a11, 0.0, 0.0, 0.0, 1.0);
    let a = Matrix3::new(
        -a00,
        -a01,
        cz * dlx + sz * dly,
        -a10,
        -a11,
        -sz * dlx + cz * dly,
        0.0,
        0.0,
        -1.0,
    );
    (e, a, b)
}

/// The kernel weight of `edge` with error `e`.
fn weight(edge: &Edge, e: &Vector3<f64>) -> f64 {
    if edge.robust {
        let chi2 = (e.transpose() * edge.info * e)[0];
        1.0 / (1.0 + chi2 / (CAUCHY_C * CAUCHY_C))
    } else {
        1.0
    }
}

/// The block-sparse normal equations `H dx = -g` of one Gauss-Newton step.
struct Normal {
    diag: Vec<Matrix3<f64>>,
    /// `(i, j, H_ij)` with `i < j`; `H_ji = H_ij^T`.
    off: Vec<(usize, usize, Matrix3<f64>)>,
    g: Vec<Vector3<f64>>,
}

impl Normal {
    fn mul(&self, v: &[Vector3<f64>], out: &mut [Vector3<f64>]) {
        for (o, (d, x)) in out.iter_mut().zip(self.diag.iter().zip(v)) {
            *o = d * x;
        }
        for &(i, j, ref h) in &self.off {
            out[i] += h * v[j];
            out[j] += h.transpose() * v[i];
        }
    }
}

/// What an optimisation did.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Solved {
    pub iterations: usize,
    /// The objective before and after (see `total_cost`).
    pub cost_before: f64,
    pub cost_after: f64,
}

/// The objective: `χ²` of the plain edges plus the Cauchy cost `c² ln(1 + χ²/c²)` of
/// the robust ones.
fn total_cost(x: &[Pose2], edges: &[Edge]) -> f64 {
    edges
        .iter()
        .map(|e| {
            let (r, _, _) = linearise(e, x);
            let chi2 = (r.transpose() * e.info * r)[0];
            if e.robust {
                CAUCHY_C * CAUCHY_C * (1.0 + chi2 / (CAUCHY_C * CAUCHY_C)).ln()
            } else {
                chi2
            }
        })
        .sum()
}

/// Optimises the poses `x` in place (node 0 fixed) under `edges`, at most `iterations`
/// Gauss-Newton steps.
pub(crate) fn optimise(x: &mut [Pose2], edges: &[Edge], iterations: usize) -> Solved {
    let n = x.len();
    let mut solved = Solved {
        cost_before: total_cost(x, edges),
        ..Default::default()
    };
    if n < 2 || edges.is_empty() {
        solved.cost_after = solved.cost_before;
        return solved;
    }
    for it in 0..iterations {
        let mut sys = Normal {
            diag: vec![Matrix3::zeros(); n],
            off: Vec::with_capacity(edges.len()),
            g: vec![Vector3::zeros(); n],
        };
        for edge in edges {
            let (e, a, b) = linearise(edge, x);
            let om = edge.info * weight(edge, &e);
            let (i, j) = (edge.from, edge.to);
            sys.diag[i] += a.transpose() * om * a;
            sys.diag[j] += b.transpose() * om * b;
            sys.g[i] += a.transpose() * om * e;
            sys.g[j] += b.transpose() * om * e;
            let hij = a.transpose() * om * b;
            if i < j {
                sys.off.push((i, j, hij));
            } else if j < i {
                sys.off.push((j, i, hij.transpose()));
            }
        }
        // Hold node 0: its rows and columns become the identity.
        sys.diag[0] = Matrix3::identity();
        sys.g[0] = Vector3::zeros();
        sys.off.retain(|&(i, _, _)| i != 0);
        let dx = conjugate_gradients(&sys, 1e-10, 10 * n.max(50));
        let mut largest = 0.0f64;
        for (p, d) in x.iter_mut().zip(&dx).skip(1) {
            p.x_m += d[0];
            p.y_m += d[1];
            p.theta_rad = wrap_angle(p.theta_rad + d[2]);
            largest = largest.max(d[0].abs()).max(d[1].abs()).max(d[2].abs());
        }
        solved.iterations = it + 1;
        if largest < 1e-6 {
            break;
        }
    }
    solved.cost_after = total_cost(x, edges);
    solved
}

/// Solves `H dx = -g` by conjugate gradients with the inverse diagonal blocks as the
/// preconditioner, to a relative residual of `tol`.
fn conjugate_gradients(sys: &Normal, tol: f64, max_iter: usize) -> Vec<Vector3<f64>> {
    let n = sys.diag.len();
    let pre: Vec<Matrix3<f64>> = sys
        .diag
        .iter()
        .map(|d| d.try_inverse().unwrap_or_else(Matrix3::identity))
        .collect();
    let dot = |a: &[Vector3<f64>], b: &[Vector3<f64>]| -> f64 {
        a.iter().zip(b).map(|(u, v)| u.dot(v)).sum()
    };
    let mut x = vec![Vector3::zeros(); n];
    let mut r: Vec<Vector3<f64>> = sys.g.iter().map(|g| -g).collect();
    let mut z: Vec<Vector3<f64>> = pre.iter().zip(&r).map(|(m, v)| m * v).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let norm0 = dot(&r, &r).sqrt();
    if norm0 == 0.0 {
        return x;
    }
    let mut hp = vec![Vector3::zeros(); n];
    for _ in 0..max_iter {
        sys.mul(&p, &mut hp);
        let php = dot(&p, &hp);
        if php <= 0.0 || !php.is_finite() {
            break;
        }
        let alpha = rz / php;
        for k in 0..n {
            x[k] += alpha * p[k];
            r[k] -= alpha * hp[k];
        }
        if dot(&r, &r).sqrt() <= tol * norm0 {
            break;
        }
        for k in 0..n {
            z[k] = pre[k] * r[k];
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for k in 0..n {
            p[k] = z[k] + beta * p[k];
        }
    }
    x
}

/// The relative pose `X_i^-1 X_j`.
pub(crate) fn between(xi: &Pose2, xj: &Pose2) -> Pose2 {
    compose(&inverse(xi), xj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::tests::pose;

    /// A square loop driven with a biased heading: the loop closure pulls the end back
    /// onto the start and spreads the correction over the loop.
    #[test]
    fn a_loop_closure_removes_the_drift_of_a_square() {
        let mut truth = vec![pose(0.0, 0.0, 0.0)];
        for k in 1..40 {
            let turn = if k % 10 == 0 {
                std::f64::consts::FRAC_PI_2
            } else {
                0.0
            };
            truth.push(compose(&truth[k - 1], &pose(1.0, 0.0, turn)));
        }
        let info = Matrix3::from_diagonal(&Vector3::new(400.0, 400.0, 3000.0));
        let mut edges = Vec::new();
        let mut x = vec![truth[0]];
        for k in 1..truth.len() {
            let z = between(&truth[k - 1], &truth[k]);
            // Odometry with a 1 degree heading bias per step.
            let drifted = pose(z.x_m, z.y_m, z.theta_rad + 1f64.to_radians());
            x.push(compose(&x[k - 1], &drifted));
            edges.push(Edge {
                from: k - 1,
                to: k,
                z: drifted,
                info,
                robust: false,
            });
        }
        let err = |x: &[Pose2]| {
            x.iter()
                .zip(&truth)
                .map(|(a, b)| (a.x_m - b.x_m).hypot(a.y_m - b.y_m))
                .fold(0.0f64, f64::max)
        };
        let before = err(&x);
        // The last pose sees the first: a loop closure with the true relative pose, and
        // a wrong one far off that the robust kernel must ignore.
        edges.push(Edge {
            from: 0,
            to: 39,
            z: between(&truth[0], &truth[39]),
            info: info * 10.0,
            robust: true,
        });
        edges.push(Edge {
            from: 5,
            to: 30,
            z: pose(3.0, 4.0, 1.0),
            info,
            robust: true,
        });
        let s = optimise(&mut x, &edges, 20);
        let after = err(&x);
        assert!(before > 2.0, "{before}");
        assert!(after < 0.5, "{before} -> {after}");
        assert!(s.cost_after < s.cost_before);
    }

    #[test]
    fn consistent_edges_leave_the_poses_alone() {
        let x0 = vec![
            pose(0.0, 0.0, 0.0),
            pose(1.0, 0.5, 0.3),
            pose(2.0, 0.0, -0.2),
        ];
        let info = Matrix3::identity();
        let edges: Vec<Edge> = [(0, 1), (1, 2), (0, 2)]
            .into_iter()
            .map(|(i, j)| Edge {
                from: i,
                to: j,
                z: between(&x0[i], &x0[j]),
                info,
                robust: false,
            })
            .collect();
        let mut x = x0.clone();
        optimise(&mut x, &edges, 10);
        for (a, b) in x.iter().zip(&x0) {
            assert!((a.x_m - b.x_m).abs() < 1e-9 && (a.theta_rad - b.theta_rad).abs() < 1e-9);
        }
    }
}
