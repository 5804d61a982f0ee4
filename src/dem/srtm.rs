//! srtm reader (DEM work, issue 2).
