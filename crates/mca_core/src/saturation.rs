//! The online saturation logic: braking, velocity-limit and performance bounds, and the per-tick viability guard.
