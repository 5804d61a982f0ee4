//! Flight-time estimate of any mission and the endurance verdict (issue #16.1).
//!
//! [`estimate`] walks the mission's items the way a vehicle flies them and adds up:
//!
//! * **takeoff**: the climb of `NAV_TAKEOFF` (`NAV_VTOL_TAKEOFF`) from the ground at home to the
//!   item's height, at the climb rate;
//! * **cruise**: every leg between positional items, at the horizontal speed; a leg that also
//!   climbs or descends takes the longer of its horizontal time and its vertical time at the
//!   climb rate (the vehicle does both at once, limited by the slower);
//! * **hover**: the hold times in the items: `NAV_WAYPOINT` param1 (hold, seconds),
//!   `NAV_LOITER_TIME` param1 (seconds), `NAV_LOITER_TURNS` (param1 turns of the param3 radius
//!   at the horizontal speed); a `NAV_LOITER_UNLIM` makes the estimate unbounded;
//! * **return**: the last leg back to home (the leg into a point above home, or the
//!   `NAV_RETURN_TO_LAUNCH` leg). A mission that ends without `NAV_LAND` or
//!   `NAV_RETURN_TO_LAUNCH` still has to come back: the return and the landing are added
//!   (`implied_return`);
//! * **landing**: the descent of `NAV_LAND` (or after RTL) from the height reached to the ground,
//!   at the descent rate.
//!
//! The horizontal speed is the mission's own (`hoverSpeed` for a multicopter, `cruiseSpeed`
//! for other vehicles, as QGroundControl's flight-time estimate uses them), changed by
//! `DO_CHANGE_SPEED` param2 from that item on; [`Model`] gives the defaults when a file has
//! none and can override it. Distances are great-circle distances on a sphere of the mean
//! Earth radius ([`EARTH_RADIUS_M`]; within 0.5% of the ellipsoid for a survey's short legs).
//! Heights are above home: `MAV_FRAME_GLOBAL` altitudes minus the home altitude, relative
//! altitudes as they are, terrain-relative altitudes read as heights above home (the terrain
//! under the legs is not known here; the estimate ignores its slope).
//!
//! Not modelled: acceleration and turns, wind, a plane's take-off run and landing pattern
//! (its climb and descent are counted at the climb rate like a copter's).

use crate::mission::{cmd, frame, Mission, Vehicle};

/// Mean Earth radius used for leg lengths, metres (IUGG R1).
pub const EARTH_RADIUS_M: f64 = 6_371_008.8;
/// A point within this many metres of home (horizontally) is "above home".
pub const AT_HOME_M: f64 = 5.0;
/// A mission with an item farther than this from latitude 0, longitude 0 reads 0,0 as "where
/// the vehicle is" (an unset home, ArduPilot's takeoff or land here), metres.
pub const NULL_ISLAND_M: f64 = 100_000.0;
/// Largest `--endurance`, minutes (about 694 days: beyond any solar UAV's record; 1e300 was
/// taken and printed as a 16-digit number of hours).
pub const MAX_ENDURANCE_MIN: f64 = 1_000_000.0;
/// A flag's value for a message: `1e300`, not 301 digits.
fn show(v: f64) -> String {
    if v.is_finite() && v.abs() >= 1e9 {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Largest `--max-distance`, km.
pub const MAX_DISTANCE_KM: f64 = 1_000_000.0;
/// Items visited, DO_JUMP loops included, beyond which the estimate is unbounded.
pub const MAX_VISITS: u64 = 10_000_000;
/// `--reserve` default, percent.
pub const DEFAULT_RESERVE_PCT: f64 = 20.0;

/// Great-circle distance between two latitude/longitude points (degrees), metres.
pub fn distance_m(lat1: f64, lon1: f64, lat2: f64, lon2: f64) -> f64 {
    let (p1, p2) = (lat1.to_radians(), lat2.to_radians());
    let dp = p2 - p1;
    let dl = (lon2 - lon1).to_radians();
    let a = (dp * 0.5).sin().powi(2) + p1.cos() * p2.cos() * (dl * 0.5).sin().powi(2);
    2.0 * EARTH_RADIUS_M * a.sqrt().min(1.0).asin()
}

/// Speeds of the estimate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Model {
    /// Horizontal speed for a multicopter when the mission has no `hoverSpeed`, m/s.
    pub default_hover_speed: f64,
    /// Horizontal speed for other vehicles when the mission has no `cruiseSpeed`, m/s.
    pub default_cruise_speed: f64,
    /// Use this horizontal speed whatever the mission says (until a `DO_CHANGE_SPEED`), m/s.
    pub speed_override: Option<f64>,
    /// Climb rate (takeoff, climbing legs), m/s.
    pub climb_rate: f64,
    /// Descent rate (landing, descending legs), m/s.
    pub descent_rate: f64,
}

impl Default for Model {
    /// The builder's defaults: hover 5 m/s, cruise 15 m/s, climb and descent 3 m/s.
    fn default() -> Self {
        let b = crate::mission::build::BuildOptions::default();
        Model {
            default_hover_speed: b.hover_speed,
            default_cruise_speed: b.cruise_speed,
            speed_override: None,
            climb_rate: b.climb_rate,
            descent_rate: b.climb_rate,
        }
    }
}

impl Model {
    /// The horizontal speed a mission starts with.
    pub fn speed_for(&self, m: &Mission) -> f64 {
        if let Some(v) = self.speed_override {
            return v;
        }
        let from_file = match m.vehicle {
            Vehicle::Copter => m.hover_speed,
            _ => m.cruise_speed,
        };
        match from_file {
            Some(v) if v.is_finite() && v > 0.0 => v,
            _ => match m.vehicle {
                Vehicle::Copter => self.default_hover_speed,
                _ => self.default_cruise_speed,
            },
        }
    }

    /// Check the numbers (finite, above zero).
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("hover speed", self.default_hover_speed),
            ("cruise speed", self.default_cruise_speed),
            ("climb rate", self.climb_rate),
            ("descent rate", self.descent_rate),
        ]
        .into_iter()
        .chain(self.speed_override.map(|v| ("speed", v)))
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} {v}: need a finite number of m/s above 0"));
            }
        }
        Ok(())
    }
}

