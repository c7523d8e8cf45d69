//! Rigid-body simulation (eqs. 1-2) of a planned trajectory: feed-forward rotor speeds or a bidirectional geometric tracking controller.
