//! The paper's urban terrains: NB = 160 random rectangular prisms (paper eq. 4).
//!
//! Each prism `i` has a centre `B^c_i = (rand[x1_L, x1_U], rand[x2_L, x2_U])`, a height
//! `B^h_i = rand[0, h]` and (the paper does not give footprints) an axis-aligned rectangular
//! footprint whose sides are drawn from `rand[w_min, w_max]`. Everything is drawn from one seeded
//! [`rand_pcg::Pcg64`]. The ground between buildings is at height 0; where footprints overlap
//! the taller prism wins; footprints are clipped to the domain.
//!
//! # Units
//! The paper's dimensionless "units", horizontal and vertical alike.
//!
//! # Exactness
//! [`UrbanTerrain::height`] and [`UrbanTerrain::max_height_on_segment`] are exact against the
//! prisms (closed rectangles; a point on a wall has the wall's height): a bucket grid limits the
//! candidates, and segments are clipped against each candidate rectangle (Liang-Barsky).

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::{Rect, Terrain};

/// Number of prisms in the paper's urban terrains.
pub const NB: usize = 160;

/// One building: an axis-aligned rectangular prism standing on height 0.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Prism {
    /// Footprint (closed rectangle).
    pub footprint: Rect,
    /// Roof height, units.
    pub height: f64,
}

/// Parameters of a random urban terrain.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UrbanSpec {
    /// Side of the square domain `[0, size] x [0, size]`, units.
    pub size: f64,
    /// Number of prisms (the paper's NB = 160).
    pub prisms: usize,
    /// Height limit h: heights are `rand[0, h]`.
    pub max_height: f64,
    /// Smallest footprint side.
    pub min_width: f64,
    /// Largest footprint side.
    pub max_width: f64,
    /// Seed.
    pub seed: u64,
}

/// The urban presets (`urban-1`, `urban-2`; paper Fig. 2(b), (c)).
///
/// With AL = 6 units (Table 2, test case 5) about 40% of the buildings are taller than AL, so
/// an ACO-ordered tour crosses several of them (checked in `tests/experiment.rs`).
pub fn preset(name: &str) -> Option<UrbanSpec> {
    let base = UrbanSpec {
        size: 40.0,
        prisms: NB,
        max_height: 10.0,
        min_width: 1.0,
        max_width: 3.0,
        seed: 0,
    };
    match name {
        "urban-1" => Some(UrbanSpec {
            seed: 0x7572_6261_6e31,
            ..base
        }),
        "urban-2" => Some(UrbanSpec {
            max_height: 11.0,
            min_width: 1.2,
            max_width: 3.2,
            seed: 0x7572_6261_6e32,
            ..base
        }),
        _ => None,
    }
}

impl UrbanSpec {
    /// The same city with every horizontal length multiplied by `k` (domain side and the
    /// footprint sides; heights, prism count and seed unchanged): the same random draws give
    /// the same layout, `k` times as large. Used by the experiment's calibration (issue 15.1,
    /// `docs/experiment.md`).
    pub fn scaled(self, k: f64) -> Self {
        UrbanSpec {
            size: self.size * k,
            min_width: self.min_width * k,
            max_width: self.max_width * k,
            ..self
        }
    }
}

/// A random city of rectangular prisms (paper eq. 4).
#[derive(Debug, Clone)]
pub struct UrbanTerrain {
    spec: UrbanSpec,
    prisms: Vec<Prism>,
    /// Bucket grid: `buckets[row * nb + col]` lists prisms whose footprint touches the bucket.
    buckets: Vec<Vec<u32>>,
    nb: usize,
    bucket: f64,
    range: (f64, f64),
}

/// Whether the segment `a -> b` touches the closed rectangle `f` (its bounding box first).
#[inline]
fn touches(f: &Rect, a: [f64; 2], b: [f64; 2]) -> bool {
    f.x_max >= a[0].min(b[0])
        && f.x_min <= a[0].max(b[0])
        && f.y_max >= a[1].min(b[1])
        && f.y_min <= a[1].max(b[1])
        && segment_hits_rect(a, b, f)
}

