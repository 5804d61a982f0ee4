//! Voronoi vertices of a point set (paper section 3.3.3, eqs. 29-33), via the Delaunay
//! triangulation of the `spade` crate: the Voronoi vertices are the circumcentres of the inner
//! Delaunay triangles (each is equidistant from three sites and closer to no other).

use spade::{DelaunayTriangulation, Point2, Triangulation};

/// Voronoi vertices of `sites` (duplicates and non-finite sites ignored). Fewer than three
/// non-collinear sites have no Voronoi vertex.
pub fn voronoi_vertices(sites: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut t: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    for s in sites {
        if s[0].is_finite() && s[1].is_finite() {
            // An insertion error only happens for coordinates spade cannot represent; skip those.
            let _ = t.insert(Point2::new(s[0], s[1]));
        }
    }
    t.inner_faces()
        .map(|f| {
            let c = f.circumcenter();
            [c.x, c.y]
        })
        .filter(|c| c[0].is_finite() && c[1].is_finite())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_has_its_circumcentre() {
        let v = voronoi_vertices(&[[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]);
        assert_eq!(v.len(), 1);
        assert!((v[0][0] - 2.0).abs() < 1e-12 && (v[0][1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn hexagon_with_centre() {
        // Regular hexagon of radius 1 around the origin plus the origin: 6 Delaunay triangles,
        // each (origin, p_k, p_k+1) equilateral, so the vertices are at distance 1/sqrt(3) from
        // the origin in the directions 30 + 60k degrees.
        let mut s = vec![[0.0, 0.0]];
        for k in 0..6 {
            let a = (k as f64 * 60.0).to_radians();
            s.push([a.cos(), a.sin()]);
        }
        let mut v = voronoi_vertices(&s);
        assert_eq!(v.len(), 6);
        v.sort_by(|a, b| a[1].atan2(a[0]).total_cmp(&b[1].atan2(b[0])));
        let r = 1.0 / 3f64.sqrt();
        let mut expect: Vec<[f64; 2]> = (0..6)
            .map(|k| {
                let a = (30.0 + 60.0 * k as f64).to_radians();
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        expect.sort_by(|a, b| a[1].atan2(a[0]).total_cmp(&b[1].atan2(b[0])));
        for (a, b) in v.iter().zip(&expect) {
            assert!(
                (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
                "{a:?} {b:?}"
            );
        }
    }
}
