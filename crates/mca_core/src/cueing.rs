//! All axes composed into one tick: explicit MPC per axis, tilt coordination, saturation.
