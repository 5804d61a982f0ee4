//! A regular grid of height posts in its file's own sample type, with bilinear sampling and a
//! conservative maximum along a chord, both in fractional (column, row) index coordinates.
//!
//! Row 0 is the northern row; column 0 the western column. Index `(x, y)` = `(col, row)`.

/// Fractional index distance below which a query snaps onto a post (so that a query at a post
/// returns exactly its value, even next to a void). 1e-5 of a cell is ~1 mm on SRTM3.
pub const SNAP: f64 = 1e-5;

/// The posts, kept in the file's sample type (memory = raw grid size).
#[derive(Debug, Clone)]
pub enum Samples {
    /// Signed 16-bit posts (SRTM, int16 GeoTIFF); `void` is the no-data value.
    I16 {
        /// The posts, row-major from the north-west.
        data: Vec<i16>,
        /// No-data value, if any.
        void: Option<i16>,
    },
    /// Unsigned 16-bit posts (uint16 GeoTIFF).
    U16 {
        /// The posts, row-major from the north-west.
        data: Vec<u16>,
        /// No-data value, if any.
        void: Option<u16>,
    },
    /// 32-bit float posts; voids are stored as NaN.
    F32 {
        /// The posts, row-major from the north-west.
        data: Vec<f32>,
    },
}

/// A grid of posts with its shape.
#[derive(Debug, Clone)]
pub struct Grid {
    /// Number of rows (north to south).
    pub rows: usize,
    /// Number of columns (west to east).
    pub cols: usize,
    /// The posts.
    pub samples: Samples,
}

/// Statistics over a grid's valid posts (native units).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GridStats {
    /// Lowest valid post.
    pub min: f64,
    /// Highest valid post.
    pub max: f64,
    /// Number of void posts.
    pub voids: usize,
}

impl Grid {
    /// The post at `(row, col)`, `None` when void or out of range.
    #[inline]
    pub fn post(&self, row: usize, col: usize) -> Option<f64> {
        if row >= self.rows || col >= self.cols {
            return None;
        }
        let i = row * self.cols + col;
        match &self.samples {
            Samples::I16 { data, void } => {
                let v = data[i];
                if Some(v) == *void {
                    None
                } else {
                    Some(f64::from(v))
                }
            }
            Samples::U16 { data, void } => {
                let v = data[i];
                if Some(v) == *void {
                    None
                } else {
                    Some(f64::from(v))
                }
            }
            Samples::F32 { data } => {
                let v = data[i];
                if v.is_nan() {
                    None
                } else {
                    Some(f64::from(v))
                }
            }
        }
    }

    /// Bytes held by the posts.
    pub fn bytes(&self) -> usize {
        match &self.samples {
            Samples::I16 { data, .. } => data.len() * 2,
            Samples::U16 { data, .. } => data.len() * 2,
            Samples::F32 { data } => data.len() * 4,
        }
    }

    /// Min/max/void count over all posts.
    pub fn stats(&self) -> GridStats {
        let mut min = f64::INFINITY;
        let mut max = f64::NEG_INFINITY;
        let mut voids = 0usize;
        let mut add = |v: Option<f64>| match v {
            Some(v) => {
                min = min.min(v);
                max = max.max(v);
            }
            None => voids += 1,
        };
        match &self.samples {
            Samples::I16 { data, void } => {
                for &v in data {
                    add((Some(v) != *void).then_some(f64::from(v)));
                }
            }
            Samples::U16 { data, void } => {
                for &v in data {
                    add((Some(v) != *void).then_some(f64::from(v)));
                }
            }
            Samples::F32 { data } => {
                for &v in data {
                    add((!v.is_nan()).then_some(f64::from(v)));
                }
            }
        }
        GridStats { min, max, voids }
    }

    /// Number of valid posts outside `lo ..= hi` (native units).
    pub fn count_outside(&self, lo: f64, hi: f64) -> usize {
        let out = |v: f64| !(lo..=hi).contains(&v);
        match &self.samples {
            Samples::I16 { data, void } => data
                .iter()
                .filter(|&&v| Some(v) != *void && out(f64::from(v)))
                .count(),
            Samples::U16 { data, void } => data
                .iter()
                .filter(|&&v| Some(v) != *void && out(f64::from(v)))
                .count(),
            Samples::F32 { data } => data
                .iter()
                .filter(|v| !v.is_nan() && out(f64::from(**v)))
                .count(),
        }
    }

    /// Lowest and highest of the (up to four) posts of the cell holding fractional index
    /// `(x, y)`; `None` outside the hull or when one of them is void.
    pub fn cell_range(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        if !self.in_hull(x, y) {
            return None;
        }
        let c = (x.max(0.0).floor() as usize).min(self.cols - 2);
        let r = (y.max(0.0).floor() as usize).min(self.rows - 2);
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (rr, cc) in [(r, c), (r + 1, c), (r, c + 1), (r + 1, c + 1)] {
            let v = self.post(rr, cc)?;
            lo = lo.min(v);
            hi = hi.max(v);
        }
        Some((lo, hi))
    }

