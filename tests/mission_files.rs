//! Integration tests: mission_files.
