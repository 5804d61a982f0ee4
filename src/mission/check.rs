//! Leg-by-leg terrain check of any mission (issue 4), on geographic elevation data.
//!
//! [`flown_path`] turns a [`Mission`] into the path a vehicle flies: it starts on the ground at
//! home, climbs vertically at the takeoff (or to the first item's altitude), flies straight legs
//! between the positional items with every altitude converted to AMSL (frame 0 as is; frame 3 =
//! home ground + altitude; frame 10 = ground at the item + altitude), and ends at a land item
//! (flown to at the current altitude) or with RTL (a leg back to home at the current altitude).
//! [`check`] walks every airborne leg in pieces no longer than half a DEM post spacing, takes
//! the conservative maximum ground height over each piece ([`GeoTerrain::max_along`]) against
//! the lower altitude of the piece, and reports the minimum clearance, each stretch closer than
//! the clearance (with where), stretches over voids or outside the DEM, and checkpoints the
//! path does not pass within the camera radius.
//!
//! Modelling choices (stated in every report's `notes`): legs are straight in latitude and
//! longitude with altitude varying linearly; a repeating DO_JUMP is followed once (its leg back
//! to the target is checked; repeats fly the same legs); spline waypoints are
//! checked as straight legs; the vertical climb after takeoff and the descent of a landing are
//! not counted as legs; RTL is assumed to hold the current altitude until above home.

use crate::dem::TileSet;
use crate::geodesy::LocalFrame;
use crate::mission::{cmd, frame, Mission, MissionItem};
use crate::terrain::Terrain;

/// Tolerance for altitudes rounded by file formats: a clearance counts as too small only when
/// it is below the required one by more than this (metres). Half a millimetre: above the
/// rounding of every format terraplan reads (6 decimals in `.waypoints`; an `f32` altitude
/// below 16 km rounds by at most 0.49 mm), below 1 mm, so a leg 1 mm short of the clearance is
/// refused (tests/boundary.rs). The one tolerance of the clearance rule (issue #13.5): the
/// planner judges `ground <= AL - Sd` exactly, the build accepts half of it, this check all.
pub const TOLERANCE_M: f64 = 5e-4;

/// A checkpoint counts as covered when the mission passes within the camera radius plus this
/// (metres). One centimetre: the vehicle stores every waypoint as MAVLink's integer 1e-7 degree
/// (up to 0.56 cm of rounding per axis), so a coverage judged finer than that is not one the
/// flown mission can keep; and the planner's coverage test (its local frame, spline samples) and
/// this one (the check's frame, straight lat/lon legs) differ by about a millimetre at exactly
/// Rc, which refused a plan at 150.001 m against Rc 150 (BENCHMARKS.md, S16E166-100 seed 2).
/// Clearance keeps [`TOLERANCE_M`]: coverage is about the picture, clearance about the vehicle.
pub const COVER_TOLERANCE_M: f64 = 0.01;

/// Elevation data addressed by latitude/longitude, as the check needs it.
pub trait GeoTerrain {
    /// Ground elevation, metres AMSL; `None` over voids and outside the coverage.
    fn elevation(&self, lat: f64, lon: f64) -> Option<f64>;
    /// Conservative maximum elevation along the straight segment `a -> b` (`(lat, lon)`);
    /// `None` when any part is void or outside the coverage.
    fn max_along(&self, a: (f64, f64), b: (f64, f64)) -> Option<f64>;
    /// True when `(lat, lon)` is inside the coverage (void or not).
    fn covers(&self, lat: f64, lon: f64) -> bool;
    /// Typical post spacing, metres.
    fn cell_m(&self) -> f64;
}

impl GeoTerrain for TileSet {
    fn elevation(&self, lat: f64, lon: f64) -> Option<f64> {
        TileSet::elevation(self, lat, lon)
    }
    fn max_along(&self, a: (f64, f64), b: (f64, f64)) -> Option<f64> {
        TileSet::max_along(self, a, b)
    }
    fn covers(&self, lat: f64, lon: f64) -> bool {
        self.extent().contains(lat, lon)
    }
    fn cell_m(&self) -> f64 {
        self.resolution_deg() * 111_320.0
    }
}

/// A local [`Terrain`] seen through its [`LocalFrame`] as [`GeoTerrain`] (used by `plan` to
/// check the mission it built against the very terrain it planned on).
pub struct LocalGeo<'a> {
    /// The ground in local metres.
    pub terrain: &'a dyn Terrain,
    /// The frame of the local metres.
    pub frame: &'a LocalFrame,
}

