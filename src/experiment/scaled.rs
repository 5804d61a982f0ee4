//! A terrain seen through a horizontal change of unit (heights unchanged), used by `rural-4`
//! to express the San Francisco South DEM's metre grid in the experiment's units.

use crate::terrain::{Rect, Terrain};

/// `inner` with horizontal coordinates divided by `metres_per_unit` and shifted so the
/// south-west corner is the origin; heights are passed through unchanged.
pub struct ScaledTerrain<T: Terrain> {
    inner: T,
    scale: f64,
    origin: [f64; 2],
    units: &'static str,
}

impl<T: Terrain> ScaledTerrain<T> {
    /// Wrap `inner`: one new horizontal unit is `scale` inner units.
    pub fn new(inner: T, scale: f64, units: &'static str) -> Self {
        let b = inner.bounds();
        ScaledTerrain {
            inner,
            scale,
            origin: [b.x_min, b.y_min],
            units,
        }
    }

    /// The wrapped terrain.
    pub fn inner(&self) -> &T {
        &self.inner
    }

    fn to_inner(&self, x: f64, y: f64) -> (f64, f64) {
        (
            self.origin[0] + x * self.scale,
            self.origin[1] + y * self.scale,
        )
    }
}

impl<T: Terrain> Terrain for ScaledTerrain<T> {
    fn bounds(&self) -> Rect {
        let b = self.inner.bounds();
        Rect {
            x_min: 0.0,
            y_min: 0.0,
            x_max: (b.x_max - b.x_min) / self.scale,
            y_max: (b.y_max - b.y_min) / self.scale,
        }
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let (a, b) = self.to_inner(x, y);
        self.inner.height(a, b)
    }
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let (ax, ay) = self.to_inner(a[0], a[1]);
        let (bx, by) = self.to_inner(b[0], b[1]);
        self.inner.max_height_on_segment([ax, ay], [bx, by])
    }
    fn cell_size(&self) -> f64 {
        self.inner.cell_size() / self.scale
    }
    fn height_range(&self) -> (f64, f64) {
        self.inner.height_range()
    }
    fn grid_points(&self, max_points: usize) -> Vec<[f64; 3]> {
        self.inner
            .grid_points(max_points)
            .into_iter()
            .map(|p| {
                [
                    (p[0] - self.origin[0]) / self.scale,
                    (p[1] - self.origin[1]) / self.scale,
                    p[2],
                ]
            })
            .collect()
    }
    fn continuous(&self) -> bool {
        self.inner.continuous()
    }
    fn post_origin(&self) -> Option<[f64; 2]> {
        let p = self.inner.post_origin()?;
        Some([
            (p[0] - self.origin[0]) / self.scale,
            (p[1] - self.origin[1]) / self.scale,
        ])
    }
    fn units(&self) -> &'static str {
        self.units
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::bezier::BezierTerrain;

    #[test]
    fn scaling_maps_coordinates_and_keeps_heights() {
        let t = BezierTerrain::preset("rural-1").unwrap();
        let s = ScaledTerrain::new(t.clone(), 0.5, "units");
        let b = s.bounds();
        approx::assert_abs_diff_eq!(b.x_max, 40.0);
        approx::assert_abs_diff_eq!(s.height(10.0, 30.0).unwrap(), t.height(5.0, 15.0).unwrap());
        approx::assert_abs_diff_eq!(
            s.max_height_on_segment([2.0, 2.0], [30.0, 8.0]).unwrap(),
            t.max_height_on_segment([1.0, 1.0], [15.0, 4.0]).unwrap()
        );
        approx::assert_abs_diff_eq!(s.cell_size(), 2.0 * t.cell_size());
        assert!(s.height(40.5, 1.0).is_none());
        let g = s.grid_points(100);
        assert!(g.iter().all(|p| b.contains(p[0], p[1])));
    }
}
