//! Integration tests: dem_readers.