impl GeoTerrain for LocalGeo<'_> {
    fn elevation(&self, lat: f64, lon: f64) -> Option<f64> {
        let p = self.frame.to_local(lat, lon);
        self.terrain.height(p[0], p[1])
    }
    fn max_along(&self, a: (f64, f64), b: (f64, f64)) -> Option<f64> {
        let pa = self.frame.to_local(a.0, a.1);
        let pb = self.frame.to_local(b.0, b.1);
        self.terrain.max_height_on_segment(pa, pb)
    }
    fn covers(&self, lat: f64, lon: f64) -> bool {
        let p = self.frame.to_local(lat, lon);
        self.terrain.bounds().contains(p[0], p[1])
    }
    fn cell_m(&self) -> f64 {
        self.terrain.cell_size()
    }
}

/// Errors that stop the check (the mission cannot be interpreted).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckError {
    /// An item cannot be flown as written (bad frame, NaN altitude, ...).
    #[error("item {item}: {reason}")]
    Item {
        /// 1-based item number (as in QGC and .waypoints, home = 0).
        item: usize,
        /// What is wrong.
        reason: String,
    },
    /// The mission as a whole cannot be checked.
    #[error("{0}")]
    Mission(String),
    /// The options are invalid.
    #[error("{0}")]
    Options(String),
}

/// A point of the flown path.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlownPoint {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Altitude, metres AMSL.
    pub alt: f64,
    /// 1-based mission item number, `None` for home.
    pub item: Option<usize>,
    /// What this point is, for reports ("home", "item 3 NAV_WAYPOINT", ...).
    pub label: String,
    /// True when the leg arriving here is a vertical takeoff climb (not checked).
    pub takeoff_climb: bool,
}

fn cmd_name(c: u16) -> String {
    cmd::label(c)
}

/// True when an item's lat/lon mean "here" (0,0 as ArduPilot writes for takeoff; an unset
/// latitude or longitude is refused by [`flown_path`] before this is asked).
fn no_position(it: &MissionItem) -> bool {
    crate::mission::means_here(it.lat(), it.lon())
}

/// Convert an item's altitude to AMSL at `(lat, lon)`.
fn item_amsl(
    it: &MissionItem,
    n: usize,
    lat: f64,
    lon: f64,
    home_alt: Option<f64>,
    dem: &dyn GeoTerrain,
) -> Result<f64, CheckError> {
    let alt = it.alt();
    if !alt.is_finite() {
        return Err(CheckError::Item {
            item: n,
            reason: format!(
                "{} has no altitude (param7 is unset; QGroundControl leaves it unset for \
                 'calculated above terrain' items until it has terrain data: open and save the \
                 plan in QGroundControl, or give the altitude)",
                cmd_name(it.command)
            ),
        });
    }
    match frame::normalise(it.frame) {
        frame::GLOBAL => Ok(alt),
        frame::GLOBAL_RELATIVE_ALT => home_alt.map(|h| h + alt).ok_or_else(|| CheckError::Item {
            item: n,
            reason: "altitude is relative to home (frame 3) but the mission has no home and the \
                     DEM has no height there"
                .into(),
        }),
        // Without a ground height the AMSL altitude is unknown: NaN, reported as missing data.
        frame::GLOBAL_TERRAIN_ALT => Ok(dem.elevation(lat, lon).map_or(f64::NAN, |g| g + alt)),
        f => Err(CheckError::Item {
            item: n,
            reason: format!(
                "{} uses MAV_FRAME {f}, which terraplan cannot place (supported: 0/5 AMSL, 3/6 \
                 relative to home, 10/11 above terrain)",
                cmd_name(it.command)
            ),
        }),
    }
}

