//! Obstacle-aware checkpoint ordering (beyond the paper; default mode; issue #13).
//!
//! The paper's Ant System (eqs. 12-15) and the 2-opt / Or-opt polish run on the lengths of the
//! shortest *safe* ways between checkpoints ([`super::geodesic`]) instead of straight lines.
//! Every leg the tour uses is then computed exactly (a pair beyond a checkpoint's candidate
//! list only had a lower bound) and the tour polished again, until it uses exact legs only.
//! The result also carries the tour's safe polyline: the checkpoints with the corners of the
//! string-pulled legs between them, which GA_5 takes as its baseline control points.
//!
//! A checkpoint in a hollow ringed by ground above the limit (at the map's resolution) first
//! attaches to the largest free region when that lies within the camera radius
//! ([`SafeMap::with_reach`]); one still cut off gets a guessed distance to the others
//! ([`Geodesic::join_cut_off`]) rather than costing the whole set its safe distances, up to
//! [`CUT_OFF_AT_MOST`] of the checkpoints (issue #16: on Kauai's land such checkpoints sent
//! the 1,000-point sortie split back to straight lines, and its estimates were far off).

use rand_pcg::Pcg64;

use super::aco::{self, AcoSettings};
use super::geodesic::{Geodesic, SafeMap};
use crate::terrain::{Rect, Terrain};

/// Checkpoint sets up to this size get the full matrix; larger ones candidate lists.
pub const FULL_MATRIX_UP_TO: usize = 60;
/// Candidates per checkpoint beyond [`FULL_MATRIX_UP_TO`].
pub const CANDIDATES: usize = 16;
/// Candidates per checkpoint from [`FULL_MATRIX_UP_TO`] + 1 to [`MID_UP_TO`] checkpoints. With 16,
/// the other pairs' lower bounds lure the ordering into a basin 4-4.4% above LKH's tour on the same
/// map (S16E166 at 100 checkpoints, BENCHMARKS.md "Why S16E166-100 seeds 1/2 miss 1.05x"); 32 exact
/// legs each cost about 1 s there and find tours at LKH's length. Above [`MID_UP_TO`] 32 was
/// measured mixed (two of six 300-point cases 1.8-3.9% longer), so those keep [`CANDIDATES`].
pub const MID_CANDIDATES: usize = 32;
/// Largest checkpoint count that gets [`MID_CANDIDATES`].
pub const MID_UP_TO: usize = 100;

/// Exact legs per checkpoint in the safe ordering's matrix for `n` checkpoints.
pub fn candidates_for(n: usize) -> usize {
    if n <= FULL_MATRIX_UP_TO {
        n.saturating_sub(1)
    } else if n <= MID_UP_TO {
        MID_CANDIDATES
    } else {
        CANDIDATES
    }
}
/// Cells of the safe-cell map at most (the step grows beyond).
pub const MAX_CELLS: usize = 1_000_000;
/// A cut-off checkpoint's pairs ([`Geodesic::join_cut_off`]): this many times the straight
/// distance (the sortie split's factor for a pair it does not know).
pub const CUT_OFF_FACTOR: f64 = 1.5;
/// The largest share of the checkpoints that may be cut off and guessed; beyond it the
/// ordering gives up (the straight-line order instead).
pub const CUT_OFF_AT_MOST: f64 = 0.05;
/// How many of `n` checkpoints may be cut off and guessed: [`CUT_OFF_AT_MOST`] of them, at
/// least one.
pub fn cut_off_allowed(n: usize) -> usize {
    ((CUT_OFF_AT_MOST * n as f64) as usize).max(1)
}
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
    /// Checkpoints cut off from the others on the map, whose legs are guesses
    /// ([`Geodesic::join_cut_off`]: straight, so not safe ways).
    pub cut_off: usize,
}

/// The safe-cell map the ordering works on: over `domain` at the terrain's cell size (coarser
/// beyond [`MAX_CELLS`]), for the ground limit `limit = AL - Sd`. The sortie split and the
/// several-homes assignment use the same map, so their distances are the ordering's.
pub fn ordering_map(terrain: &dyn Terrain, domain: Rect, limit: f64) -> SafeMap {
    SafeMap::new(terrain, domain, terrain.cell_size(), limit, MAX_CELLS)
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
    if checkpoints.len() < 3 {
        return None;
    }
    let map = ordering_map(terrain, domain, limit);
    safe_tour_on(&map, checkpoints, settings, rng, Some(terrain))
}

