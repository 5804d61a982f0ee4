//! The local metric frame around a mission area: latitude/longitude <-> east/north metres.
//!
//! The frame is the WGS84 east-north-up tangent plane at an origin, restricted to the
//! ellipsoid surface: [`LocalFrame::to_local`] maps a surface point to its (east, north)
//! components; [`LocalFrame::to_geo`] finds the surface point with those components (a few
//! fixed-point steps on the "up" component). The planner works in these metres and never sees
//! degrees.

/// WGS84 semi-major axis (metres).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A local east/north tangent-plane frame at an origin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalFrame {
    /// Origin latitude (degrees).
    pub lat0: f64,
    /// Origin longitude (degrees).
    pub lon0: f64,
}

/// Straight-line distance between two points of the local frame (east, north metres). The one
/// planar distance of the planner, the sortie split and the mission builder.
pub fn planar_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Geodetic (degrees, metres above the WGS84 ellipsoid) to ECEF metres
/// ([`Ellipsoid::to_ecef`] on WGS84: the one conversion).
pub fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    Ellipsoid::WGS84.to_ecef(lat, lon, h)
}

/// ECEF metres to geodetic (degrees, degrees, metres above the WGS84 ellipsoid)
/// ([`Ellipsoid::from_ecef`] on WGS84: the one conversion).
pub fn ecef_to_geodetic(p: [f64; 3]) -> (f64, f64, f64) {
    Ellipsoid::WGS84.from_ecef(p)
}

impl LocalFrame {
    /// A frame with its origin at `(lat0, lon0)` (degrees).
    pub fn new(lat0: f64, lon0: f64) -> Self {
        LocalFrame { lat0, lon0 }
    }

    fn basis(&self) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let (sl, cl) = self.lat0.to_radians().sin_cos();
        let (so, co) = self.lon0.to_radians().sin_cos();
        let east = [-so, co, 0.0];
        let north = [-sl * co, -sl * so, cl];
        let up = [cl * co, cl * so, sl];
        (east, north, up)
    }

    fn origin(&self) -> [f64; 3] {
        geodetic_to_ecef(self.lat0, self.lon0, 0.0)
    }

    /// (east, north) metres of the ellipsoid-surface point at `(lat, lon)` degrees.
    pub fn to_local(&self, lat: f64, lon: f64) -> [f64; 2] {
        let p = geodetic_to_ecef(lat, lon, 0.0);
        let o = self.origin();
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let (e, n, _) = self.basis();
        [dot(e, d), dot(n, d)]
    }

    /// `(lat, lon)` degrees of the ellipsoid-surface point whose (east, north) are `xy`.
    pub fn to_geo(&self, xy: [f64; 2]) -> (f64, f64) {
        let (e, n, up) = self.basis();
        let o = self.origin();
        let mut u = -(xy[0] * xy[0] + xy[1] * xy[1]) / (2.0 * WGS84_A);
        let mut out = (self.lat0, self.lon0);
        for _ in 0..8 {
            let p = [
                o[0] + e[0] * xy[0] + n[0] * xy[1] + up[0] * u,
                o[1] + e[1] * xy[0] + n[1] * xy[1] + up[1] * u,
                o[2] + e[2] * xy[0] + n[2] * xy[1] + up[2] * u,
            ];
            let (lat, lon, h) = ecef_to_geodetic(p);
            out = (lat, lon);
            if h.abs() < 1e-6 {
                break;
            }
            // Move along "up" to cancel the ellipsoidal height (up is close to the normal).
            let (sl, cl) = lat.to_radians().sin_cos();
            let (so, co) = lon.to_radians().sin_cos();
            let normal = [cl * co, cl * so, sl];
            u -= h / dot(normal, up);
        }
        out
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A reference ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    /// Semi-major axis (metres).
    pub a: f64,
    /// Flattening.
    pub f: f64,
}

impl Ellipsoid {
    /// WGS84.
    pub const WGS84: Ellipsoid = Ellipsoid {
        a: WGS84_A,
        f: WGS84_F,
    };
    /// Clarke 1866 (the NAD27 ellipsoid): a = 6378206.4 m, b = 6356583.8 m.
    pub const CLARKE1866: Ellipsoid = Ellipsoid {
        a: 6_378_206.4,
        f: (6_378_206.4 - 6_356_583.8) / 6_378_206.4,
    };