/// The path a vehicle flies for `mission`, with every altitude AMSL. Notes about modelling
/// choices that applied are pushed to `notes`.
pub fn flown_path(
    mission: &Mission,
    dem: &dyn GeoTerrain,
    notes: &mut Vec<String>,
) -> Result<Vec<FlownPoint>, CheckError> {
    // Values first: an unset or out-of-range position is an error, never a 0 m leg (issue 14).
    // An unset altitude is reported below with what to do about it.
    if let Some(h) = mission.home {
        if !(h.lat.is_finite() && h.lon.is_finite()) {
            return Err(CheckError::Mission(format!(
                "the home position ({}, {}) has no latitude/longitude",
                h.lat, h.lon
            )));
        }
    }
    for (idx, it) in mission.items.iter().enumerate() {
        if cmd::has_position(it.command) {
            crate::mission::validate::check_item(
                it,
                crate::mission::validate::AltitudePolicy::UnsetAllowed,
            )
            .map_err(|e| CheckError::Item {
                item: idx + 1,
                reason: format!("{}: {e}", cmd_name(it.command)),
            })?;
        }
    }
    // Home: position from the file; altitude from the DEM (where the vehicle arms), else the file.
    // A home of 0,0 is "not set" (ArduPilot and Mission Planner write it so): then assume the
    // vehicle arms at the first item with a position, as it would when launched there.
    let home = match mission
        .home
        .filter(|h| !crate::mission::means_here(h.lat, h.lon))
    {
        Some(h) => Some(h),
        None => {
            let first = mission.items.iter().enumerate().find(|(_, it)| {
                it.is_positional() && !no_position(it) && it.command != cmd::NAV_RETURN_TO_LAUNCH
            });
            first.map(|(k, it)| {
                notes.push(format!(
                    "the file sets no home: assuming the vehicle arms at item {}'s position",
                    k + 1
                ));
                crate::mission::GeoPoint {
                    lat: it.lat(),
                    lon: it.lon(),
                    alt: f64::NAN,
                }
            })
        }
    };
    let home_alt = match home {
        Some(h) => match dem.elevation(h.lat, h.lon) {
            Some(g) => {
                if h.alt.is_finite() && (h.alt - g).abs() > 5.0 {
                    notes.push(format!(
                        "the file's home altitude {:.1} m differs from the DEM ground {g:.1} m at \
                         home; relative altitudes use the DEM ground",
                        h.alt
                    ));
                }
                Some(g)
            }
            None => {
                notes.push("the DEM has no height at home; using the file's home altitude".into());
                h.alt.is_finite().then_some(h.alt)
            }
        },
        None => None,
    };

    if mission.vehicle == crate::mission::Vehicle::Plane {
        notes.push(
            "fixed wing: the legs start from the top of a vertical climb at home; the real \
             climb runs ahead on the take-off heading, checked on every heading below"
                .into(),
        );
    }
    let mut pts: Vec<FlownPoint> = Vec::new();
    let mut on_ground = true;
    if let (Some(h), Some(ha)) = (home, home_alt) {
        pts.push(FlownPoint {
            lat: h.lat,
            lon: h.lon,
            alt: ha,
            item: None,
            label: "home (ground)".into(),
            takeoff_climb: false,
        });
    } else if home.is_none() {
        notes.push(
            "the mission has no home position: legs from and back to home are not checked".into(),
        );
    }

    if mission.items.iter().any(|it| {
        matches!(
            it.command,
            cmd::NAV_LOITER_UNLIM
                | cmd::NAV_LOITER_TURNS
                | cmd::NAV_LOITER_TIME
                | cmd::NAV_LOITER_TO_ALT
        )
    }) {
        notes.push(
            "loiter items are checked at their centre; the circle flown around it is not".into(),
        );
    }
    let mut saw_spline = false;
    // A DO_JUMP that repeats is followed once: its leg back to the target is flown (and was
    // not checked before), and every later repeat flies the same legs again.
    let count = mission.items.len();
    let mut jumped = vec![false; count];
    let mut next = 0usize;
    while next < count {
        let idx = next;
        next += 1;
        let it = &mission.items[idx];
        let n = idx + 1;
        let c = it.command;
        if c == cmd::DO_JUMP {
            let (target, repeat) = (it.params[0], it.params[1]);
            match it.jump_target(count) {
                None => notes.push(format!(
                    "item {n}: DO_JUMP to {target}, which is no item: not followed"
                )),
                Some(to) if repeat != 0.0 && !jumped[idx] => {
                    jumped[idx] = true;
                    next = to;
                    notes.push(format!(
                        "item {n}: DO_JUMP to item {target} followed once (its leg back is \
                         checked; each repeat flies the same legs)"
                    ));
                }
                Some(_) => {}
            }
            continue;
        }
        if c == cmd::NAV_RETURN_TO_LAUNCH {
            match (pts.last().cloned(), home) {
                (Some(last), Some(h)) if !on_ground => {
                    pts.push(FlownPoint {
                        lat: h.lat,
                        lon: h.lon,
                        alt: last.alt,
                        item: Some(n),
                        label: format!("item {n} RTL: home at the current altitude"),
                        takeoff_climb: false,
                    });
                }
                (_, None) => notes.push(format!(
                    "item {n}: RTL without a known home; the return leg is not checked"
                )),
                _ => {}
            }
            return finish(pts, notes, saw_spline);
        }
        if !in_dialect(c) {
            notes.push(format!(
                "item {n}: MAV_CMD {c} is not in the MAVLink ardupilotmega dialect (kept \
                 verbatim from the file or vehicle); skipped: if it moves the vehicle, that \
                 leg is not checked"
            ));
            continue;
        }
        if !cmd::has_position(c)
            || c == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            || c == cmd::NAV_RALLY_POINT
        {
            continue;
        }
        let here = pts.last().cloned();
        let (lat, lon) = if no_position(it) {
            match &here {
                Some(p) => (p.lat, p.lon),
                None => {
                    return Err(CheckError::Item {
                        item: n,
                        reason: format!(
                            "{} has no position and there is no home or earlier position",
                            cmd_name(c)
                        ),
                    })
                }
            }
        } else {
            (it.lat(), it.lon())
        };
        if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
            return Err(CheckError::Item {
                item: n,
                reason: format!("latitude/longitude ({lat}, {lon}) out of range"),
            });
        }
        if c == cmd::NAV_SPLINE_WAYPOINT {
            saw_spline = true;
        }
        let is_land = c == cmd::NAV_LAND || c == cmd::NAV_VTOL_LAND;
        let is_takeoff = c == cmd::NAV_TAKEOFF || c == cmd::NAV_VTOL_TAKEOFF;
        if is_land {
            if let Some(p) = here {
                if !on_ground {
                    pts.push(FlownPoint {
                        lat,
                        lon,
                        alt: p.alt,
                        item: Some(n),
                        label: format!(
                            "item {n} {} (approach at the current altitude)",
                            cmd_name(c)
                        ),
                        takeoff_climb: false,
                    });
                }
            }
            return finish(pts, notes, saw_spline);
        }
        let alt = item_amsl(it, n, lat, lon, home_alt, dem)?;
        if is_takeoff || on_ground {
            // Vertical climb where the vehicle stands (takeoff position ignored, as copters do).
            let (clat, clon) = match &here {
                Some(p) => (p.lat, p.lon),
                None => (lat, lon),
            };
            pts.push(FlownPoint {
                lat: clat,
                lon: clon,
                alt,
                item: Some(n),
                label: if is_takeoff {
                    format!("item {n} {} (climb)", cmd_name(c))
                } else {
                    format!("climb at home to item {n}'s altitude")
                },
                takeoff_climb: on_ground,
            });
            on_ground = false;
            if is_takeoff {
                continue;
            }
        }
        pts.push(FlownPoint {
            lat,
            lon,
            alt,
            item: Some(n),
            label: format!("item {n} {}", cmd_name(c)),
            takeoff_climb: false,
        });
    }
    notes.push(
        "the mission ends without LAND or RTL: the vehicle holds at its last position".into(),
    );
    finish(pts, notes, saw_spline)
}

