//! hal-franka's tests, one binary.

mod layout;
