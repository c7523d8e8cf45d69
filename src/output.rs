//! Trajectory output format, version 1 (JSON), built from a plan (no I/O here).