fn finish(
    pts: Vec<FlownPoint>,
    notes: &mut Vec<String>,
    saw_spline: bool,
) -> Result<Vec<FlownPoint>, CheckError> {
    if saw_spline {
        notes.push(
            "spline waypoints are checked as straight legs; the curve the autopilot flies can \
             deviate from them"
                .into(),
        );
    }
    if pts.len() < 2 {
        return Err(CheckError::Mission(
            "the mission has no leg to fly (fewer than two positions)".into(),
        ));
    }
    Ok(pts)
}

/// Where on a leg something is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Where {
    /// Latitude, degrees (the highest ground of the piece of the leg judged here).
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Distance along the leg from its start, metres.
    pub along_m: f64,
    /// Conservative ground height there, metres AMSL.
    pub terrain_m: f64,
    /// Flight altitude there (lower end of the piece), metres AMSL.
    pub altitude_m: f64,
    /// `altitude_m - terrain_m`.
    pub clearance_m: f64,
}

/// One leg of the flown path.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LegReport {
    /// 1-based leg number.
    pub leg: usize,
    /// The point the leg starts at.
    pub from: FlownPoint,
    /// The point the leg ends at.
    pub to: FlownPoint,
    /// Horizontal length, metres.
    pub length_m: f64,
    /// The point of least clearance (`None` when the whole leg lacks data, or not checked).
    pub worst: Option<Where>,
    /// False for the takeoff climb (not checked).
    pub checked: bool,
}

/// A stretch of a leg closer to the terrain than the required clearance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Violation {
    /// 1-based leg number.
    pub leg: usize,
    /// Start label -> end label of the leg.
    pub between: String,
    /// Start of the stretch along the leg, metres.
    pub from_along_m: f64,
    /// End of the stretch along the leg, metres.
    pub to_along_m: f64,
    /// The worst point of the stretch.
    pub worst: Where,
    /// How much higher the stretch must be flown to keep the clearance, metres.
    pub raise_by_m: f64,
}

/// A stretch of a leg where the DEM has no data.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NoData {
    /// 1-based leg number.
    pub leg: usize,
    /// Start label -> end label of the leg.
    pub between: String,
    /// `"void"` (inside the DEM, no data), `"outside DEM"`, or `"no ground height for a
    /// terrain-relative altitude"` (a frame-10 item where the DEM has no height).
    pub kind: String,
    /// Start of the stretch along the leg, metres.
    pub from_along_m: f64,
    /// End of the stretch along the leg, metres.
    pub to_along_m: f64,
    /// Latitude of the stretch's start.
    pub lat: f64,
    /// Longitude of the stretch's start.
    pub lon: f64,
}

/// A checkpoint and how close the flown path comes to it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CheckpointReport {
    /// Name.
    pub name: String,
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Horizontal distance of closest approach, metres.
    pub closest_m: f64,
    /// The leg of the closest approach.
    pub leg: usize,
    /// `closest_m <= radius`.
    pub covered: bool,
}

