//! Flight options shared by `plan` (home, vehicle, altitude frame) and the step that turns a
//! planned route into mission files and pictures (flyable-mission work, issue 4).

use std::path::Path;

use anyhow::anyhow;
use clap::{Args, ValueEnum};

use crate::error::{Exit, Failure};
use crate::mission::build::{self, AltFrame, BuildError, BuildOptions, Built, EndAction};
use crate::mission::check::{self, CheckOptions, LocalGeo};
use crate::mission::{Firmware, Mission, PlannedRoute, Vehicle};
use crate::render;

/// `--vehicle`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VehicleArg {
    /// Multicopter: NAV_TAKEOFF straight up, land at home by default.
    Copter,
    /// Fixed wing: NAV_TAKEOFF with a pitch, RTL by default.
    Plane,
}

/// `--firmware`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FirmwareArg {
    /// PX4.
    Px4,
    /// ArduPilot.
    Ardupilot,
    /// Generic MAVLink.
    Generic,
}

/// `--frame`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FrameArg {
    /// Altitudes AMSL (MAV_FRAME_GLOBAL, 0).
    Amsl,
    /// Altitudes above home (frame 3), from the DEM height at home.
    Relative,
    /// Altitudes above terrain (frame 10, ArduPilot only).
    Terrain,
}

/// `--end`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EndArg {
    /// Land at home.
    Land,
    /// Return to launch.
    Rtl,
}

/// Options for the flyable mission written by `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct FlightOpts {
    /// Launch point LAT,LON (degrees); default: the first checkpoint of the tour.
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub home: Option<String>,
    /// Vehicle type.
    #[arg(long, value_enum)]
    pub vehicle: Option<VehicleArg>,
    /// Target autopilot firmware.
    #[arg(long, value_enum)]
    pub firmware: Option<FirmwareArg>,
    /// Altitude frame of the mission items.
    #[arg(long, value_enum)]
    pub frame: Option<FrameArg>,
    /// Largest horizontal deviation of the straight legs from the spline, metres [default: 20].
    #[arg(long, value_name = "M")]
    pub max_deviation: Option<f64>,
    /// Terrain-following: fly this many metres above the terrain (>= clearance), capped by the
    /// flight altitude.
    #[arg(long, value_name = "AGL")]
    pub terrain_follow: Option<f64>,
    /// Largest climb/descent rate in terrain-following mode, m/s [default: 3].
    #[arg(long, value_name = "M/S")]
    pub climb_rate: Option<f64>,
    /// Use MAV_CMD_NAV_SPLINE_WAYPOINT (ArduPilot copter). Not implemented yet: refused.
    #[arg(long)]
    pub spline_waypoints: bool,
    /// What to do after the waypoint back above home [default: land for copter, rtl for plane].
    #[arg(long, value_enum)]
    pub end: Option<EndArg>,
    /// Cruise speed, m/s [default: 15].
    #[arg(long, value_name = "M/S")]
    pub cruise_speed: Option<f64>,
    /// Hover speed, m/s [default: 5].
    #[arg(long, value_name = "M/S")]
    pub hover_speed: Option<f64>,
    /// A plane's take-off pitch, degrees (NAV_TAKEOFF param1; the climb-out is checked on
    /// every heading at it) [default: 15].
    #[arg(long, value_name = "DEG")]
    pub takeoff_pitch: Option<f64>,
}

/// Parse `LAT,LON`.
fn parse_home(s: &str) -> Result<(f64, f64), Failure> {
    let bad = || {
        Failure::new(
            Exit::Usage,
            anyhow!("--home {s:?}: expected LAT,LON in degrees"),
        )
    };
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let lat: f64 = a.trim().parse().map_err(|_| bad())?;
    let lon: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(bad());
    }
    Ok((lat, lon))
}

