//! f64 reference of the particle-filter steps (filled in by the filter tests).