    /// True when the fractional index lies on the post hull `[0, cols-1] x [0, rows-1]`.
    #[inline]
    pub fn in_hull(&self, x: f64, y: f64) -> bool {
        x >= -SNAP
            && y >= -SNAP
            && x <= (self.cols - 1) as f64 + SNAP
            && y <= (self.rows - 1) as f64 + SNAP
    }

    /// Bilinear value at fractional index `(x, y)` (native units); `None` outside the post hull
    /// or when a post with non-zero weight is void. Within [`SNAP`] of a post line the query snaps
    /// onto it, so a query at a post returns that post's exact value.
    #[inline]
    pub fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        if !self.in_hull(x, y) {
            return None;
        }
        let (c, tx) = split(x, self.cols);
        let (r, ty) = split(y, self.rows);
        let i = r * self.cols + c;
        match &self.samples {
            Samples::I16 { data, void } => {
                let void = *void;
                interp(data, i, self.cols, tx, ty, |v: i16| {
                    (Some(v) != void).then_some(f64::from(v))
                })
            }
            Samples::U16 { data, void } => {
                let void = *void;
                interp(data, i, self.cols, tx, ty, |v: u16| {
                    (Some(v) != void).then_some(f64::from(v))
                })
            }
            Samples::F32 { data } => interp(data, i, self.cols, tx, ty, |v: f32| {
                (!v.is_nan()).then_some(f64::from(v))
            }),
        }
    }

    /// Conservative maximum of the bilinear surface along the chord `a -> b` (fractional
    /// `[x, y]` indices), widened by `margin` index units on every side: the maximum over every
    /// post of every cell that the widened chord touches. `None` when an end is outside the post
    /// hull or any of those posts is void.
    ///
    /// Method: for each column strip `[c, c+1]` the widened chord's row range is computed exactly
    /// and all posts of columns `c, c+1` in the rows covering it are visited (a supercover).
    pub fn max_on_chord(&self, a: [f64; 2], b: [f64; 2], margin: f64) -> Option<f64> {
        if !self.in_hull(a[0], a[1]) || !self.in_hull(b[0], b[1]) {
            return None;
        }
        let last_c = (self.cols - 1) as f64;
        let last_r = (self.rows - 1) as f64;
        let (minx, maxx) = (a[0].min(b[0]), a[0].max(b[0]));
        let xlo = (minx - margin).max(0.0);
        let xhi = (maxx + margin).min(last_c);
        let y_at = |x: f64| -> f64 {
            if (b[0] - a[0]).abs() < 1e-12 {
                a[1]
            } else {
                a[1] + (x - a[0]) * (b[1] - a[1]) / (b[0] - a[0])
            }
        };
        let vertical = (b[0] - a[0]).abs() < 1e-12;
        let c_first = (xlo.floor() as usize).min(self.cols - 2);
        let c_last = (xhi.floor() as usize).min(self.cols - 2);
        let mut best = f64::NEG_INFINITY;
        for c in c_first..=c_last {
            let sx0 = xlo.max(c as f64);
            let sx1 = xhi.min(c as f64 + 1.0);
            let (ylo, yhi) = if vertical {
                (a[1].min(b[1]), a[1].max(b[1]))
            } else {
                let q0 = (sx0 - margin).clamp(minx, maxx);
                let q1 = (sx1 + margin).clamp(minx, maxx);
                let (y0, y1) = (y_at(q0), y_at(q1));
                (y0.min(y1), y0.max(y1))
            };
            let r0 = ((ylo - margin).max(0.0).floor() as usize).min(self.rows - 1);
            let r1 = ((yhi + margin).min(last_r).ceil() as usize).min(self.rows - 1);
            // Columns of this strip actually touched (both posts of the strip unless the
            // widened chord only touches its western post line).
            let c1 = if sx1 > c as f64 { c + 1 } else { c };
            for r in r0..=r1 {
                for cc in c..=c1 {
                    best = best.max(self.post(r, cc)?);
                }
            }
        }
        Some(best)
    }
}

/// Bilinear interpolation of the cell whose north-west post is `data[i]`; posts with zero
/// weight are not read (so a void there does not matter, and the last row/column works).
#[inline(always)]
fn interp<T: Copy>(
    data: &[T],
    i: usize,
    cols: usize,
    tx: f64,
    ty: f64,
    val: impl Fn(T) -> Option<f64>,
) -> Option<f64> {
    let v00 = val(data[i])?;
    if ty == 0.0 {
        if tx == 0.0 {
            return Some(v00);
        }
        let v01 = val(data[i + 1])?;
        return Some(v00 + tx * (v01 - v00));
    }
    let v10 = val(data[i + cols])?;
    if tx == 0.0 {
        return Some(v00 + ty * (v10 - v00));
    }
    let v01 = val(data[i + 1])?;
    let v11 = val(data[i + cols + 1])?;
    let top = v00 + tx * (v01 - v00);
    let bot = v10 + tx * (v11 - v10);
    Some(top + ty * (bot - top))
}