/// Options of [`check`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CheckOptions {
    /// Required clearance above terrain, metres.
    pub clearance: f64,
    /// Checkpoints `(name, lat, lon)` the path must pass within `radius`.
    pub checkpoints: Vec<(String, f64, f64)>,
    /// Camera radius, metres (needed with checkpoints).
    pub radius: Option<f64>,
}

/// The result of a check.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CheckReport {
    /// Required clearance, metres.
    pub clearance_required_m: f64,
    /// Camera radius, metres.
    pub radius_m: Option<f64>,
    /// No leg closer than the clearance and none over missing data.
    pub safe: bool,
    /// Every checkpoint passed within the radius (true without checkpoints).
    pub covered: bool,
    /// The least clearance over all checked legs.
    pub min_clearance: Option<Where>,
    /// The leg of the least clearance.
    pub min_clearance_leg: Option<usize>,
    /// Every leg.
    pub legs: Vec<LegReport>,
    /// Stretches closer than the clearance.
    pub violations: Vec<Violation>,
    /// Stretches without DEM data.
    pub no_data: Vec<NoData>,
    /// Checkpoint coverage.
    pub checkpoints: Vec<CheckpointReport>,
    /// Modelling notes that applied to this mission.
    pub notes: Vec<String>,
}

impl CheckReport {
    /// True when the mission is safe and covers every checkpoint.
    pub fn ok(&self) -> bool {
        self.safe && self.covered
    }
}

/// A plane's climb-out from home (the ground point first in `pts`) to the takeoff's altitude,
/// on every heading ([`crate::mission::build::climb_out_on`]), as a note for the pilot; the
/// pitch is the NAV_TAKEOFF's param1 (15 deg when unset).
fn plane_climb_out(
    mission: &Mission,
    dem: &dyn GeoTerrain,
    pts: &[FlownPoint],
    sd: f64,
    step: f64,
) -> Vec<String> {
    let (Some(home), Some(top)) = (
        pts.first().filter(|p| p.item.is_none()),
        pts.iter().find(|p| p.takeoff_climb),
    ) else {
        return Vec::new();
    };
    let takeoff = mission
        .items
        .iter()
        .find(|it| it.command == cmd::NAV_TAKEOFF);
    let mut notes = Vec::new();
    let pitch = match takeoff.map(|it| it.params[0]) {
        Some(p) if p.is_finite() && p > 0.0 && p < 90.0 => p,
        _ => {
            notes.push("the takeoff sets no pitch: the climb-out is checked at 15 deg".into());
            15.0
        }
    };
    let frame = LocalFrame::new(home.lat, home.lon);
    let c = crate::mission::build::climb_out_on(
        |p| {
            let (lat, lon) = frame.to_geo(p);
            dem.elevation(lat, lon)
        },
        step,
        &crate::mission::build::Climb {
            home: [0.0, 0.0],
            home_ground: home.alt,
            alt: top.alt,
            pitch_deg: pitch,
            clearance: sd,
        },
    );
    notes.push(c.describe());
    notes
}

/// Horizontal leg geometry in a local frame at the leg's start.
fn leg_len(a: &FlownPoint, b: &FlownPoint) -> f64 {
    let f = LocalFrame::new(a.lat, a.lon);
    let p = f.to_local(b.lat, b.lon);
    (p[0] * p[0] + p[1] * p[1]).sqrt()
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + t * (b - a)
}