/// [`safe_tour`] on a safe-cell map the caller already holds (the sortie split also needs
/// the map for its distances from home, so it builds it once).
pub fn safe_tour_on(
    map: &SafeMap,
    checkpoints: &[[f64; 2]],
    settings: &AcoSettings,
    rng: &mut Pcg64,
    terrain: Option<&dyn Terrain>,
) -> Option<SafeTour> {
    safe_tour_with_distances(map, checkpoints, settings, rng, terrain).map(|(t, _)| t)
}

/// Half the width of the first window a cut-off checkpoint's way out is searched in, in
/// cells of the map (doubled twice when there is none).
pub const ESCAPE_WINDOW_CELLS: f64 = 48.0;

/// A way out for `p`, cut off on `map`: searched on a map at half the cell size (a cell then
/// touches fewer DEM posts, so a valley one cell wide at the map's resolution opens) over a
/// window around `p`, to the nearest point of `map`'s largest free region.
pub fn escape(map: &SafeMap, terrain: &dyn Terrain, p: [f64; 2]) -> Option<Vec<[f64; 2]>> {
    let d = map.domain();
    for scale in [1.0, 2.0, 4.0] {
        let h = ESCAPE_WINDOW_CELLS * scale * map.step();
        let window = Rect {
            x_min: (p[0] - h).max(d.x_min),
            y_min: (p[1] - h).max(d.y_min),
            x_max: (p[0] + h).min(d.x_max),
            y_max: (p[1] + h).min(d.y_max),
        };
        let fine = SafeMap::new(terrain, window, 0.5 * map.step(), map.limit(), MAX_CELLS);
        if let Some(e) = fine.escape_to(map, p) {
            return Some(e);
        }
    }
    None
}

