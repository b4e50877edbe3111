//! The supervisor state machine: idle, engaging, running, parking, fault.
