//! One integration-test binary, grouped by theme (ripgrep style). Each module owns its theme.

mod support;

mod app_output;
mod boundary;
mod cli_basics;
mod dem_gdal;
mod dem_hostile;
mod dem_products;
mod dem_readers;
mod endurance;
mod experiment;
mod homes;
mod hostile_sorties;
mod link_lossy;
mod link_transfer;
mod mission_check;
mod mission_files;
mod mission_values;
mod planner;
mod planner_scale;
mod sortie_camera;
mod sorties;