/// A flight-time estimate, in parts (seconds) and distance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FlightTime {
    /// The takeoff climb.
    pub takeoff_s: f64,
    /// The legs between the takeoff and the return.
    pub cruise_s: f64,
    /// Hold times at the items.
    pub hover_s: f64,
    /// The last leg back to home.
    pub return_s: f64,
    /// The final descent.
    pub landing_s: f64,
    /// All of the above.
    pub total_s: f64,
    /// Horizontal distance flown (return included), metres.
    pub distance_m: f64,
    /// The horizontal speed the mission starts with, m/s.
    pub speed_m_s: f64,
    /// True when the mission has no end (`NAV_LOITER_UNLIM`): `total_s` is infinite.
    pub unbounded: bool,
    /// True when the mission ends without landing or RTL and the return and landing were added.
    pub implied_return: bool,
}

#[derive(Clone, Copy)]
struct Pos {
    lat: f64,
    lon: f64,
    h: f64,
}

/// Estimate the flight time of `m` (see the module documentation for what is counted).
pub fn estimate(m: &Mission, model: &Model) -> FlightTime {
    let mut speed = model.speed_for(m);
    // Latitude and longitude 0,0 (or unset) mean "where the vehicle is": ArduPilot writes a
    // takeoff or a land so, and a home of 0,0 is "not set" (Mission Planner), as `check`'s
    // walk reads them. Only a mission that itself lies near 0,0 (every item within
    // [`NULL_ISLAND_M`]) is taken literally there.
    let zero = crate::mission::means_here;
    let real_home = m.home.filter(|h| !zero(h.lat, h.lon));
    let far = m.items.iter().any(|it| {
        it.is_positional()
            && it.lat().is_finite()
            && it.lon().is_finite()
            && distance_m(0.0, 0.0, it.lat(), it.lon()) > NULL_ISLAND_M
    });
    let zero_is_here = real_home.is_some() || far;
    let here = |lat: f64, lon: f64| zero_is_here && zero(lat, lon);
    let first = m
        .items
        .iter()
        .find(|it| it.is_positional() && !here(it.lat(), it.lon()));
    let set_home = m.home.filter(|h| !here(h.lat, h.lon));
    let (home, home_alt) = match (set_home, first) {
        (Some(h), _) => (
            Pos {
                lat: h.lat,
                lon: h.lon,
                h: 0.0,
            },
            Some(h.alt),
        ),
        (None, Some(it)) => (
            Pos {
                lat: it.lat(),
                lon: it.lon(),
                h: 0.0,
            },
            None,
        ),
        (None, None) => (
            Pos {
                lat: 0.0,
                lon: 0.0,
                h: 0.0,
            },
            None,
        ),
    };
    // Height above home of an item's altitude.
    let height = |f: u8, alt: f64| -> f64 {
        match frame::normalise(f) {
            frame::GLOBAL => match home_alt {
                Some(h) => alt - h,
                // No home: the first item's altitude is taken as the launch height.
                None => alt - first.map_or(alt, |it| it.alt()),
            },
            _ => alt,
        }
    };
    let vertical = |dh: f64| -> f64 {
        if dh >= 0.0 {
            dh / model.climb_rate
        } else {
            -dh / model.descent_rate
        }
    };
    let mut t = FlightTime {
        takeoff_s: 0.0,
        cruise_s: 0.0,
        hover_s: 0.0,
        return_s: 0.0,
        landing_s: 0.0,
        total_s: 0.0,
        distance_m: 0.0,
        speed_m_s: speed,
        unbounded: false,
        implied_return: false,
    };
    // Legs as (time, horizontal metres, ends above home); the last one ending above home after
    // the last one that does not is the return.
    let mut legs: Vec<(f64, f64, bool)> = Vec::new();
    let mut at = home;
    let mut ended = false;
    let leg = |a: Pos, b: Pos, speed: f64| -> (f64, f64) {
        let d = distance_m(a.lat, a.lon, b.lat, b.lon);
        ((d / speed).max(vertical(b.h - a.h)), d)
    };
    // DO_JUMP is followed as the autopilots do (ArduPilot's AP_Mission, PX4's mission: jump
    // to item param1 (1-based) while the jump has run fewer than param2 times; -1 forever).
    let n = m.items.len();
    let mut runs = vec![0u64; n];
    let mut pc = 0usize;
    let mut visits = 0u64;
    while pc < n {
        let it = &m.items[pc];
        pc += 1;
        visits += 1;
        if ended {
            break;
        }
        if visits > MAX_VISITS {
            // A loop this long is as good as unbounded for an endurance.
            t.unbounded = true;
            break;
        }
        match it.command {
            cmd::DO_JUMP => {
                let repeat = it.params[1];
                if let Some(to) = it.jump_target(n) {
                    if repeat < 0.0 {
                        t.unbounded = true;
                        break;
                    }
                    if (runs[pc - 1] as f64) < repeat {
                        runs[pc - 1] += 1;
                        pc = to;
                    }
                }
                continue;
            }
            cmd::DO_CHANGE_SPEED => {
                let v = it.params[1];
                if v.is_finite() && v > 0.0 {
                    speed = v;
                }
                continue;
            }
            cmd::NAV_RETURN_TO_LAUNCH => {
                let to = Pos { h: at.h, ..home };
                let (s, d) = leg(at, to, speed);
                legs.push((s, d, true));
                t.landing_s += vertical(-at.h);
                at = home;
                ended = true;
                continue;
            }
            _ => {}
        }
        if !it.is_positional() || !(frame::is_global(it.frame)) {
            continue;
        }
        let alt = it.alt();
        let h = if alt.is_finite() {
            height(it.frame, alt)
        } else {
            at.h
        };
        let to = if here(it.lat(), it.lon()) {
            Pos { h, ..at }
        } else {
            Pos {
                lat: it.lat(),
                lon: it.lon(),
                h,
            }
        };
        match it.command {
            cmd::NAV_TAKEOFF | cmd::NAV_VTOL_TAKEOFF => {
                t.takeoff_s += vertical(h - at.h);
                let (s, d) = leg(Pos { h, ..at }, to, speed);
                if d > 0.0 {
                    legs.push((s, d, near(to, home)));
                }
                at = to;
            }
            cmd::NAV_LAND | cmd::NAV_VTOL_LAND => {
                let over = Pos { h: at.h, ..to };
                let (s, d) = leg(at, over, speed);
                if d > 0.0 {
                    legs.push((s, d, near(to, home)));
                }
                // A land altitude that is not finite (or above the current height) lands on
                // the ground at home height.
                let ground = if alt.is_finite() { h.min(at.h) } else { 0.0 };
                t.landing_s += vertical(ground - at.h);
                at = Pos { h: ground, ..to };
                ended = true;
            }
            _ => {
                let (s, d) = leg(at, to, speed);
                legs.push((s, d, near(to, home)));
                at = to;
                let p1 = it.params[0];
                match it.command {
                    cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME if p1.is_finite() && p1 > 0.0 => {
                        t.hover_s += p1;
                    }
                    cmd::NAV_LOITER_TURNS => {
                        let r = it.params[2].abs();
                        if p1.is_finite() && p1 > 0.0 && r.is_finite() {
                            t.hover_s += p1 * 2.0 * std::f64::consts::PI * r / speed;
                        }
                    }
                    cmd::NAV_LOITER_UNLIM => t.unbounded = true,
                    _ => {}
                }
            }
        }
    }
    if !ended {
        // The vehicle still has to come back and land.
        t.implied_return = true;
        let to = Pos { h: at.h, ..home };
        let (s, d) = leg(at, to, speed);
        legs.push((s, d, true));
        t.landing_s += vertical(-at.h);
    }
    // The return: the trailing legs that end above home, from the last horizontal one on.
    let ret_from = legs
        .iter()
        .rposition(|l| l.1 > AT_HOME_M && l.2)
        .filter(|&k| legs[k..].iter().all(|l| l.2));
    for (k, &(s, d, _)) in legs.iter().enumerate() {
        t.distance_m += d;
        if ret_from.is_some_and(|r| k >= r) {
            t.return_s += s;
        } else {
            t.cruise_s += s;
        }
    }
    t.total_s = if t.unbounded {
        f64::INFINITY
    } else {
        t.takeoff_s + t.cruise_s + t.hover_s + t.return_s + t.landing_s
    };
    t
}

