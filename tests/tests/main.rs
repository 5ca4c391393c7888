//! The integration tests of this crate, one test binary: each file of
//! `tests/` is a module (one binary links once instead of once per file).

mod black_box;
mod compare;
mod contact;
mod fault_campaign;
mod faults;
mod franka_demo;
mod franka_up;
mod hardening;
mod kortex_swap;
mod kortex_up;
mod layering;
mod live;
mod loop_e2e;
mod plant_accuracy;
mod readme;
mod readme_config;
mod record;
mod replay;
mod robots;
mod sim_batch;
mod streaming;
mod up;
mod view;
