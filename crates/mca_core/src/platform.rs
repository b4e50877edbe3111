//! The ideal platform model: a double integrator per axis, integrated at the tick rate.