fn near(a: Pos, b: Pos) -> bool {
    distance_m(a.lat, a.lon, b.lat, b.lon) <= AT_HOME_M
}

/// The limits a mission must fit (with the reserve kept back).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Limits {
    /// Endurance (one battery), seconds.
    pub endurance_s: Option<f64>,
    /// Largest distance per flight, metres.
    pub max_distance_m: Option<f64>,
    /// Part of the endurance and distance kept in reserve, percent.
    pub reserve_pct: f64,
}

impl Limits {
    /// No limit (the default reserve).
    pub fn none() -> Self {
        Limits {
            endurance_s: None,
            max_distance_m: None,
            reserve_pct: DEFAULT_RESERVE_PCT,
        }
    }
    /// True when any limit is set.
    pub fn any(&self) -> bool {
        self.endurance_s.is_some() || self.max_distance_m.is_some()
    }
    /// The fraction usable: `1 - reserve/100`.
    pub fn usable_fraction(&self) -> f64 {
        1.0 - self.reserve_pct / 100.0
    }
    /// The usable flight time, seconds.
    pub fn usable_s(&self) -> Option<f64> {
        self.endurance_s.map(|e| e * self.usable_fraction())
    }
    /// The usable distance, metres.
    pub fn usable_m(&self) -> Option<f64> {
        self.max_distance_m.map(|d| d * self.usable_fraction())
    }
    /// Check the numbers: endurance and distance finite above 0, reserve in [0, 100).
    pub fn validate(&self) -> Result<(), String> {
        if let Some(e) = self.endurance_s {
            if !(e.is_finite() && e > 0.0 && e <= MAX_ENDURANCE_MIN * 60.0) {
                return Err(format!(
                    "--endurance {}: need a finite number of minutes above 0 and at most \
                     {MAX_ENDURANCE_MIN}",
                    show(e / 60.0)
                ));
            }
        }
        if let Some(d) = self.max_distance_m {
            if !(d.is_finite() && d > 0.0 && d <= MAX_DISTANCE_KM * 1000.0) {
                return Err(format!(
                    "--max-distance {}: need a finite number of km above 0 and at most \
                     {MAX_DISTANCE_KM}",
                    show(d / 1000.0)
                ));
            }
        }
        let r = self.reserve_pct;
        if !(r.is_finite() && (0.0..100.0).contains(&r)) {
            return Err(format!(
                "--reserve {r}: need a percentage from 0 to below 100"
            ));
        }
        Ok(())
    }

