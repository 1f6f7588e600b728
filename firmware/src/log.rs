//! Logging of state changes and errors through defmt, behind the `defmt` feature.
//!
//! `log_info!` and `log_warn!` take a defmt format string and arguments. With the
//! feature on they expand to `defmt::info!` / `defmt::warn!`; with it off they
//! expand to code that only borrows the arguments (so no variable goes unused) and
//! nothing of defmt is compiled or linked.
//!
//! Invariants: the macros never evaluate an argument more than once and never
//! allocate; with the feature off they have no side effects.

/// Logs at info level (defmt), or does nothing without the `defmt` feature.
macro_rules! log_info {
    ($fmt:literal $(, $arg:expr)* $(,)?) => {{
        #[cfg(feature = "defmt")]
        defmt::info!($fmt $(, $arg)*);
        #[cfg(not(feature = "defmt"))]
        {
            $( let _ = &$arg; )*
        }
    }};
}

/// Logs at warn level (defmt), or does nothing without the `defmt` feature.
macro_rules! log_warn {
    ($fmt:literal $(, $arg:expr)* $(,)?) => {{
        #[cfg(feature = "defmt")]
        defmt::warn!($fmt $(, $arg)*);
        #[cfg(not(feature = "defmt"))]
        {
            $( let _ = &$arg; )*
        }
    }};
}
