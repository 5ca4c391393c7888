//! Compliant control laws. See the crate docs once filled.
