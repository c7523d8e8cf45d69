//! SVG figures of a trajectory (the paper figure set), rendered to a string.
