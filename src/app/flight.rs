//! From a planned route to a flyable mission: build it, check it as flown (retrying the build
//! with a larger margin when the independent check disagrees), stage the mission files, read
//! them back and check them again, and draw the pictures, all inside one
//! [`OutputSet`](crate::output::OutputSet) that the caller publishes.

use std::path::{Path, PathBuf};

use anyhow::anyhow;

use super::AppError;
use crate::error::Exit;
use crate::mission::build::{self, BuildError, BuildOptions, Built};
use crate::mission::check::{self, CheckOptions, LocalGeo};
use crate::mission::{Mission, PlannedRoute};
use crate::output::OutputSet;
use crate::render;

/// The mission files of a mission set.
pub const MISSION_FILES: [&str; 4] = [
    "mission.plan",
    "mission.waypoints",
    "mission.geojson",
    "mission.kml",
];

/// The pictures of a mission set.
pub const PICTURES: [&str; 2] = ["map.png", "profile.png"];

/// Draw the map of a route into the picture file `path`, with the legs of `built` (if any) and
/// violations marked.
pub fn draw_map(
    route: &PlannedRoute,
    built: Option<&Built>,
    violations: &[[f64; 2]],
    path: &Path,
    title: String,
) -> Result<(), render::RenderError> {
    let legs: Vec<[f64; 2]> = built
        .map(|b| b.flown[1..b.flown.len() - 1].iter().map(|p| p.xy).collect())
        .unwrap_or_default();
    render::map::map_png(
        path,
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

/// The number of `NAV_WAYPOINT` items of a mission: the waypoints it flies (the photo stops,
/// the detour corners, the legs to and from the tour; not the takeoff or the landing).
pub fn nav_waypoints(m: &crate::mission::Mission) -> usize {
    m.items
        .iter()
        .filter(|it| it.command == crate::mission::cmd::NAV_WAYPOINT)
        .count()
}

/// The map's title: what the mission flies (its `NAV_WAYPOINT` count) and its clearance.
pub fn map_title(m: &crate::mission::Mission, min: f64, clearance: f64, ceiling: f64) -> String {
    format!(
        "{} waypoints, min clearance {min:.1} m (required {clearance:.1} m), ceiling {ceiling:.0} m",
        nav_waypoints(m)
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
    opts: &BuildOptions,
) -> Result<(Built, check::CheckReport), AppError> {
    build_and_check_at(route, opts).map_err(|(f, _)| f)
}

/// A failure with the places (local metres) to mark on the map.
pub(crate) type Refusal = (AppError, Vec<[f64; 2]>);

pub(crate) fn build_and_check_at(
    route: &PlannedRoute,
    base: &BuildOptions,
) -> Result<(Built, check::CheckReport), Refusal> {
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
                return Err((AppError::new(exit, e), at));
            }
        };
        let report = check::check(&built.mission, &geo, &copts).map_err(|e| {
            (
                AppError::new(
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
    first.ok_or_else(|| {
        (
            AppError::new(
                Exit::Internal,
                anyhow!("no build of the mission was checked"),
            ),
            Vec::new(),
        )
    })
}

/// A mission staged with its files and pictures.
pub struct Staged {
    /// The mission written (for `--upload`).
    pub mission: Mission,
    /// Notes for the user (the plane's climb-out headings).
    pub notes: Vec<String>,
}

/// Why no mission was staged.
pub struct Refused {
    /// The error to report.
    pub error: AppError,
    /// True when a best-effort `map.png` marking the problem was staged in the set.
    pub map_staged: bool,
}

/// Discretise the planned route into a safe mission and stage the mission files and pictures
/// in `set`.
///
/// The mission is checked leg by leg as flown before anything is staged; then the staged
/// `.plan` and `.waypoints` are read back and checked again. An unsafe or incomplete mission
/// is refused (exit 4) and only `map.png` is staged, with the problem marked.
pub fn stage_mission(
    route: &PlannedRoute,
    opts: &BuildOptions,
    set: &mut OutputSet,
) -> Result<Staged, Refused> {
    let refuse = |error: AppError, map_staged: bool| Refused { error, map_staged };
    let (built, report) = match build_and_check_at(route, opts) {
        Ok(v) => v,
        Err((f, at)) => {
            if f.exit == Exit::Infeasible {
                // Best effort: show the route and mark where it fails.
                let drawn = draw_map(
                    route,
                    None,
                    &at,
                    &set.path("map.png"),
                    "REFUSED: no safe mission (see the error)".into(),
                )
                .is_ok();
                return Err(refuse(f, drawn));
            }
            return Err(refuse(f, false));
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
        let drawn = draw_map(
            route,
            Some(&built),
            &marks,
            &set.path("map.png"),
            "REFUSED: unsafe mission".into(),
        )
        .is_ok();
        return Err(refuse(
            AppError::new(
                Exit::Infeasible,
                anyhow!(
                    "the built mission failed its final check; no mission files were written \
                     (map.png shows the problem):\n{}",
                    check::render_text(&report, "mission")
                ),
            ),
            drawn,
        ));
    }

    stage_built(route, &built, &report, set, "", true)
}

/// Stage an already built and checked mission (`report.ok()`) with its files under `prefix`
/// (`""`, or a sub-directory such as `"sortie-01/"`), read them back and check them, and draw
/// its profile and, when `with_map`, its map.
pub fn stage_built(
    route: &PlannedRoute,
    built: &Built,
    report: &check::CheckReport,
    set: &mut OutputSet,
    prefix: &str,
    with_map: bool,
) -> Result<Staged, Refused> {
    let refuse = |error: AppError, map_staged: bool| Refused { error, map_staged };
    let mission = built.mission.clone();
    stage_checked(route, &mission, set, prefix).map_err(|e| refuse(e, false))?;
    let notes = built.climb_out.iter().map(|c| c.describe()).collect();

    let min = report
        .min_clearance
        .as_ref()
        .map(|w| w.clearance_m)
        .unwrap_or(f64::NAN);
    let map_path = with_map.then(|| set.path(&format!("{prefix}map.png")));
    let profile_path = set.path(&format!("{prefix}profile.png"));
    // The two pictures at once.
    let map = || {
        let Some(map_path) = &map_path else {
            return Ok(());
        };
        draw_map(
            route,
            Some(built),
            &[],
            map_path,
            map_title(&built.mission, min, route.clearance, route.ceiling),
        )
    };
    let profile = || {
        let airborne: Vec<([f64; 2], f64)> = built.flown[1..built.flown.len() - 1]
            .iter()
            .map(|p| (p.xy, p.alt))
            .collect();
        let prof = render::profile::sample_profile(route.terrain, &airborne);
        render::profile::profile_png(
            &profile_path,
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
        .map_err(|e| refuse(AppError::new(Exit::Output, e), false))?;
    Ok(Staged { mission, notes })
}

/// Stage the mission files, read the `.plan` and `.waypoints` back from the staging directory
/// and check them as flown.
fn stage_checked(
    route: &PlannedRoute,
    mission: &Mission,
    set: &mut OutputSet,
    prefix: &str,
) -> Result<(), AppError> {
    for name in MISSION_FILES {
        let p = set.path(&format!("{prefix}{name}"));
        crate::mission::io::write_mission(&p, mission)
            .map_err(|e| AppError::new(Exit::Output, e))?;
    }
    let geo = LocalGeo {
        terrain: route.terrain,
        frame: route.frame,
    };
    let copts = CheckOptions {
        clearance: route.clearance,
        ..Default::default()
    };
    let staged = |name: &str| set.staging().join(format!("{prefix}{name}"));
    // Both files read back and checked at once (each check follows every leg over the DEM).
    let verify = |name: &str| -> Result<(), AppError> {
        let back = crate::mission::io::read_mission(&staged(name)).map_err(|e| {
            AppError::new(
                Exit::Internal,
                anyhow!("reading back the {prefix}{name} just written failed: {e}"),
            )
        })?;
        let rep = check::check(&back, &geo, &copts).map_err(|e| {
            AppError::new(
                Exit::Internal,
                anyhow!("checking the {name} just written failed: {e}"),
            )
        })?;
        if !rep.ok() || back.items.len() != mission.items.len() {
            return Err(AppError::new(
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
    plan.and(waypoints)
}

/// Publish a refused set's best-effort picture (and whatever else the caller staged) only when
/// `out` holds no earlier output (`managed` names): an earlier set is never replaced by a
/// refusal. Returns the error with a note saying which happened.
pub fn settle_refusal(set: OutputSet, refused: Refused, managed: &[&str]) -> AppError {
    let out: PathBuf = set.target().to_path_buf();
    let Refused { error, map_staged } = refused;
    if error.exit != Exit::Infeasible {
        // Bad options or input: nothing is published at all.
        return error;
    }
    if set.target_holds_any(managed) {
        drop(set);
        return AppError::new(
            error.exit,
            error.error.context(format!(
                "no files were written: {} was left as it was (it holds an earlier plan; use \
                 another --out to see this refusal's map.png)",
                out.display()
            )),
        );
    }
    if !map_staged {
        drop(set);
        return AppError::new(error.exit, error.error.context("no files were written"));
    }
    let map = set.final_path("map.png");
    match set.publish(managed) {
        Ok(()) => AppError::new(
            error.exit,
            error.error.context(format!(
                "no mission files were written ({} marks where)",
                map.display()
            )),
        ),
        Err(e) => AppError::new(
            error.exit,
            error.error.context(format!(
                "no files were written (publishing the refusal's map: {e})"
            )),
        ),
    }
}

/// True when [`settle_refusal`] would publish this refusal's files into the set's target.
pub fn refusal_publishes(set: &OutputSet, refused: &Refused, managed: &[&str]) -> bool {
    refused.error.exit == Exit::Infeasible && refused.map_staged && !set.target_holds_any(managed)
}

/// Build, check and write the mission files and pictures for `route` into the directory `out`
/// as one set (published at once; nothing changes in `out` on failure, except that a refused
/// mission's `map.png` is written when `out` holds no earlier mission). Returns the mission.
pub fn after_plan(
    route: &PlannedRoute,
    opts: &BuildOptions,
    out: &Path,
) -> Result<Option<Mission>, AppError> {
    let managed: Vec<&str> = MISSION_FILES.iter().chain(&PICTURES).copied().collect();
    let mut set = OutputSet::begin(out).map_err(|e| AppError::new(Exit::Output, e))?;
    match stage_mission(route, opts, &mut set) {
        Ok(staged) => {
            set.publish(&managed)
                .map_err(|e| AppError::new(Exit::Output, e))?;
            for n in &staged.notes {
                eprintln!("{n}");
            }
            Ok(Some(staged.mission))
        }
        Err(r) => Err(settle_refusal(set, r, &managed)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_map_title_counts_the_missions_nav_waypoints() {
        // home, TAKEOFF, three NAV_WAYPOINTs, a camera item, LAND: 3 waypoints.
        let text = "QGC WPL 110\n\
0\t1\t0\t16\t0\t0\t0\t0\t40.0\t-105.0\t2500.0\t1\n\
1\t0\t3\t22\t0\t0\t0\t0\t40.0\t-105.0\t100.0\t1\n\
2\t0\t3\t16\t0\t0\t0\t0\t40.001\t-105.0\t100.0\t1\n\
3\t0\t3\t203\t0\t0\t0\t0\t0\t0\t0\t1\n\
4\t0\t3\t16\t0\t0\t0\t0\t40.002\t-105.0\t100.0\t1\n\
5\t0\t3\t16\t0\t0\t0\t0\t40.0\t-105.0\t100.0\t1\n\
6\t0\t3\t21\t0\t0\t0\t0\t40.0\t-105.0\t0.0\t1\n";
        let m = crate::mission::wpl::parse(text).unwrap();
        assert_eq!(nav_waypoints(&m), 3);
        let t = map_title(&m, 61.25, 50.0, 3700.0);
        assert!(t.starts_with("3 waypoints, min clearance 61.2 m"), "{t}");
    }
}