/// Clip the segment `a -> b` against a closed rectangle (Liang-Barsky): true when they share a
/// point.
pub fn segment_hits_rect(a: [f64; 2], b: [f64; 2], r: &Rect) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    let mut t0 = 0.0_f64;
    let mut t1 = 1.0_f64;
    let checks = [
        (-d[0], a[0] - r.x_min),
        (d[0], r.x_max - a[0]),
        (-d[1], a[1] - r.y_min),
        (d[1], r.y_max - a[1]),
    ];
    for (p, q) in checks {
        if p.abs() < f64::MIN_POSITIVE {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

impl UrbanTerrain {
    /// Visit the prisms that may meet the segment `a -> b` (a prism may come more than once)
    /// until `visit` returns true; whether it did, or `None` when an end is outside the
    /// bounds. A short segment (the planner's path pieces) visits only the prisms of the
    /// buckets its bounding box meets (each bucket lists every prism whose footprint meets
    /// it), a long one every prism.
    fn visit_near_segment(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        mut visit: impl FnMut(&Prism) -> bool,
    ) -> Option<bool> {
        let r = self.bounds();
        if !r.contains(a[0], a[1]) || !r.contains(b[0], b[1]) {
            return None;
        }
        let idx = |v: f64| bucket_index(v, self.bucket, self.nb);
        let (c0, c1) = (idx(a[0].min(b[0])), idx(a[0].max(b[0])));
        let (r0, r1) = (idx(a[1].min(b[1])), idx(a[1].max(b[1])));
        if (c1 - c0 + 1) * (r1 - r0 + 1) <= 16 {
            for row in r0..=r1 {
                for col in c0..=c1 {
                    for &k in &self.buckets[row * self.nb + col] {
                        if visit(&self.prisms[k as usize]) {
                            return Some(true);
                        }
                    }
                }
            }
        } else {
            for p in &self.prisms {
                if visit(p) {
                    return Some(true);
                }
            }
        }
        Some(false)
    }

    /// Build the terrain of `spec`.
    pub fn new(spec: UrbanSpec) -> Self {
        let mut spec = spec;
        if spec.size.is_nan() || spec.size <= 0.0 {
            spec.size = 1.0;
        }
        let mut rng = Pcg64::seed_from_u64(spec.seed);
        let mut prisms = Vec::with_capacity(spec.prisms);
        for _ in 0..spec.prisms {
            let cx = rng.random::<f64>() * spec.size;
            let cy = rng.random::<f64>() * spec.size;
            let height = rng.random::<f64>() * spec.max_height;
            let w = spec.min_width + rng.random::<f64>() * (spec.max_width - spec.min_width);
            let d = spec.min_width + rng.random::<f64>() * (spec.max_width - spec.min_width);
            prisms.push(Prism {
                footprint: Rect {
                    x_min: (cx - 0.5 * w).max(0.0),
                    y_min: (cy - 0.5 * d).max(0.0),
                    x_max: (cx + 0.5 * w).min(spec.size),
                    y_max: (cy + 0.5 * d).min(spec.size),
                },
                height,
            });
        }
        Self::from_prisms(spec, prisms)
    }

    /// Build a terrain from explicit prisms over `[0, spec.size]^2` (other spec fields are
    /// informational).
    pub fn from_prisms(spec: UrbanSpec, prisms: Vec<Prism>) -> Self {
        let nb = ((spec.size / spec.max_width.max(0.5)).ceil() as usize).clamp(1, 256);
        let bucket = spec.size / nb as f64;
        let mut buckets = vec![Vec::new(); nb * nb];
        let idx = |v: f64| bucket_index(v, bucket, nb);
        for (k, p) in prisms.iter().enumerate() {
            let f = &p.footprint;
            for row in idx(f.y_min)..=idx(f.y_max) {
                for col in idx(f.x_min)..=idx(f.x_max) {
                    buckets[row * nb + col].push(k as u32);
                }
            }
        }
        let hi = prisms.iter().map(|p| p.height).fold(0.0, f64::max);
        UrbanTerrain {
            spec,
            prisms,
            buckets,
            nb,
            bucket,
            range: (0.0, hi),
        }
    }

    /// Build a named preset (`urban-1`, `urban-2`).
    pub fn preset(name: &str) -> Option<Self> {
        preset(name).map(Self::new)
    }

    /// The parameters this terrain was built from.
    pub fn spec(&self) -> &UrbanSpec {
        &self.spec
    }

    /// The buildings.
    pub fn prisms(&self) -> &[Prism] {
        &self.prisms
    }
}

/// Bucket column (or row) of coordinate `v`, clamped into `0..nb` (a negative or NaN `v`
/// saturates to 0).
fn bucket_index(v: f64, bucket: f64, nb: usize) -> usize {
    ((v / bucket) as usize).min(nb - 1)
}

impl Terrain for UrbanTerrain {
    fn bounds(&self) -> Rect {
        Rect {
            x_min: 0.0,
            y_min: 0.0,
            x_max: self.spec.size,
            y_max: self.spec.size,
        }
    }

    #[inline]
    fn height(&self, x: f64, y: f64) -> Option<f64> {
        let s = self.spec.size;
        if !(x >= 0.0 && x <= s && y >= 0.0 && y <= s) {
            return None;
        }
        let col = bucket_index(x, self.bucket, self.nb);
        let row = bucket_index(y, self.bucket, self.nb);
        let mut h = 0.0_f64;
        for &k in &self.buckets[row * self.nb + col] {
            let p = &self.prisms[k as usize];
            if p.height > h && p.footprint.contains(x, y) {
                h = p.height;
            }
        }
        Some(h)
    }

    /// Exact: the tallest prism whose closed footprint the segment touches (0 if none).
    fn max_height_on_segment(&self, a: [f64; 2], b: [f64; 2]) -> Option<f64> {
        let mut best = 0.0_f64;
        self.visit_near_segment(a, b, |p| {
            if p.height > best && touches(&p.footprint, a, b) {
                best = p.height;
            }
            false
        })?;
        Some(best)
    }

    /// [`Self::max_height_on_segment`] `> limit`, looking only at the prisms taller than
    /// `limit` and stopping at the first one the segment meets.
    fn rises_above_on_segment(&self, a: [f64; 2], b: [f64; 2], limit: f64) -> bool {
        // The ground between the prisms is at 0.
        let ground = 0.0 > limit;
        ground
            || self
                .visit_near_segment(a, b, |p| p.height > limit && touches(&p.footprint, a, b))
                .unwrap_or(true)
    }

    /// Vertical walls: resampling them would make the walls lean.
    fn continuous(&self) -> bool {
        false
    }

    fn cell_size(&self) -> f64 {
        // Half the narrowest possible building: point sampling at this step cannot jump over
        // a whole footprint.
        0.5 * self.spec.min_width.max(0.05)
    }

    fn height_range(&self) -> (f64, f64) {
        self.range
    }

    fn units(&self) -> &'static str {
        "units"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The early-exit test answers what the maximum says, for pieces of every length (the
    /// bucket path and the all-prisms path), limits across the heights, and ends off the map.
    #[test]
    fn rises_above_agrees_with_the_maximum() {
        let t = UrbanTerrain::preset("urban-1").unwrap();
        let b = t.bounds();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        let (mut above, mut total) = (0, 0);
        for k in 0..30_000 {
            let a = [
                b.x_min - 1.0 + rng.random::<f64>() * (b.width() + 2.0),
                b.y_min - 1.0 + rng.random::<f64>() * (b.height() + 2.0),
            ];
            let len = if k % 10 == 0 { 20.0 } else { 0.6 } * rng.random::<f64>();
            let ang = rng.random::<f64>() * std::f64::consts::TAU;
            let e = [a[0] + len * ang.cos(), a[1] + len * ang.sin()];
            let limit = -1.0 + rng.random::<f64>() * 12.0;
            let want = t
                .max_height_on_segment(a, e)
                .is_none_or(|h| h > limit || h.is_nan());
            assert_eq!(
                t.rises_above_on_segment(a, e, limit),
                want,
                "{a:?} -> {e:?} at {limit}"
            );
            above += want as usize;
            total += 1;
        }
        assert!(
            above > total / 10 && above < total * 9 / 10,
            "{above} of {total}"
        );
        assert!(!t.rises_above_on_segment([1.0, 1.0], [1.0, 1.0], f64::NAN));
    }
}