impl FlightOpts {
    /// The library options these flags mean.
    pub fn build_options(&self) -> Result<BuildOptions, Failure> {
        let d = BuildOptions::default();
        Ok(BuildOptions {
            home: self.home.as_deref().map(parse_home).transpose()?,
            vehicle: match self.vehicle {
                Some(VehicleArg::Plane) => Vehicle::Plane,
                _ => Vehicle::Copter,
            },
            firmware: match self.firmware {
                Some(FirmwareArg::Px4) => Firmware::Px4,
                Some(FirmwareArg::Ardupilot) => Firmware::ArduPilot,
                _ => Firmware::Generic,
            },
            frame: match self.frame {
                Some(FrameArg::Relative) => AltFrame::Relative,
                Some(FrameArg::Terrain) => AltFrame::Terrain,
                _ => AltFrame::Amsl,
            },
            max_deviation: self.max_deviation.unwrap_or(d.max_deviation),
            terrain_follow: self.terrain_follow,
            climb_rate: self.climb_rate.unwrap_or(d.climb_rate),
            spline_waypoints: self.spline_waypoints,
            end: self.end.map(|e| match e {
                EndArg::Land => EndAction::Land,
                EndArg::Rtl => EndAction::Rtl,
            }),
            cruise_speed: self.cruise_speed.unwrap_or(d.cruise_speed),
            hover_speed: self.hover_speed.unwrap_or(d.hover_speed),
            takeoff_pitch: self.takeoff_pitch.unwrap_or(d.takeoff_pitch),
            ..d
        })
    }
}

/// Draw `map.png` for a route, with the legs of `built` (if any) and violations marked.
pub(crate) fn draw_map(
    route: &PlannedRoute,
    built: Option<&Built>,
    violations: &[[f64; 2]],
    out: &Path,
    title: String,
) -> Result<(), render::RenderError> {
    let legs: Vec<[f64; 2]> = built
        .map(|b| b.flown[1..b.flown.len() - 1].iter().map(|p| p.xy).collect())
        .unwrap_or_default();
    render::map::map_png(
        &out.join("map.png"),
        &render::map::MapInput {
            terrain: route.terrain,
            ceiling: route.ceiling,
            clearance: route.clearance,
            radius: route.radius,
            checkpoints: &route.checkpoints,
            spline: &route.path,
            legs: &legs,
            home: built.map(|b| b.home_xy),
            violations,
            title,
        },
    )
}

/// Build the mission for `route` and check it as flown, without writing anything.
///
/// The check runs on the mission items (after altitude-frame conversion) against the route's
/// own terrain seen geographically, independently of the build's own leg checks. When the check
/// finds a leg the build judged safe (different sampling of a leg at the limit), the build is
/// retried with a larger extra margin; a mission is only returned when the check passes.
pub fn build_and_check(
    route: &PlannedRoute,
    opts: &FlightOpts,
) -> Result<(Built, check::CheckReport), Failure> {
    build_and_check_at(route, opts).map_err(|(f, _)| f)
}

/// A failure with the places (local metres) to mark on the map.
type Refusal = (Failure, Vec<[f64; 2]>);

/// [`build_and_check`], also returning where a refused build fails (local metres).
fn build_and_check_at(
    route: &PlannedRoute,
    opts: &FlightOpts,
) -> Result<(Built, check::CheckReport), Refusal> {
    let base = opts.build_options().map_err(|f| (f, Vec::new()))?;
    let geo = LocalGeo {
        terrain: route.terrain,
        frame: route.frame,
    };
    let copts = CheckOptions {
        clearance: route.clearance,
        checkpoints: route
            .checkpoints
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                let (lat, lon) = route.frame.to_geo(c);
                (format!("cp{}", k + 1), lat, lon)
            })
            .collect(),
        radius: Some(route.radius),
    };
    let mut first: Option<(Built, check::CheckReport)> = None;
    for margin in [base.margin, base.margin + 2.0, base.margin + 10.0] {
        let bo = BuildOptions {
            margin,
            ..base.clone()
        };
        let built = match build::build(route, &bo) {
            Ok(b) => b,
            // A retry with a larger margin may be infeasible: report the first check instead.
            Err(_) if first.is_some() => break,
            Err(e) => {
                let (exit, at) = match &e {
                    BuildError::Infeasible { at, .. } => (Exit::Infeasible, at.clone()),
                    BuildError::Unsupported { .. } => (Exit::Usage, Vec::new()),
                    _ => (Exit::BadInput, Vec::new()),
                };
                return Err((Failure::new(exit, e), at));
            }
        };
        let report = check::check(&built.mission, &geo, &copts).map_err(|e| {
            (
                Failure::new(
                    Exit::Internal,
                    anyhow!("checking the built mission failed: {e}"),
                ),
                Vec::new(),
            )
        })?;
        if report.ok() {
            return Ok((built, report));
        }
        first.get_or_insert((built, report));
    }
    // Invariant: the loop ran at least once and only breaks after a failed check.
    Ok(first.expect("at least one build was checked"))
}

