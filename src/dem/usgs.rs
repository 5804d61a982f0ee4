//! usgs reader (DEM work, issue 2).