/// Check `mission` against `dem`.
pub fn check(
    mission: &Mission,
    dem: &dyn GeoTerrain,
    opts: &CheckOptions,
) -> Result<CheckReport, CheckError> {
    if !(opts.clearance.is_finite() && opts.clearance >= 0.0) {
        return Err(CheckError::Options(format!(
            "the clearance must be a finite number >= 0, got {}",
            opts.clearance
        )));
    }
    if !opts.checkpoints.is_empty() {
        match opts.radius {
            Some(r) if r.is_finite() && r > 0.0 => {}
            other => {
                return Err(CheckError::Options(format!(
                    "checkpoints need a camera radius > 0 (--radius), got {other:?}"
                )))
            }
        }
    }
    let mut notes = Vec::new();
    let pts = flown_path(mission, dem, &mut notes)?;
    let sd = opts.clearance;
    let step = (dem.cell_m() * 0.5).max(0.01);
    if mission.vehicle == crate::mission::Vehicle::Plane {
        notes.extend(plane_climb_out(mission, dem, &pts, sd, step));
    }

    let mut legs = Vec::new();
    let mut violations = Vec::new();
    let mut no_data = Vec::new();
    let mut min_clearance: Option<(Where, usize)> = None;

    for (k, w) in pts.windows(2).enumerate() {
        let (a, b) = (&w[0], &w[1]);
        let leg = k + 1;
        let len = leg_len(a, b);
        let between = format!("{} -> {}", a.label, b.label);
        if b.takeoff_climb {
            legs.push(LegReport {
                leg,
                from: a.clone(),
                to: b.clone(),
                length_m: len,
                worst: None,
                checked: false,
            });
            continue;
        }
        if !(a.alt.is_finite() && b.alt.is_finite()) {
            no_data.push(NoData {
                leg,
                between: between.clone(),
                kind: "no ground height for a terrain-relative altitude".into(),
                from_along_m: 0.0,
                to_along_m: len,
                lat: a.lat,
                lon: a.lon,
            });
            legs.push(LegReport {
                leg,
                from: a.clone(),
                to: b.clone(),
                length_m: len,
                worst: None,
                checked: true,
            });
            continue;
        }
        let n = ((len / step).ceil() as usize).clamp(1, 50_000);
        let mut worst: Option<Where> = None;
        let mut worst_e = f64::NEG_INFINITY;
        let mut viol: Option<Violation> = None;
        let mut viol_e = f64::NEG_INFINITY;
        let mut gap: Option<NoData> = None;
        for i in 0..n {
            let t0 = i as f64 / n as f64;
            let t1 = (i + 1) as f64 / n as f64;
            let p0 = (lerp(a.lat, b.lat, t0), lerp(a.lon, b.lon, t0));
            let p1 = (lerp(a.lat, b.lat, t1), lerp(a.lon, b.lon, t1));
            let tm = 0.5 * (t0 + t1);
            let mid = (lerp(a.lat, b.lat, tm), lerp(a.lon, b.lon, tm));
            let low = lerp(a.alt, b.alt, t0).min(lerp(a.alt, b.alt, t1));
            let Some(h) = dem.max_along(p0, p1) else {
                if let Some(v) = viol.take() {
                    violations.push(v);
                }
                let kind = if dem.covers(p0.0, p0.1) && dem.covers(p1.0, p1.1) {
                    "void"
                } else {
                    "outside DEM"
                };
                match &mut gap {
                    Some(g) if g.kind == kind => g.to_along_m = t1 * len,
                    _ => {
                        if let Some(g) = gap.take() {
                            no_data.push(g);
                        }
                        gap = Some(NoData {
                            leg,
                            between: between.clone(),
                            kind: kind.into(),
                            from_along_m: t0 * len,
                            to_along_m: t1 * len,
                            lat: p0.0,
                            lon: p0.1,
                        });
                    }
                }
                continue;
            };
            if let Some(g) = gap.take() {
                no_data.push(g);
            }
            let mut here = Where {
                lat: mid.0,
                lon: mid.1,
                along_m: tm * len,
                terrain_m: h,
                altitude_m: low,
                clearance_m: low - h,
            };
            let notable = here.clearance_m < sd - TOLERANCE_M
                || worst
                    .as_ref()
                    .is_none_or(|w| here.clearance_m <= w.clearance_m + 1e-6);
            let mut here_e = f64::NEG_INFINITY;
            if notable {
                // Place it at the highest ground of the piece (the clearance stays the
                // conservative one of the whole piece).
                let mut best = (f64::NEG_INFINITY, tm);
                for k in 0..=8 {
                    let t = t0 + (t1 - t0) * k as f64 / 8.0;
                    if let Some(e) = dem.elevation(lerp(a.lat, b.lat, t), lerp(a.lon, b.lon, t)) {
                        if e > best.0 {
                            best = (e, t);
                        }
                    }
                }
                here.lat = lerp(a.lat, b.lat, best.1);
                here.lon = lerp(a.lon, b.lon, best.1);
                here.along_m = best.1 * len;
                here_e = best.0;
            }
            // Worse clearance wins; on a tie (several pieces touch the same highest post) the
            // piece whose own ground is highest, so the place named is the obstacle itself.
            let beats = |w: &Where, w_e: f64| {
                here.clearance_m < w.clearance_m - 1e-6
                    || ((here.clearance_m - w.clearance_m).abs() <= 1e-6 && here_e > w_e)
            };
            if worst.as_ref().is_none_or(|w| beats(w, worst_e)) {
                worst = Some(here.clone());
                worst_e = here_e;
            }
            if here.clearance_m < sd - TOLERANCE_M {
                match &mut viol {
                    Some(v) => {
                        v.to_along_m = t1 * len;
                        if beats(&v.worst, viol_e) {
                            v.raise_by_m = sd - here.clearance_m;
                            v.worst = here;
                            viol_e = here_e;
                        }
                    }
                    None => {
                        viol_e = here_e;
                        viol = Some(Violation {
                            leg,
                            between: between.clone(),
                            from_along_m: t0 * len,
                            to_along_m: t1 * len,
                            raise_by_m: sd - here.clearance_m,
                            worst: here,
                        })
                    }
                }
            } else if let Some(v) = viol.take() {
                violations.push(v);
            }
        }
        if let Some(v) = viol.take() {
            violations.push(v);
        }
        if let Some(g) = gap.take() {
            no_data.push(g);
        }
        if let Some(w) = &worst {
            if min_clearance
                .as_ref()
                .is_none_or(|(m, _)| w.clearance_m < m.clearance_m)
            {
                min_clearance = Some((w.clone(), leg));
            }
        }
        legs.push(LegReport {
            leg,
            from: a.clone(),
            to: b.clone(),
            length_m: len,
            worst,
            checked: true,
        });
    }

    // Checkpoint coverage: closest horizontal approach of the airborne legs.
    let mut cps = Vec::new();
    for (name, lat, lon) in &opts.checkpoints {
        let f = LocalFrame::new(*lat, *lon);
        let mut best = (f64::INFINITY, 0usize);
        for (k, w) in pts.windows(2).enumerate() {
            let pa = f.to_local(w[0].lat, w[0].lon);
            let pb = f.to_local(w[1].lat, w[1].lon);
            let d = crate::mission::build::point_segment_distance([0.0, 0.0], pa, pb);
            if d < best.0 {
                best = (d, k + 1);
            }
        }
        let r = opts.radius.unwrap_or(0.0);
        cps.push(CheckpointReport {
            name: name.clone(),
            lat: *lat,
            lon: *lon,
            closest_m: best.0,
            leg: best.1,
            covered: best.0 <= r + COVER_TOLERANCE_M,
        });
    }

    notes.push(
        "legs are straight in latitude/longitude with linearly varying altitude; the takeoff \
         climb and landing descent are not legs; RTL holds the current altitude back to home"
            .into(),
    );
    let safe = violations.is_empty() && no_data.is_empty();
    let covered = cps.iter().all(|c| c.covered);
    let (min_clearance, min_clearance_leg) = match min_clearance {
        Some((w, l)) => (Some(w), Some(l)),
        None => (None, None),
    };
    Ok(CheckReport {
        clearance_required_m: sd,
        radius_m: opts.radius,
        safe,
        covered,
        min_clearance,
        min_clearance_leg,
        legs,
        violations,
        no_data,
        checkpoints: cps,
        notes,
    })
}

