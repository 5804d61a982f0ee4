//! geotiff reader (DEM work, issue 2).