    /// First eccentricity squared.
    pub fn e2(&self) -> f64 {
        self.f * (2.0 - self.f)
    }

    /// Geodetic (degrees, metres above this ellipsoid) to ECEF metres.
    pub fn to_ecef(&self, lat: f64, lon: f64, h: f64) -> [f64; 3] {
        let e2 = self.e2();
        let (sl, cl) = lat.to_radians().sin_cos();
        let (so, co) = lon.to_radians().sin_cos();
        let n = self.a / (1.0 - e2 * sl * sl).sqrt();
        [
            (n + h) * cl * co,
            (n + h) * cl * so,
            (n * (1.0 - e2) + h) * sl,
        ]
    }

    /// ECEF metres to geodetic (degrees, degrees, metres above this ellipsoid).
    pub fn from_ecef(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let e2 = self.e2();
        let [x, y, z] = p;
        let lon = y.atan2(x);
        let r = (x * x + y * y).sqrt();
        let mut lat = z.atan2(r * (1.0 - e2));
        let mut h = 0.0;
        for _ in 0..10 {
            let sl = lat.sin();
            let n = self.a / (1.0 - e2 * sl * sl).sqrt();
            h = if lat.cos().abs() > 1e-9 {
                r / lat.cos() - n
            } else {
                z.abs() - n * (1.0 - e2)
            };
            let next = z.atan2(r * (1.0 - e2 * n / (n + h)));
            let done = (next - lat).abs() < 1e-15;
            lat = next;
            if done {
                break;
            }
        }
        (lat.to_degrees(), lon.to_degrees(), h)
    }
}

/// A horizontal datum: an ellipsoid plus a 3-parameter shift to WGS84 (ECEF metres,
/// `WGS84 = this + shift`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Datum {
    /// WGS84 (also used for NAD83, which differs from it by about a metre).
    Wgs84,
    /// NAD27 on Clarke 1866, shifted to WGS84 with the NIMA TR8350.2 mean CONUS parameters
    /// (dX = -8, dY = 160, dZ = 176 m). Stated accuracy of that shift: about +-5 m per axis
    /// (so a few metres horizontally); a grid shift (NADCON) would be exact to ~0.15 m.
    Nad27,
}

impl Datum {
    /// Human-readable name, as shown by `dem info`.
    pub fn name(&self) -> &'static str {
        match self {
            Datum::Wgs84 => "WGS84",
            Datum::Nad27 => "NAD27 (Clarke 1866; 3-parameter CONUS shift to WGS84, about +-5 m)",
        }
    }
    /// The datum's ellipsoid.
    pub fn ellipsoid(&self) -> Ellipsoid {
        match self {
            Datum::Wgs84 => Ellipsoid::WGS84,
            Datum::Nad27 => Ellipsoid::CLARKE1866,
        }
    }
    fn shift(&self) -> [f64; 3] {
        match self {
            Datum::Wgs84 => [0.0; 3],
            Datum::Nad27 => [-8.0, 160.0, 176.0],
        }
    }
    /// Latitude/longitude on this datum to WGS84 (degrees; surface points).
    pub fn to_wgs84(&self, lat: f64, lon: f64) -> (f64, f64) {
        if matches!(self, Datum::Wgs84) {
            return (lat, lon);
        }
        let p = self.ellipsoid().to_ecef(lat, lon, 0.0);
        let s = self.shift();
        let (la, lo, _) = Ellipsoid::WGS84.from_ecef([p[0] + s[0], p[1] + s[1], p[2] + s[2]]);
        (la, lo)
    }
    /// WGS84 latitude/longitude to this datum (degrees; surface points): the exact inverse of
    /// [`Datum::to_wgs84`] (solved by fixed-point iteration; the shift is nearly constant).
    pub fn from_wgs84(&self, lat: f64, lon: f64) -> (f64, f64) {
        if matches!(self, Datum::Wgs84) {
            return (lat, lon);
        }
        let mut g = (lat, lon);
        for _ in 0..6 {
            let w = self.to_wgs84(g.0, g.1);
            let d = (lat - w.0, lon - w.1);
            g = (g.0 + d.0, g.1 + d.1);
            if d.0.abs() < 1e-13 && d.1.abs() < 1e-13 {
                break;
            }
        }
        g
    }
}