/// Split a fractional index into (cell, fraction) with snapping; the cell is at most `n - 2`,
/// the fraction 0 exactly on a post line (also on the last one).
#[inline]
fn split(v: f64, n: usize) -> (usize, f64) {
    let last = n - 1;
    let mut i = v.floor();
    let mut t = v - i;
    if t < SNAP {
        t = 0.0;
    } else if t > 1.0 - SNAP {
        i += 1.0;
        t = 0.0;
    }
    let mut i = if i < 0.0 { 0 } else { i as usize };
    if i >= last {
        i = last;
        t = 0.0;
    }
    (i, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: usize, cols: usize, f: impl Fn(usize, usize) -> i16, void: Option<i16>) -> Grid {
        let mut data = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                data.push(f(r, c));
            }
        }
        Grid {
            rows,
            cols,
            samples: Samples::I16 { data, void },
        }
    }

    #[test]
    fn bilinear_at_posts_centres_and_edges() {
        let g = grid(3, 4, |r, c| (10 * r + c) as i16, None);
        assert_eq!(g.bilinear(2.0, 1.0), Some(12.0));
        assert_eq!(g.bilinear(3.0, 2.0), Some(23.0));
        let v = g.bilinear(0.5, 0.5).unwrap();
        assert!((v - 5.5).abs() < 1e-12);
        let v = g.bilinear(3.0, 1.5).unwrap();
        assert!((v - 18.0).abs() < 1e-12);
        assert_eq!(g.bilinear(3.1, 1.0), None);
        assert_eq!(g.bilinear(-0.1, 1.0), None);
        assert_eq!(g.bilinear(f64::NAN, 1.0), None);
    }

    #[test]
    fn voids_only_matter_with_weight() {
        let g = grid(
            2,
            2,
            |r, c| if r == 1 && c == 1 { -32768 } else { 5 },
            Some(-32768),
        );
        assert_eq!(g.bilinear(0.0, 0.0), Some(5.0));
        assert_eq!(g.bilinear(1.0 - 1e-7, 0.0), Some(5.0));
        assert_eq!(g.bilinear(1.0, 1.0), None);
        assert_eq!(g.bilinear(0.5, 0.5), None);
        assert_eq!(g.bilinear(0.5, 0.0), Some(5.0));
        assert_eq!(g.stats().voids, 1);
    }

    #[test]
    fn chord_max_never_misses_a_crossed_cell() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let g = grid(20, 30, |r, c| ((r * 7919 + c * 104729) % 1000) as i16, None);
        for _ in 0..500 {
            let a = [rng.random_range(0.0..29.0), rng.random_range(0.0..19.0)];
            let b = [rng.random_range(0.0..29.0), rng.random_range(0.0..19.0)];
            let m = g.max_on_chord(a, b, 1e-9).unwrap();
            // Dense sampling of the surface along the chord never exceeds the walk.
            let mut dense = f64::NEG_INFINITY;
            for i in 0..=4000 {
                let t = i as f64 / 4000.0;
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                dense = dense.max(g.bilinear(p[0], p[1]).unwrap());
                // Every post of the cell containing p is counted.
                let (c, r) = (p[0].floor() as usize, p[1].floor() as usize);
                for (rr, cc) in [(r, c), (r + 1, c), (r, c + 1), (r + 1, c + 1)] {
                    if let Some(v) = g.post(rr, cc) {
                        assert!(v <= m, "post ({rr},{cc}) = {v} above walk max {m}");
                    }
                }
            }
            assert!(dense <= m + 1e-9);
        }
        assert_eq!(g.max_on_chord([0.0, 0.0], [30.0, 0.0], 0.0), None);
    }

    proptest::proptest! {
        /// Bilinear values stay between the min and max of the four surrounding posts.
        #[test]
        fn bilinear_is_bounded_by_its_cell(x in 0.0f64..29.0, y in 0.0f64..19.0) {
            let g = grid(20, 30, |r, c| ((r * 7919 + c * 104729) % 1000) as i16 - 300, None);
            let v = g.bilinear(x, y).unwrap();
            let (c, r) = (x.floor() as usize, y.floor() as usize);
            let p = [g.post(r, c), g.post(r + 1, c), g.post(r, c + 1), g.post(r + 1, c + 1)];
            let lo = p.iter().flatten().cloned().fold(f64::INFINITY, f64::min);
            let hi = p.iter().flatten().cloned().fold(f64::NEG_INFINITY, f64::max);
            proptest::prop_assert!(v >= lo - 1e-9 && v <= hi + 1e-9);
        }
    }
}
