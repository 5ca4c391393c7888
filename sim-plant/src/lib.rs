//! Simulated elastic-joint plant.
