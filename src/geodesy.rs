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

fn e2() -> f64 {
    WGS84_F * (2.0 - WGS84_F)
}

/// Geodetic (degrees, metres above the ellipsoid) to ECEF metres.
pub fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    let (sl, cl) = lat.to_radians().sin_cos();
    let (so, co) = lon.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - e2() * sl * sl).sqrt();
    [
        (n + h) * cl * co,
        (n + h) * cl * so,
        (n * (1.0 - e2()) + h) * sl,
    ]
}

/// ECEF metres to geodetic (degrees, degrees, metres above the ellipsoid); Bowring iteration.
pub fn ecef_to_geodetic(p: [f64; 3]) -> (f64, f64, f64) {
    let [x, y, z] = p;
    let lon = y.atan2(x);
    let r = (x * x + y * y).sqrt();
    let mut lat = z.atan2(r * (1.0 - e2()));
    let mut h = 0.0;
    for _ in 0..6 {
        let sl = lat.sin();
        let n = WGS84_A / (1.0 - e2() * sl * sl).sqrt();
        h = if lat.cos().abs() > 1e-9 {
            r / lat.cos() - n
        } else {
            z.abs() - n * (1.0 - e2())
        };
        lat = z.atan2(r * (1.0 - e2() * n / (n + h)));
    }
    (lat.to_degrees(), lon.to_degrees(), h)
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