/// `v` with the fewest decimals (1 to 3) that keep the printed `v` on the same side of the
/// printed `limit` as the comparison that judged it (`bad`: `v` failed the limit, `below`:
/// failing means being below it), so a report never says "49.96 m" is "50.0 m, need 50.0 m".
/// With 3 decimals the numbers differ whenever they differ by more than [`TOLERANCE_M`].
pub fn shown(v: f64, limit: f64, bad: bool, below: bool) -> String {
    for d in 1..=3 {
        let (sv, sl) = (format!("{v:.d$}"), format!("{limit:.d$}"));
        let (pv, pl) = (sv.parse::<f64>(), sl.parse::<f64>());
        let fails_as_printed = match (pv, pl) {
            (Ok(a), Ok(b)) if below => a < b,
            (Ok(a), Ok(b)) => a > b,
            _ => bad,
        };
        if fails_as_printed == bad {
            return sv;
        }
    }
    format!("{v:.3}")
}

/// A height to add, rounded up (so raising by the printed amount is enough) and never shown as 0.
fn rounded_up(v: f64) -> String {
    if v >= 0.1 {
        format!("{:.1}", (v * 10.0 - 1e-9).ceil() / 10.0)
    } else {
        format!("{:.3}", (v * 1000.0 - 1e-9).ceil().max(1.0) / 1000.0)
    }
}

/// A required value as given: one decimal when that is exact, else as many as it has.
fn exact(v: f64) -> String {
    let one = format!("{v:.1}");
    if one.parse::<f64>() == Ok(v) {
        one
    } else {
        format!("{v}")
    }
}

/// The human-readable report: verdict first, then what to fix and where.
pub fn render_text(r: &CheckReport, mission_name: &str) -> String {
    render_text_with(r, mission_name, true)
}

