//! f64 reference of the mutual-information quadrature (filled in by the MI tests).