/// A transverse Mercator projection (Krüger series to third order in `n`, as in Karney 2011 /
/// the UTM formulas; sub-millimetre within a UTM zone).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransverseMercator {
    ell: Ellipsoid,
    lon0: f64,
    k0: f64,
    false_e: f64,
    false_n: f64,
    big_a: f64,
    e: f64,
    alpha: [f64; 3],
    beta: [f64; 3],
    delta: [f64; 3],
}

impl TransverseMercator {
    /// A projection on `ell` with central meridian `lon0` (degrees), scale `k0`, false easting
    /// and northing (metres).
    pub fn new(ell: Ellipsoid, lon0: f64, k0: f64, false_e: f64, false_n: f64) -> Self {
        let f = ell.f;
        let n = f / (2.0 - f);
        let n2 = n * n;
        let n3 = n2 * n;
        TransverseMercator {
            ell,
            lon0,
            k0,
            false_e,
            false_n,
            big_a: ell.a / (1.0 + n) * (1.0 + n2 / 4.0 + n2 * n2 / 64.0),
            e: ell.e2().sqrt(),
            alpha: [
                n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0,
                13.0 * n2 / 48.0 - 3.0 * n3 / 5.0,
                61.0 * n3 / 240.0,
            ],
            beta: [
                n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0,
                n2 / 48.0 + n3 / 15.0,
                17.0 * n3 / 480.0,
            ],
            delta: [
                2.0 * n - 2.0 * n2 / 3.0 - 2.0 * n3,
                7.0 * n2 / 3.0 - 8.0 * n3 / 5.0,
                56.0 * n3 / 15.0,
            ],
        }
    }

    /// UTM zone `zone` (1..=60), northern or southern hemisphere, on `ell`.
    pub fn utm(ell: Ellipsoid, zone: u8, north: bool) -> Self {
        let lon0 = -183.0 + 6.0 * f64::from(zone);
        Self::new(
            ell,
            lon0,
            0.9996,
            500_000.0,
            if north { 0.0 } else { 10_000_000.0 },
        )
    }

