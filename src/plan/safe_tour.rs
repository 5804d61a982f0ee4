//! Obstacle-aware checkpoint ordering (beyond the paper; default mode; issue #13).
//!
//! The paper's Ant System (eqs. 12-15) and the 2-opt / Or-opt polish run on the lengths of the
//! shortest *safe* ways between checkpoints ([`super::geodesic`]) instead of straight lines.
//! Every leg the tour uses is then computed exactly (a pair beyond a checkpoint's candidate
//! list only had a lower bound) and the tour polished again, until it uses exact legs only.
//! The result also carries the tour's safe polyline: the checkpoints with the corners of the
//! string-pulled legs between them, which GA_5 takes as its baseline control points.

use rand_pcg::Pcg64;

use super::aco::{self, AcoSettings};
use super::geodesic::{Geodesic, SafeMap};
use crate::terrain::{Rect, Terrain};

/// Checkpoint sets up to this size get the full matrix; larger ones candidate lists.
pub const FULL_MATRIX_UP_TO: usize = 60;
/// Candidates per checkpoint beyond [`FULL_MATRIX_UP_TO`].
pub const CANDIDATES: usize = 16;
/// Cells of the safe-cell map at most (the step grows beyond).
pub const MAX_CELLS: usize = 1_000_000;
/// Refine-and-polish rounds at most.
const ROUNDS: usize = 8;

/// An obstacle-aware tour.
#[derive(Debug, Clone)]
pub struct SafeTour {
    /// The checkpoints in tour order (a permutation starting at 0).
    pub order: Vec<usize>,
    /// The closed safe polyline: each checkpoint of `order` followed by its leg's corners.
    pub corners: Vec<[f64; 2]>,
    /// For each point of `corners`, the checkpoint it is (`None` for a corner).
    pub layout: Vec<Option<usize>>,
    /// Length of the closed safe polyline.
    pub length: f64,
    /// Legs computed exactly after the first ordering (candidate misses).
    pub refined: usize,
}

/// Order `checkpoints` by shortest safe distance at ground limit `limit = AL - Sd` over
/// `domain`; `None` when some checkpoint has no free cell nearby or some tour leg has no safe
/// way at all (the caller falls back to the straight-line order).
pub fn safe_tour(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    domain: Rect,
    limit: f64,
    settings: &AcoSettings,
    rng: &mut Pcg64,
) -> Option<SafeTour> {
    let n = checkpoints.len();
    if n < 3 {
        return None;
    }
    let map = SafeMap::new(terrain, domain, terrain.cell_size(), limit, MAX_CELLS);
    let k = if n <= FULL_MATRIX_UP_TO {
        n - 1
    } else {
        CANDIDATES
    };
    let mut geo = Geodesic::new(&map, checkpoints, k).ok()?;
    let mut order = aco::order_matrix(geo.matrix(), n, settings, rng);
    let mut refined = 0;
    for _ in 0..ROUNDS {
        let r = geo.refine_tour(&map, &order);
        refined += r;
        if r == 0 {
            break;
        }
        if settings.polish {
            aco::polish_matrix(geo.matrix(), n, &mut order);
        }
    }
    refined += geo.refine_tour(&map, &order);
    if !(0..n).all(|i| geo.dist(order[i], order[(i + 1) % n]).is_finite()) {
        return None;
    }
    let mut corners = Vec::new();
    let mut layout = Vec::new();
    for i in 0..n {
        let (a, b) = (order[i], order[(i + 1) % n]);
        corners.push(checkpoints[a]);
        layout.push(Some(a));
        let leg = geo.leg(a, b)?;
        let same = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).abs() + (p[1] - q[1]).abs() < 1e-9;
        let first = usize::from(same(leg[0], checkpoints[a]));
        let last = leg.len() - usize::from(same(*leg.last()?, checkpoints[b]));
        for p in &leg[first.min(last)..last] {
            corners.push(*p);
            layout.push(None);
        }
    }
    Some(SafeTour {
        length: geo.tour_length(&order),
        order,
        corners,
        layout,
        refined,
    })
}

/// The straight-line length of the closed polyline `pts`.
pub fn closed_length(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len();
    (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        })
        .sum()
}

/// The geodesic matrix of `checkpoints` (for studies and tests): as [`safe_tour`] builds it.
pub fn matrix(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    domain: Rect,
    limit: f64,
) -> Option<(SafeMap, Geodesic)> {
    let map = SafeMap::new(terrain, domain, terrain.cell_size(), limit, MAX_CELLS);
    let n = checkpoints.len();
    let k = if n <= FULL_MATRIX_UP_TO {
        n.saturating_sub(1)
    } else {
        CANDIDATES
    };
    let geo = Geodesic::new(&map, checkpoints, k).ok()?;
    Some((map, geo))
}