    /// The verdict on an estimate.
    pub fn verdict(&self, t: &FlightTime) -> Verdict {
        let usable_s = self.usable_s();
        let usable_m = self.usable_m();
        let time_ok = usable_s.is_none_or(|u| t.total_s <= u);
        let dist_ok = usable_m.is_none_or(|u| t.distance_m <= u);
        let mut reasons = Vec::new();
        if !time_ok {
            reasons.push(format!(
                "estimated flight time {} exceeds the usable {} ({} endurance less {}% reserve)",
                fmt_duration(t.total_s),
                fmt_duration(usable_s.unwrap_or(f64::NAN)),
                fmt_duration(self.endurance_s.unwrap_or(f64::NAN)),
                self.reserve_pct
            ));
        }
        if !dist_ok {
            reasons.push(format!(
                "distance {:.2} km exceeds the usable {:.2} km ({:.2} km less {}% reserve)",
                t.distance_m / 1000.0,
                usable_m.unwrap_or(f64::NAN) / 1000.0,
                self.max_distance_m.unwrap_or(f64::NAN) / 1000.0,
                self.reserve_pct
            ));
        }
        Verdict {
            fits: time_ok && dist_ok,
            usable_s,
            usable_m,
            reasons,
        }
    }
}

/// Whether a flight fits the limits.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Verdict {
    /// True when the estimate is within every limit with the reserve.
    pub fits: bool,
    /// Usable flight time, seconds.
    pub usable_s: Option<f64>,
    /// Usable distance, metres.
    pub usable_m: Option<f64>,
    /// Why not, one line per limit broken.
    pub reasons: Vec<String>,
}

