//! Gaussian hills on a flat plain: a small analytic terrain with an exact height everywhere and
//! a conservative segment maximum, for tests (the mission builder's unit tests and
//! `tests/mission_check.rs` share it) and for experiments that need a smooth known ground.

use super::{Rect, Terrain};

/// Gaussian hills on a flat `base` over the square `[-half, half]^2` (local metres). Its
/// [`Terrain::max_height_on_segment`] is conservative: samples every 2 m plus a Lipschitz bound
/// for the gaps between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Hills {
    /// Height of the plain.
    pub base: f64,
    /// The hills: centre x, centre y, amplitude, sigma.
    pub hills: Vec<(f64, f64, f64, f64)>,
    /// Half the side of the square.
    pub half: f64,
}

impl Hills {
    /// A bound on the slope of the surface (the sum of every hill's steepest slope).
    pub fn lipschitz(&self) -> f64 {
        self.hills
            .iter()
            .map(|&(_, _, a, s)| a.abs() / s * (-0.5f64).exp())
            .sum()
    }
}

impl Terrain for Hills {
    fn bounds(&self) -> Rect {
        Rect {
            x_min: -self.half,
            y_min: -self.half,
            x_max: self.half,
            y_max: self.half,
        }
    }
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        if !self.bounds().contains(x, y) {
            return None;
        }
        Some(
            self.base
                + self
                    .hills
                    .iter()
                    .map(|&(cx, cy, a, s)| {
                        a * (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * s * s)).exp()
                    })
                    .sum::<f64>(),
        )
    }
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let len = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let step = 2.0;
        let n = ((len / step).ceil() as usize).max(1);
        let mut best = f64::NEG_INFINITY;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            best = best.max(self.height(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))?);
        }
        Some(best + self.lipschitz() * 0.5 * len / n as f64)
    }
    fn cell_size(&self) -> f64 {
        10.0
    }
    fn height_range(&self) -> (f64, f64) {
        (
            self.base,
            self.base + self.hills.iter().map(|h| h.2.max(0.0)).sum::<f64>(),
        )
    }
}
