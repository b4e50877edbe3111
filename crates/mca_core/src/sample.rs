//! Vehicle input samples, platform commands and per-tick diagnostics.