/// `1 h 02 min 03 s` style.
pub fn fmt_duration(s: f64) -> String {
    if !s.is_finite() {
        return "unbounded".into();
    }
    let s = s.round() as u64;
    let (h, m, sec) = (s / 3600, (s / 60) % 60, s % 60);
    if h > 0 {
        format!("{h} h {m:02} min {sec:02} s")
    } else {
        format!("{m} min {sec:02} s")
    }
}

/// One line for a summary: `flight time 12 min 30 s (takeoff ..., cruise ..., ...)`.
pub fn describe(t: &FlightTime) -> String {
    format!(
        "estimated flight time {} over {:.2} km at {:.1} m/s (takeoff {:.0} s, cruise {:.0} s, hover {:.0} s, return {:.0} s, landing {:.0} s{})",
        fmt_duration(t.total_s),
        t.distance_m / 1000.0,
        t.speed_m_s,
        t.takeoff_s,
        t.cruise_s,
        t.hover_s,
        t.return_s,
        t.landing_s,
        if t.implied_return { "; no land/RTL item: return and landing added" } else { "" }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{GeoPoint, MissionItem};

    #[test]
    fn distance_on_the_equator_is_the_arc() {
        let d = distance_m(0.0, 0.0, 0.0, 0.01);
        approx::assert_relative_eq!(
            d,
            EARTH_RADIUS_M * 0.01f64.to_radians(),
            max_relative = 1e-12
        );
    }

    #[test]
    fn limits_validate() {
        let ok = Limits {
            endurance_s: Some(600.0),
            max_distance_m: None,
            reserve_pct: 20.0,
        };
        assert!(ok.validate().is_ok());
        approx::assert_abs_diff_eq!(ok.usable_s().unwrap(), 480.0, epsilon = 1e-9);
        for bad in [
            Limits {
                reserve_pct: 100.0,
                ..ok
            },
            Limits {
                reserve_pct: f64::NAN,
                ..ok
            },
            Limits {
                endurance_s: Some(0.0),
                ..ok
            },
            Limits {
                max_distance_m: Some(f64::INFINITY),
                ..ok
            },
            Limits {
                endurance_s: Some(1e300 * 60.0),
                ..ok
            },
            Limits {
                max_distance_m: Some(2e9),
                ..ok
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn unlimited_loiter_is_unbounded() {
        let m = Mission {
            home: Some(GeoPoint {
                lat: 0.0,
                lon: 0.0,
                alt: 0.0,
            }),
            items: vec![
                MissionItem::nav(cmd::NAV_TAKEOFF, 3, 0.0, 0.0, 10.0),
                MissionItem::nav(cmd::NAV_LOITER_UNLIM, 3, 0.0, 0.001, 10.0),
            ],
            ..Default::default()
        };
        let t = estimate(&m, &Model::default());
        assert!(t.unbounded && t.total_s.is_infinite());
    }

    /// ArduPilot's takeoff and land at 0,0 ("here") and Mission Planner's home of 0,0 ("not
    /// set"), on a mission far from 0,0: no leg to latitude 0, longitude 0 (it was 1888 h).
    #[test]
    fn zero_zero_means_here_on_a_mission_away_from_it() {
        let mut lt = MissionItem::nav(cmd::NAV_LOITER_TIME, 3, 40.36, -105.67, 800.0);
        lt.params[0] = 60.0;
        let items = vec![
            MissionItem::nav(cmd::NAV_TAKEOFF, 3, 0.0, 0.0, 800.0),
            MissionItem::nav(cmd::NAV_WAYPOINT, 3, 40.36, -105.68, 800.0),
            lt,
            MissionItem::nav(cmd::NAV_LAND, 3, 0.0, 0.0, 0.0),
        ];
        let leg = distance_m(40.35, -105.68, 40.36, -105.68);
        let leg2 = distance_m(40.36, -105.68, 40.36, -105.67);
        for home in [(40.35, -105.68), (0.0, 0.0)] {
            let mut m = Mission {
                home: Some(GeoPoint {
                    lat: home.0,
                    lon: home.1,
                    alt: 2800.0,
                }),
                items: items.clone(),
                ..Default::default()
            };
            if home.0 == 0.0 {
                // Home not set: the vehicle launches at the first item with a position.
                m.items.remove(0);
                m.items.insert(
                    0,
                    MissionItem::nav(cmd::NAV_TAKEOFF, 3, 40.35, -105.68, 800.0),
                );
            }
            let t = estimate(&m, &Model::default());
            assert!(t.distance_m < 5_000.0, "{home:?}: {t:?}");
            // Lands where it is (the loiter's centre), then nothing added: no return leg.
            let want = leg + leg2;
            assert!(
                (t.distance_m - want).abs() < 1e-6,
                "{home:?}: {} vs {want}",
                t.distance_m
            );
            assert!(!t.implied_return, "{home:?}");
            approx::assert_abs_diff_eq!(t.hover_s, 60.0, epsilon = 1e-9);
        }
    }

    /// DO_JUMP back 20 times flies the loop 21 times (it was counted once: "fits" for a
    /// mission 20 times longer); -1 repeats forever.
    #[test]
    fn do_jump_loops_are_flown_as_many_times_as_they_repeat() {
        let jump = |target: f64, repeat: f64| MissionItem {
            command: cmd::DO_JUMP,
            frame: crate::mission::frame::MISSION,
            params: [target, repeat, 0.0, 0.0, 0.0, 0.0, 0.0],
            autocontinue: true,
        };
        let mission = |j: MissionItem| Mission {
            home: Some(GeoPoint {
                lat: 40.35,
                lon: -105.68,
                alt: 2800.0,
            }),
            items: vec![
                MissionItem::nav(cmd::NAV_TAKEOFF, 3, 40.35, -105.68, 100.0),
                MissionItem::nav(cmd::NAV_WAYPOINT, 3, 40.36, -105.68, 100.0),
                MissionItem::nav(cmd::NAV_WAYPOINT, 3, 40.36, -105.60, 100.0),
                j,
                MissionItem::nav(cmd::NAV_LAND, 3, 40.36, -105.60, 0.0),
            ],
            ..Default::default()
        };
        let up = distance_m(40.35, -105.68, 40.36, -105.68);
        let across = distance_m(40.36, -105.68, 40.36, -105.60);
        let once = estimate(&mission(jump(2.0, 0.0)), &Model::default());
        approx::assert_relative_eq!(once.distance_m, up + across, max_relative = 1e-9);
        let t = estimate(&mission(jump(2.0, 20.0)), &Model::default());
        // 20 jumps from the far end back to item 2, each flying across again.
        approx::assert_relative_eq!(
            t.distance_m,
            up + across + 20.0 * 2.0 * across,
            max_relative = 1e-9
        );
        assert!(!t.unbounded);
        let forever = estimate(&mission(jump(2.0, -1.0)), &Model::default());
        assert!(forever.unbounded && forever.total_s.is_infinite());
        // A jump to no item is not followed.
        let bad = estimate(&mission(jump(9.0, 5.0)), &Model::default());
        approx::assert_relative_eq!(bad.distance_m, up + across, max_relative = 1e-9);
    }
}