    /// Geographic degrees (on the projection's ellipsoid) to (easting, northing) metres.
    pub fn forward(&self, lat: f64, lon: f64) -> (f64, f64) {
        let phi = lat.to_radians();
        let lam = (lon - self.lon0).to_radians();
        let e = self.e;
        let sp = phi.sin();
        let t = (sp.atanh() - e * (e * sp).atanh()).sinh();
        let xi_p = t.atan2(lam.cos());
        let eta_p = (lam.sin() / (1.0 + t * t).sqrt()).atanh();
        let mut xi = xi_p;
        let mut eta = eta_p;
        for (j, a) in self.alpha.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            xi += a * (k * xi_p).sin() * (k * eta_p).cosh();
            eta += a * (k * xi_p).cos() * (k * eta_p).sinh();
        }
        (
            self.false_e + self.k0 * self.big_a * eta,
            self.false_n + self.k0 * self.big_a * xi,
        )
    }

    /// (easting, northing) metres to geographic degrees on the projection's ellipsoid.
    pub fn inverse(&self, easting: f64, northing: f64) -> (f64, f64) {
        let xi = (northing - self.false_n) / (self.k0 * self.big_a);
        let eta = (easting - self.false_e) / (self.k0 * self.big_a);
        let mut xi_p = xi;
        let mut eta_p = eta;
        for (j, b) in self.beta.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            xi_p -= b * (k * xi).sin() * (k * eta).cosh();
            eta_p -= b * (k * xi).cos() * (k * eta).sinh();
        }
        let chi = (xi_p.sin() / eta_p.cosh()).asin();
        let mut phi = chi;
        for (j, d) in self.delta.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            phi += d * (k * chi).sin();
        }
        let lam = eta_p.sinh().atan2(xi_p.cos());
        (phi.to_degrees(), self.lon0 + lam.to_degrees())
    }

    /// The ellipsoid.
    pub fn ellipsoid(&self) -> Ellipsoid {
        self.ell
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng_points(seed: u64, n: usize) -> Vec<(f64, f64)> {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                (
                    r.random_range(-50_000.0..50_000.0),
                    r.random_range(-50_000.0..50_000.0),
                )
            })
            .collect()
    }

    #[test]
    fn enu_round_trip_within_1mm_over_50km() {
        for &(lat0, lon0) in &[
            (40.4, -105.6),
            (44.5, -71.5),
            (-15.5, 166.5),
            (0.0, 0.0),
            (69.0, 20.0),
        ] {
            let f = LocalFrame::new(lat0, lon0);
            for (x, y) in rng_points(7, 300) {
                let (lat, lon) = f.to_geo([x, y]);
                let back = f.to_local(lat, lon);
                let err = ((back[0] - x).powi(2) + (back[1] - y).powi(2)).sqrt();
                assert!(err < 1e-3, "{lat0},{lon0}: ({x},{y}) -> {err} m");
            }
        }
    }

    #[test]
    fn enu_is_metric_near_origin() {
        // 1 km north of the origin is about 1 km along the meridian (geodesic distance).
        use geo::{Distance, Geodesic, Point};
        let f = LocalFrame::new(40.0, -105.0);
        let (lat, lon) = f.to_geo([3000.0, 4000.0]);
        let d = Geodesic.distance(Point::new(-105.0, 40.0), Point::new(lon, lat));
        assert!((d - 5000.0).abs() < 0.01, "{d}");
    }

    /// Meridian arc by numerical integration: an independent check of the northing series.
    fn meridian_arc(ell: Ellipsoid, lat: f64) -> f64 {
        let e2 = ell.e2();
        let n = 20_000;
        let h = lat.to_radians() / n as f64;
        let m = |p: f64| ell.a * (1.0 - e2) / (1.0 - e2 * p.sin().powi(2)).powf(1.5);
        let mut s = m(0.0) + m(lat.to_radians());
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * m(i as f64 * h);
        }
        s * h / 3.0
    }

    #[test]
    fn utm_on_central_meridian_is_scaled_meridian_arc() {
        for ell in [Ellipsoid::WGS84, Ellipsoid::CLARKE1866] {
            let tm = TransverseMercator::utm(ell, 10, true);
            for lat in [10.0, 37.7, 45.0, 60.0] {
                let (e, n) = tm.forward(lat, -123.0);
                assert!((e - 500_000.0).abs() < 1e-6);
                let want = 0.9996 * meridian_arc(ell, lat);
                assert!((n - want).abs() < 1e-3, "{lat}: {n} vs {want}");
            }
        }
    }

    #[test]
    fn utm_round_trip_and_scale() {
        use geo::{Distance, Geodesic, Point};
        let tm = TransverseMercator::utm(Ellipsoid::WGS84, 10, true);
        for &(lat, lon) in &[
            (37.7, -122.45),
            (37.0, -120.1),
            (48.0, -125.9),
            (33.0, -121.0),
        ] {
            let (e, n) = tm.forward(lat, lon);
            let (la, lo) = tm.inverse(e, n);
            assert!(
                (la - lat).abs() < 1e-8 && (lo - lon).abs() < 1e-8,
                "{la} {lo}"
            );
            // Grid distance over 100 m / geodesic distance = point scale factor k, which for TM is
            // k0 * (1 + (E - E0)^2 / (2 R^2)) to first order.
            let (la2, lo2) = tm.inverse(e + 100.0, n);
            let d = Geodesic.distance(Point::new(lon, lat), Point::new(lo2, la2));
            let k = 100.0 / d;
            let r = 6_371_000.0;
            let want = 0.9996 * (1.0 + (e + 50.0 - 500_000.0).powi(2) / (2.0 * r * r));
            assert!((k - want).abs() < 2e-6, "{k} vs {want}");
        }
    }

    #[test]
    fn nad27_shift_round_trip_and_size() {
        let (lat, lon) = (37.7, -122.45);
        let (wl, wo) = Datum::Nad27.to_wgs84(lat, lon);
        let (bl, bo) = Datum::Nad27.from_wgs84(wl, wo);
        assert!((bl - lat).abs() < 1e-9 && (bo - lon).abs() < 1e-9);
        // In California NAD27 -> WGS84 moves points roughly 90-100 m, mostly west/south-west.
        let f = LocalFrame::new(lat, lon);
        let d = f.to_local(wl, wo);
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        assert!(len > 60.0 && len < 130.0 && d[0] < 0.0, "{d:?}");
    }
}
