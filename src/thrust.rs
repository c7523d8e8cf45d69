//! Thrust vector F (eq. 5) and body axis b3 = eta F/|F| (eqs. 6-7), with the exact limit at a free-fall switch.
