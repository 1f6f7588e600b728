//! f64 reference implementations that the f32 core is held to, and shared helpers
//! for the cross-crate property and accuracy tests in `tests/tests/`.

pub mod filter_ref;
pub mod mi_ref;