/// [`render_text`], with the per-leg table only when `legs` (`check DIR` prints each mission's
/// verdict, least clearance, violations, gaps and coverage, not its legs).
pub fn render_text_with(r: &CheckReport, mission_name: &str, legs: bool) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let need = r.clearance_required_m;
    let clear = |c: f64| shown(c, need, c < need - TOLERANCE_M, true);
    let verdict = match (r.safe, r.covered) {
        (true, true) => "SAFE",
        (true, false) => "SAFE BUT INCOMPLETE",
        _ => "UNSAFE",
    };
    let _ = writeln!(
        s,
        "{mission_name}: {verdict} ({} legs, required clearance {} m)",
        r.legs.len(),
        exact(need)
    );
    if let (Some(w), Some(l)) = (&r.min_clearance, r.min_clearance_leg) {
        let _ = writeln!(
            s,
            "minimum clearance {} m on leg {l} at ({:.6}, {:.6}), {:.0} m along: terrain {:.1} m, altitude {:.1} m AMSL",
            clear(w.clearance_m), w.lat, w.lon, w.along_m, w.terrain_m, w.altitude_m
        );
    }
    if !r.violations.is_empty() {
        let _ = writeln!(
            s,
            "\n{} stretch(es) closer than {} m:",
            r.violations.len(),
            exact(need)
        );
        for v in &r.violations {
            let _ = writeln!(
                s,
                "  leg {} ({}): {:.0}-{:.0} m along, worst at ({:.6}, {:.6}) {:.0} m along: terrain {:.1} m, altitude {:.1} m, clearance {} m -> raise by at least {} m",
                v.leg,
                v.between,
                v.from_along_m,
                v.to_along_m,
                v.worst.lat,
                v.worst.lon,
                v.worst.along_m,
                v.worst.terrain_m,
                v.worst.altitude_m,
                clear(v.worst.clearance_m),
                rounded_up(v.raise_by_m)
            );
        }
    }
    if !r.no_data.is_empty() {
        let _ = writeln!(
            s,
            "\n{} stretch(es) without elevation data (cannot be judged safe):",
            r.no_data.len()
        );
        for g in &r.no_data {
            let _ = writeln!(
                s,
                "  leg {} ({}): {} from {:.0} to {:.0} m along, starting at ({:.6}, {:.6})",
                g.leg, g.between, g.kind, g.from_along_m, g.to_along_m, g.lat, g.lon
            );
        }
    }
    if !r.checkpoints.is_empty() {
        let missed: Vec<_> = r.checkpoints.iter().filter(|c| !c.covered).collect();
        let _ = writeln!(
            s,
            "\ncheckpoints: {} of {} within {} m",
            r.checkpoints.len() - missed.len(),
            r.checkpoints.len(),
            exact(r.radius_m.unwrap_or(0.0))
        );
        for c in missed {
            let _ = writeln!(
                s,
                "  NOT COVERED {} ({:.6}, {:.6}): closest approach {} m on leg {}",
                c.name,
                c.lat,
                c.lon,
                shown(c.closest_m, r.radius_m.unwrap_or(0.0), true, false),
                c.leg
            );
        }
    }
    if !legs {
        return s;
    }
    let _ = writeln!(s, "\nlegs:");
    for l in &r.legs {
        match (&l.worst, l.checked) {
            (_, false) => {
                let _ = writeln!(
                    s,
                    "  {:>3} {} -> {}: takeoff climb (not checked)",
                    l.leg, l.from.label, l.to.label
                );
            }
            (Some(w), true) => {
                let flag = if w.clearance_m < r.clearance_required_m - TOLERANCE_M {
                    "  <-- TOO LOW"
                } else {
                    ""
                };
                let _ = writeln!(
                    s,
                    "  {:>3} {} -> {}: {:.0} m, {:.1}->{:.1} m AMSL, min clearance {} m{flag}",
                    l.leg,
                    l.from.label,
                    l.to.label,
                    l.length_m,
                    l.from.alt,
                    l.to.alt,
                    clear(w.clearance_m)
                );
            }
            (None, true) => {
                let _ = writeln!(
                    s,
                    "  {:>3} {} -> {}: {:.0} m, no elevation data",
                    l.leg, l.from.label, l.to.label, l.length_m
                );
            }
        }
    }
    if !r.notes.is_empty() {
        let _ = writeln!(s, "\nnotes:");
        for n in &r.notes {
            let _ = writeln!(s, "  - {n}");
        }
    }
    s
}

/// True when `command` is a MAV_CMD of the MAVLink ardupilotmega dialect (which includes
/// common); others are kept verbatim in files but cannot be interpreted.
pub fn in_dialect(command: u16) -> bool {
    use num_traits::FromPrimitive;
    mavlink::dialects::ardupilotmega::MavCmd::from_u16(command).is_some()
}

#[cfg(test)]
mod tests {
    use super::{exact, rounded_up, shown};

    #[test]
    fn printed_numbers_agree_with_the_comparison() {
        assert_eq!(shown(49.96, 50.0, true, true), "49.96");
        assert_eq!(shown(49.998, 50.0, true, true), "49.998");
        assert_eq!(shown(49.9995, 50.0, false, true), "50.0");
        assert_eq!(shown(62.34, 50.0, false, true), "62.3");
        assert_eq!(shown(250.04, 250.0, true, false), "250.04");
        assert_eq!(rounded_up(0.04), "0.040");
        assert_eq!(rounded_up(0.0004), "0.001");
        assert_eq!(rounded_up(3.21), "3.3");
        assert_eq!(rounded_up(3.2), "3.2");
        assert_eq!(exact(50.0), "50.0");
        assert_eq!(exact(50.04), "50.04");
    }
}
