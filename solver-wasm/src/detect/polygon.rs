//! Polygon approximation of closed contours and quadrilateral checks.

use nalgebra::Vector2;

/// Signed area (shoelace), positive for clockwise-on-screen order (y down).
pub fn signed_area(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    let mut a = 0.0;
    for i in 0..n {
        let (u, v) = (p[i], p[(i + 1) % n]);
        a += u.x * v.y - v.x * u.y;
    }
    0.5 * a
}

/// Length of the closed polyline.
pub fn perimeter(p: &[Vector2<f64>]) -> f64 {
    let n = p.len();
    (0..n).map(|i| (p[(i + 1) % n] - p[i]).norm()).sum()
}

fn seg_dist(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let d = b - a;
    let l2 = d.norm_squared();
    if l2 < 1e-18 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&d) / l2).clamp(0.0, 1.0);
    (p - (a + d * t)).norm()
}

/// Douglas–Peucker on the open run `pts[i0..=i1]` (indices wrap modulo `n`),
/// pushing kept interior indices in order.
fn dp(pts: &[Vector2<f64>], i0: usize, i1: usize, eps: f64, keep: &mut Vec<usize>) {
    let n = pts.len();
    let span = (i1 + n - i0) % n;
    if span < 2 {
        return;
    }
    let (a, b) = (pts[i0], pts[i1]);
    let mut best = (0.0, 0usize);
    for s in 1..span {
        let i = (i0 + s) % n;
        let d = seg_dist(&pts[i], &a, &b);
        if d > best.0 {
            best = (d, i);
        }
    }
    if best.0 > eps {
        dp(pts, i0, best.1, eps, keep);
        keep.push(best.1);
        dp(pts, best.1, i1, eps, keep);
    }
}

/// Douglas–Peucker simplification of a closed contour with tolerance `eps` px.
/// Returns indices into `pts`, in contour order. Starts from two mutually far
/// points so that the result does not depend on where tracing began.
pub fn approx_closed(pts: &[Vector2<f64>], eps: f64) -> Vec<usize> {
    let n = pts.len();
    if n < 3 {
        return (0..n).collect();
    }
    let far = |from: usize| -> usize {
        let mut best = (0.0, from);
        for (i, p) in pts.iter().enumerate() {
            let d = (p - pts[from]).norm_squared();
            if d > best.0 {
                best = (d, i);
            }
        }
        best.1
    };
    let a = far(0);
    let b = far(a);
    if a == b {
        return vec![a];
    }
    let mut keep = vec![a];
    dp(pts, a, b, eps, &mut keep);
    keep.push(b);
    dp(pts, b, a, eps, &mut keep);
    keep
}

/// Drops, nearest first, the vertices `idx` (indices into `pts`, in order)
/// within `tol` px of the line through their neighbours, down to four.
/// Douglas–Peucker keeps a point in the middle of an edge when its first
/// chord runs nearly parallel to that edge (the farthest point from it is
/// then anywhere along the edge), and no larger tolerance drops that point
/// before it drops a true corner.
pub fn drop_edge_vertices(pts: &[Vector2<f64>], idx: &mut Vec<usize>, tol: f64) {
    while idx.len() > 4 {
        let n = idx.len();
        let off_line = |i: usize| {
            let (a, p, b) = (
                pts[idx[(i + n - 1) % n]],
                pts[idx[i]],
                pts[idx[(i + 1) % n]],
            );
            let d = b - a;
            let len = d.norm();
            if len < 1e-9 {
                (p - a).norm()
            } else {
                d.perp(&(p - a)).abs() / len
            }
        };
        let Some((i, dist)) = (0..n)
            .map(|i| (i, off_line(i)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return;
        };
        if dist > tol {
            return;
        }
        idx.remove(i);
    }
}

/// Whether four points form a strictly convex quadrilateral in the given order.
pub fn is_convex_quad(q: &[Vector2<f64>; 4]) -> bool {
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b, c) = (q[i], q[(i + 1) % 4], q[(i + 2) % 4]);
        let cr = (b - a).perp(&(c - b));
        if cr.abs() < 1e-9 {
            return false;
        }
        if sign == 0.0 {
            sign = cr.signum();
        } else if cr.signum() != sign {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_contour(n: usize) -> Vec<Vector2<f64>> {
        let mut v = Vec::new();
        for i in 0..n {
            v.push(Vector2::new(i as f64, 0.0));
        }
        for i in 0..n {
            v.push(Vector2::new(n as f64, i as f64));
        }
        for i in 0..n {
            v.push(Vector2::new((n - i) as f64, n as f64));
        }
        for i in 0..n {
            v.push(Vector2::new(0.0, (n - i) as f64));
        }
        v
    }

    #[test]
    fn square_simplifies_to_four_corners() {
        let c = square_contour(20);
        let p = perimeter(&c);
        assert!((p - 80.0).abs() < 1e-9);
        let idx = approx_closed(&c, 0.02 * p);
        assert_eq!(idx.len(), 4, "{idx:?}");
        let mut corners: Vec<_> = idx
            .iter()
            .map(|&i| (c[i].x as i32, c[i].y as i32))
            .collect();
        corners.sort();
        assert_eq!(corners, vec![(0, 0), (0, 20), (20, 0), (20, 20)]);
        assert!((signed_area(&c) - 400.0).abs() < 1e-9);
    }

    #[test]
    fn convexity() {
        let sq = [
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(0.0, 1.0),
        ];
        assert!(is_convex_quad(&sq));
        let bow = [sq[0], sq[2], sq[1], sq[3]];
        assert!(!is_convex_quad(&bow));
        let dart = [sq[0], Vector2::new(0.5, 0.8), sq[2], sq[3]];
        assert!(!is_convex_quad(&dart));
    }
}
