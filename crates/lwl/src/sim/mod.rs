//! Simulated robots for the demos: rigid-body dynamics integrated with a fixed-step RK4.

pub mod arm2;