/// Discretise the planned route into a safe mission and write the mission files and pictures
/// into `out`. Returns the mission (for `--upload`).
///
/// The mission is checked leg by leg as flown before anything is written; an unsafe or
/// incomplete mission is refused (exit 4) and only `map.png` is drawn, with the problem marked.
pub fn after_plan(
    route: &PlannedRoute,
    opts: &FlightOpts,
    out: &Path,
) -> Result<Option<Mission>, Failure> {
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::new(Exit::Output, anyhow!("{}: {e}", out.display())))?;
    let (built, report) = match build_and_check_at(route, opts) {
        Ok(v) => v,
        Err((f, at)) => {
            if f.exit == Exit::Infeasible {
                // Best effort: show the route and mark where it fails.
                let _ = draw_map(
                    route,
                    None,
                    &at,
                    out,
                    "REFUSED: no safe mission (see the error)".into(),
                );
                return Err(Failure::new(
                    f.exit,
                    f.error.context(format!(
                        "no mission files were written ({} marks where)",
                        out.join("map.png").display()
                    )),
                ));
            }
            return Err(f);
        }
    };
    if !report.ok() {
        let marks: Vec<[f64; 2]> = report
            .violations
            .iter()
            .map(|v| route.frame.to_local(v.worst.lat, v.worst.lon))
            .chain(
                report
                    .no_data
                    .iter()
                    .map(|g| route.frame.to_local(g.lat, g.lon)),
            )
            .collect();
        let _ = draw_map(
            route,
            Some(&built),
            &marks,
            out,
            "REFUSED: unsafe mission".into(),
        );
        return Err(Failure::new(
            Exit::Infeasible,
            anyhow!(
                "the built mission failed its final check; no mission files were written \
                 (map.png shows the problem):\n{}",
                check::render_text(&report, "mission")
            ),
        ));
    }

    let mission = built.mission.clone();
    write_checked(route, &mission, out)?;
    if let Some(c) = &built.climb_out {
        eprintln!("{}", c.describe());
    }

    let min = report
        .min_clearance
        .as_ref()
        .map(|w| w.clearance_m)
        .unwrap_or(f64::NAN);
    // The two pictures at once.
    let map = || {
        draw_map(
            route,
            Some(&built),
            &[],
            out,
            format!(
                "{} waypoints, min clearance {min:.1} m (required {:.1} m), ceiling {:.0} m",
                built.tour.len(),
                route.clearance,
                route.ceiling
            ),
        )
    };
    let profile = || {
        let airborne: Vec<([f64; 2], f64)> = built.flown[1..built.flown.len() - 1]
            .iter()
            .map(|p| (p.xy, p.alt))
            .collect();
        let prof = render::profile::sample_profile(route.terrain, &airborne);
        render::profile::profile_png(
            &out.join("profile.png"),
            &prof,
            route.clearance,
            route.ceiling,
            &format!(
                "altitude profile: min clearance {min:.1} m (required {:.1} m)",
                route.clearance
            ),
        )
    };
    let (map, profile) = rayon::join(map, profile);
    map.and(profile)
        .map_err(|e| Failure::new(Exit::Output, e))?;
    Ok(Some(mission))
}

/// The mission files `after_plan` writes.
const MISSION_FILES: [&str; 4] = [
    "mission.plan",
    "mission.waypoints",
    "mission.geojson",
    "mission.kml",
];

