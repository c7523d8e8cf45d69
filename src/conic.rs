//! Clarabel path of the translational program: cones (posture-aware attitude constraints,
//! errata 3), corridor inequalities and equalities, with the time unit rescaled to the mean
//! segment duration.