/// [`safe_tour_on`] that also returns its safe distances ([`candidates_for`] exact legs per
/// checkpoint and every leg of the tour), which the sortie split reuses instead of computing
/// them again.
pub fn safe_tour_with_distances(
    map: &SafeMap,
    checkpoints: &[[f64; 2]],
    settings: &AcoSettings,
    rng: &mut Pcg64,
    terrain: Option<&dyn Terrain>,
) -> Option<(SafeTour, Geodesic)> {
    let n = checkpoints.len();
    if n < 3 {
        return None;
    }
    let k = candidates_for(n);
    let mut geo = Geodesic::new(map, checkpoints, k).ok()?;
    let mut order = aco::order_matrix(geo.matrix(), n, settings, rng);
    let mut refined = 0;
    let mut cut_off = 0;
    for _ in 0..ROUNDS {
        let r = geo.refine_tour(map, &order);
        refined += r;
        if r == 0 {
            break;
        }
        if settings.polish {
            aco::polish_matrix(geo.matrix(), n, &mut order);
        }
    }
    refined += geo.refine_tour(map, &order);
    let joined = |geo: &Geodesic, order: &[usize]| {
        (0..n).all(|i| geo.dist(order[i], order[(i + 1) % n]).is_finite())
    };
    if !joined(&geo, &order) {
        if let Some(t) = terrain {
            // A checkpoint cut off at the map's resolution: a way out on a finer map joins
            // it by real safe legs (issue #16: one checkpoint of Kauai's land in a canyon
            // between voids, whose guessed straight legs through the ridges made the split
            // underestimate its sortie by 43% and started the GA across high ground).
            let mut escaped = 0;
            for a in geo.cut_off() {
                if let Some(e) = escape(map, t, checkpoints[a]) {
                    escaped += usize::from(geo.join_by_escape(map, a, e, k));
                }
            }
            if escaped > 0 {
                for _ in 0..ROUNDS {
                    if settings.polish {
                        aco::polish_matrix(geo.matrix(), n, &mut order);
                    }
                    let r = geo.refine_tour(map, &order);
                    refined += r;
                    if r == 0 {
                        break;
                    }
                }
            }
        }
    }
    if !joined(&geo, &order) {
        // A few checkpoints cut off from the rest (issue #16: one of 1,000 on N22W160, in a
        // hollow the planner still passes within the camera radius): their pairs get a guess
        // ([`Geodesic::join_cut_off`]) and the others keep their safe distances; more than
        // [`CUT_OFF_AT_MOST`] of them (or a set split in two) still gives up.
        let cut = geo.join_cut_off(CUT_OFF_FACTOR);
        if cut.is_empty() || cut.len() > cut_off_allowed(n) {
            return None;
        }
        cut_off = cut.len();
        if settings.polish {
            aco::polish_matrix(geo.matrix(), n, &mut order);
        }
        refined += geo.refine_tour(map, &order);
        if !joined(&geo, &order) {
            return None;
        }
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
    let tour = SafeTour {
        length: geo.tour_length(&order),
        order,
        corners,
        layout,
        refined,
        cut_off,
    };
    Some((tour, geo))
}

/// Passes of [`use_slack`] at most.
pub const SLACK_PASSES: usize = 12;

/// Use the camera radius's slack on the closed safe polyline `corners` (with `layout` as in
/// [`SafeTour`]; beyond the paper, issue #13): a checkpoint only has to be passed within Rc, so
/// each checkpoint's point moves toward the chord between its neighbours, as far as the
/// nearest point of that chord or `within` metres from the checkpoint, whichever is nearer,
/// when both new pieces stay over safe cells ([`SafeMap::segment_safe`]; halved up to three
/// times when the full move is not safe); and a corner whose neighbours see each other is
/// dropped (string pulling again, the checkpoints having moved). Gauss-Seidel passes until
/// nothing moves by more than a thousandth of a map cell, at most [`SLACK_PASSES`].
/// Deterministic; never lengthens the polyline and keeps every piece safe.
pub fn use_slack(
    map: &SafeMap,
    corners: &[[f64; 2]],
    layout: &[Option<usize>],
    checkpoints: &[[f64; 2]],
    within: f64,
) -> (Vec<[f64; 2]>, Vec<Option<usize>>) {
    let mut pts = corners.to_vec();
    let mut lay = layout.to_vec();
    if within <= 0.0 || pts.len() < 4 {
        return (pts, lay);
    }
    let tiny = 1e-3 * map.step();
    let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    for _ in 0..SLACK_PASSES {
        let mut moved = false;
        let mut i = 0;
        while i < pts.len() && pts.len() >= 4 {
            let n = pts.len();
            let (a, b) = (pts[(i + n - 1) % n], pts[(i + 1) % n]);
            match lay[i] {
                None => {
                    if map.segment_safe(a, b) {
                        pts.remove(i);
                        lay.remove(i);
                        moved = true;
                        continue;
                    }
                }
                Some(c) => {
                    let centre = checkpoints[c];
                    // The point of the chord a-b nearest the checkpoint, then within reach.
                    let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
                    let l2 = ux * ux + uy * uy;
                    let t = if l2 > 0.0 {
                        (((centre[0] - a[0]) * ux + (centre[1] - a[1]) * uy) / l2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let proj = [a[0] + t * ux, a[1] + t * uy];
                    let off = d(proj, centre);
                    let mut goal = if off <= within {
                        proj
                    } else {
                        let s = within / off;
                        [
                            centre[0] + s * (proj[0] - centre[0]),
                            centre[1] + s * (proj[1] - centre[1]),
                        ]
                    };
                    let cur = pts[i];
                    let old = d(a, cur) + d(cur, b);
                    for _ in 0..4 {
                        let far_enough = d(goal, a) > tiny && d(goal, b) > tiny;
                        if far_enough
                            && d(goal, cur) > tiny
                            && d(a, goal) + d(goal, b) < old - tiny
                            && map.segment_safe(a, goal)
                            && map.segment_safe(goal, b)
                        {
                            pts[i] = goal;
                            moved = true;
                            break;
                        }
                        goal = [0.5 * (goal[0] + cur[0]), 0.5 * (goal[1] + cur[1])];
                    }
                }
            }
            i += 1;
        }
        if !moved {
            break;
        }
    }
    (pts, lay)
}

/// The geodesic matrix of `checkpoints` (for studies and tests): as [`safe_tour`] builds it.
pub fn matrix(
    terrain: &dyn Terrain,
    checkpoints: &[[f64; 2]],
    domain: Rect,
    limit: f64,
) -> Option<(SafeMap, Geodesic)> {
    let map = ordering_map(terrain, domain, limit);
    let n = checkpoints.len();
    let k = candidates_for(n);
    let geo = Geodesic::new(&map, checkpoints, k).ok()?;
    Some((map, geo))
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A wall at x in [20, 21) across the whole box but for a gap at y in [4, 7) (also the
    /// splice's test terrain).
    pub(in crate::plan) struct Wall;
    impl Terrain for Wall {
        fn bounds(&self) -> Rect {
            Rect {
                x_min: 0.0,
                y_min: 0.0,
                x_max: 40.0,
                y_max: 30.0,
            }
        }
        fn height(&self, x: f64, y: f64) -> Option<f64> {
            if !self.bounds().contains(x, y) {
                return None;
            }
            let wall = (20.0..21.0).contains(&x) && !(4.0..7.0).contains(&y);
            Some(if wall { 100.0 } else { 0.0 })
        }
        fn cell_size(&self) -> f64 {
            0.5
        }
        fn height_range(&self) -> (f64, f64) {
            (0.0, 100.0)
        }
    }

    #[test]
    fn slack_shortens_the_polyline_within_the_radius_and_keeps_it_safe() {
        let mut rng = Pcg64::seed_from_u64(11);
        let mut pts = Vec::new();
        for _ in 0..12 {
            pts.push([rng.random_range(2.0..17.0), rng.random_range(2.0..28.0)]);
            pts.push([rng.random_range(24.0..38.0), rng.random_range(2.0..28.0)]);
        }
        let t = safe_tour(
            &Wall,
            &pts,
            Wall.bounds(),
            50.0,
            &AcoSettings::default(),
            &mut rng,
        )
        .expect("a safe tour");
        let map = SafeMap::new(&Wall, Wall.bounds(), 0.5, 50.0, MAX_CELLS);
        let within = 1.5;
        let (s, lay) = use_slack(&map, &t.corners, &t.layout, &pts, within);
        assert_eq!(s.len(), lay.len());
        // Every checkpoint keeps exactly one point, in tour order, within reach of it.
        let order: Vec<usize> = lay.iter().flatten().copied().collect();
        assert_eq!(order, t.order);
        for (p, l) in s.iter().zip(&lay) {
            if let Some(c) = l {
                let d = ((p[0] - pts[*c][0]).powi(2) + (p[1] - pts[*c][1]).powi(2)).sqrt();
                assert!(d <= within + 1e-9, "checkpoint {c} moved {d}");
            }
        }
        let n = s.len();
        for i in 0..n {
            assert!(map.segment_safe(s[i], s[(i + 1) % n]), "piece {i} unsafe");
        }
        // Random points 1.5 m from a 24-point tour's corners: the slack must shorten it.
        let (before, after) = (
            crate::plan::geodesic::closed_length(&t.corners),
            crate::plan::geodesic::closed_length(&s),
        );
        assert!(after < before - 1.0, "{after} vs {before}");
        // No slack: unchanged.
        let (z, _) = use_slack(&map, &t.corners, &t.layout, &pts, 0.0);
        assert_eq!(z, t.corners);
    }

    #[test]
    fn tour_crosses_the_wall_through_the_gap_twice_at_most() {
        let mut rng = Pcg64::seed_from_u64(3);
        // Two groups far from the gap, on either side of the wall.
        let mut pts = Vec::new();
        for _ in 0..10 {
            pts.push([rng.random_range(2.0..17.0), rng.random_range(12.0..28.0)]);
            pts.push([rng.random_range(24.0..38.0), rng.random_range(12.0..28.0)]);
        }
        let t = safe_tour(
            &Wall,
            &pts,
            Wall.bounds(),
            50.0,
            &AcoSettings::default(),
            &mut rng,
        )
        .expect("a safe tour");
        let mut crossings = 0;
        let n = t.corners.len();
        for i in 0..n {
            let (p, q) = (t.corners[i], t.corners[(i + 1) % n]);
            if (p[0] - 20.5) * (q[0] - 20.5) < 0.0 {
                let s = (20.5 - p[0]) / (q[0] - p[0]);
                let y = p[1] + s * (q[1] - p[1]);
                assert!((4.0..7.0).contains(&y), "crosses the wall at y = {y}");
                crossings += 1;
            }
        }
        assert_eq!(crossings, 2, "the tour goes through the gap once each way");
        // Every piece of the polyline is over safe ground.
        let map = SafeMap::new(&Wall, Wall.bounds(), 0.5, 50.0, MAX_CELLS);
        for i in 0..n {
            assert!(map.segment_safe(t.corners[i], t.corners[(i + 1) % n]));
        }
        // The straight-line order would cross the wall more than twice or through it; the
        // safe one is no longer than the closed polyline says.
        assert!(
            (crate::plan::geodesic::closed_length(&t.corners) - t.length).abs() < 1e-6 * t.length
        );
        let mut seen = t.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..pts.len()).collect::<Vec<_>>());
    }

    /// The ordering keeps its safe distances when one checkpoint of 24 lies in a hollow ringed
    /// by high ground (its pairs guessed, [`Geodesic::join_cut_off`]), and gives up (`None`,
    /// the straight-line order instead) when more than [`CUT_OFF_AT_MOST`] of them are cut off.
    #[test]
    fn one_cut_off_checkpoint_keeps_the_safe_ordering() {
        use super::super::geodesic::tests::hollows;
        let t = hollows();
        let map = SafeMap::new(&t, t.bounds(), 0.5, 50.0, MAX_CELLS);
        let mut pts = vec![[6.0, 6.0]];
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        while pts.len() < 24 {
            let p = [rng.random::<f64>() * 24.0, rng.random::<f64>() * 24.0];
            let inside = |lo: f64, hi: f64| (lo..hi).contains(&p[0]) && (lo..hi).contains(&p[1]);
            if !inside(3.5, 9.5) && !inside(14.5, 20.5) {
                pts.push(p);
            }
        }
        let s = AcoSettings::default();
        let (tour, geo) = safe_tour_with_distances(&map, &pts, &s, &mut rng, None).expect("a tour");
        assert_eq!(tour.order.len(), 24);
        let n = pts.len();
        for i in 0..n {
            let (a, b) = (tour.order[i], tour.order[(i + 1) % n]);
            assert!(geo.dist(a, b).is_finite());
            if a != 0 && b != 0 {
                // A searched leg: every piece safe.
                for w in geo.leg(a, b).expect("a leg").windows(2) {
                    assert!(map.segment_safe(w[0], w[1]));
                }
            }
        }
        // Two of 24 cut off (more than 5%): no safe ordering.
        pts[1] = [17.0, 17.0];
        assert!(safe_tour_with_distances(&map, &pts, &s, &mut rng, None).is_none());
    }

    /// With the terrain given, a checkpoint in a pocket whose way out is open only at half the
    /// map's cell is joined by that way (no guess, `cut_off` 0), and every piece of the tour's
    /// polyline is over free cells of the finer map; without it, the guess as before.
    #[test]
    fn a_cut_off_checkpoint_is_joined_by_a_way_out_on_a_finer_map() {
        use super::super::geodesic::tests::pocket_with_a_gap;
        let t = pocket_with_a_gap();
        let map = SafeMap::new(&t, t.bounds(), 1.0, 50.0, MAX_CELLS);
        let fine = SafeMap::new(&t, t.bounds(), 0.5, 50.0, MAX_CELLS);
        let mut pts = vec![[7.0, 7.5]];
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        while pts.len() < 24 {
            let p = [rng.random::<f64>() * 16.0, rng.random::<f64>() * 16.0];
            if !((3.5..11.5).contains(&p[0]) && (3.5..11.5).contains(&p[1])) {
                pts.push(p);
            }
        }
        let s = AcoSettings::default();
        let (guessed, _) =
            safe_tour_with_distances(&map, &pts, &s, &mut rng, None).expect("a tour");
        assert_eq!(guessed.cut_off, 1);
        let (tour, geo) =
            safe_tour_with_distances(&map, &pts, &s, &mut rng, Some(&t)).expect("a tour");
        assert_eq!(tour.cut_off, 0);
        assert!(geo.escape_length(0) > 0.0);
        let n = tour.corners.len();
        for i in 0..n {
            let (a, b) = (tour.corners[i], tour.corners[(i + 1) % n]);
            assert!(fine.segment_safe(a, b), "{a:?} -> {b:?}");
        }
        assert!(
            (crate::plan::geodesic::closed_length(&tour.corners) - tour.length).abs()
                < 1e-6 * tour.length
        );
    }
}