/// Write the mission files into a staging directory inside `out`, read the `.plan` and
/// `.waypoints` back and check them as flown, and only then move them into `out`. Files
/// already in `out` are untouched unless every new file passed.
fn write_checked(route: &PlannedRoute, mission: &Mission, out: &Path) -> Result<(), Failure> {
    let stage = out.join(format!(".staging-{}", std::process::id()));
    let fail = |exit: Exit, e: anyhow::Error| {
        let _ = std::fs::remove_dir_all(&stage);
        Failure::new(exit, e)
    };
    std::fs::create_dir_all(&stage)
        .map_err(|e| fail(Exit::Output, anyhow!("{}: {e}", stage.display())))?;
    for name in MISSION_FILES {
        crate::mission::io::write_mission(&stage.join(name), mission)
            .map_err(|e| fail(Exit::Output, e.into()))?;
    }
    let geo = LocalGeo {
        terrain: route.terrain,
        frame: route.frame,
    };
    let copts = CheckOptions {
        clearance: route.clearance,
        ..Default::default()
    };
    // Both files read back and checked at once (each check follows every leg over the DEM).
    let verify = |name: &str| -> Result<(), (Exit, anyhow::Error)> {
        let back = crate::mission::io::read_mission(&stage.join(name)).map_err(|e| {
            (
                Exit::Internal,
                anyhow!("reading back the {name} just written failed: {e}"),
            )
        })?;
        let rep = check::check(&back, &geo, &copts).map_err(|e| {
            (
                Exit::Internal,
                anyhow!("checking the {name} just written failed: {e}"),
            )
        })?;
        if !rep.ok() || back.items.len() != mission.items.len() {
            return Err((
                Exit::Internal,
                anyhow!(
                    "the {name} just written does not read back as the checked mission; \
                     nothing was written:\n{}",
                    check::render_text(&rep, name)
                ),
            ));
        }
        Ok(())
    };
    let (plan, waypoints) = rayon::join(|| verify("mission.plan"), || verify("mission.waypoints"));
    if let Err((exit, e)) = plan.and(waypoints) {
        return Err(fail(exit, e));
    }
    for name in MISSION_FILES {
        std::fs::rename(stage.join(name), out.join(name))
            .map_err(|e| fail(Exit::Output, anyhow!("{}: {e}", out.join(name).display())))?;
    }
    let _ = std::fs::remove_dir_all(&stage);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    #[derive(Debug, Parser)]
    struct Wrap {
        #[command(flatten)]
        flight: FlightOpts,
    }

    #[test]
    fn flags_parse() {
        Wrap::command().debug_assert();
        let w = Wrap::try_parse_from([
            "x",
            "--home",
            "-33.5,151.25",
            "--vehicle",
            "plane",
            "--firmware",
            "ardupilot",
            "--frame",
            "terrain",
            "--max-deviation",
            "12.5",
            "--terrain-follow",
            "90",
            "--climb-rate",
            "2",
            "--end",
            "rtl",
            "--cruise-speed",
            "20",
            "--hover-speed",
            "4",
        ])
        .unwrap();
        let b = w.flight.build_options().unwrap();
        assert_eq!(b.home, Some((-33.5, 151.25)));
        assert_eq!(b.vehicle, Vehicle::Plane);
        assert_eq!(b.firmware, Firmware::ArduPilot);
        assert_eq!(b.frame, AltFrame::Terrain);
        assert_eq!(b.end, Some(EndAction::Rtl));
        assert_eq!(b.terrain_follow, Some(90.0));
        approx::assert_abs_diff_eq!(b.max_deviation, 12.5);
        approx::assert_abs_diff_eq!(b.cruise_speed, 20.0);
        // Defaults when nothing is given (FlightOpts::default() as the planner may use it).
        let d = FlightOpts::default().build_options().unwrap();
        assert_eq!(d, BuildOptions::default());
        for bad in ["40.1", "40.1,abc", "91,0", "nan,1", "1,2,3"] {
            let o = FlightOpts {
                home: Some(bad.into()),
                ..Default::default()
            };
            let e = o.build_options().unwrap_err();
            assert_eq!(e.exit, Exit::Usage, "{bad}");
        }
    }
}
