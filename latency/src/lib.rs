//! What the loop really costs: `pliant latency` (attach to a running system)
//! and `pliant latency bench` (a self-contained transport benchmark).
//!
//! # What is measured, from which stamps
//!
//! Every figure is a difference of CLOCK_MONOTONIC stamps that the loop
//! processes write anyway ([`wire::monotonic_ns`], one vDSO read each);
//! the tool itself reads no clock for them. Matching follows the loop's
//! sequence rule (a command answers one sensor seq, a currents sample one
//! readings seq):
//!
//! | key | from → to | stamps |
//! |---|---|---|
//! | `hal_to_controller_transport` | sensors published → taken by the controller | `Torques::sensor_taken_ns − Torques::sensor_stamp_ns` |
//! | `controller_answer` | sensors taken → command handed to iceoryx2 | `Torques::sent_ns − Torques::sensor_taken_ns` |
//! | `controller_compute` | the control law's step (part of `controller_answer`) | `Status::compute_ns` |
//! | `controller_to_hal_transport` | command handed to iceoryx2 → taken by the HAL | `Sensors::last_command_arrival_ns − Torques::sent_ns` |
//! | `end_to_end` | sensors published → the answering command taken by the HAL | `Sensors::last_command_arrival_ns − Torques::sensor_stamp_ns` |
//! | `hal_to_plant_transport` | currents published → taken by the plant | `Readings::currents_taken_ns − Currents::stamp_ns` (`Readings::currents_seq`) |
//! | `plant_step` | currents taken → the readings after the step published | `Readings::stamp_ns − Readings::currents_taken_ns` |
//! | `hal_tick_wait` | readings published → the HAL starts reading, if later | `max(0, Sensors::source_ready_ns − Sensors::source_stamp_ns)` |
//! | `plant_to_hal_transport` | readings published (or the HAL ready, if later) → the HAL has them | `Sensors::source_taken_ns − max(source_stamp_ns, source_ready_ns)` |
//! | `hal_forward` | the HAL has the readings → sensors published | `Sensors::stamp_ns − Sensors::source_taken_ns` |
//! | `cycle_period` | between consecutive new sensor samples | `Sensors::stamp_ns` differences |
//! | `cycle_jitter` | \|period − reference\| | reference: `Sensors::period_ns`, or the median period when that is more than 25 % off (lockstep) |
//!
//! Publish-to-publish keys, kept from before the transport split:
//!
//! | key | from → to | stamps |
//! |---|---|---|
//! | `plant_to_hal` | readings published → sensors made from them published | `Sensors::stamp_ns − Sensors::source_stamp_ns` |
//! | `hal_to_controller` | sensors published → control law started | `Torques::stamp_ns − Status::compute_ns − Torques::sensor_stamp_ns` |
//! | `controller_to_hal` | law done → command taken by the HAL | `Sensors::last_command_arrival_ns − Torques::stamp_ns` |
//! | `hal_to_plant` | currents published → next readings published | `Readings::stamp_ns − Currents::stamp_ns` |
//!
//! Three groups add up sample by sample, each part recorded from the same
//! samples as its whole (equal counts): `hal_to_controller_transport +
//! controller_answer + controller_to_hal_transport = end_to_end`;
//! `hal_to_plant_transport + plant_step = hal_to_plant`; `hal_tick_wait +
//! plant_to_hal_transport + hal_forward = plant_to_hal`. A transport is the
//! publisher's stamp right before it hands the sample to iceoryx2 to the
//! subscriber's stamp right after it took it: delivery, the wake-up of a
//! sleeping subscriber, and the take. The one wait that is not transport is
//! the HAL's: in real time it sleeps until its next tick and then reads the
//! newest readings, which the plant published right after the previous
//! period's currents (`hal_tick_wait`, most of a period; in lockstep about
//! 0); transport then runs from its wake-up. The controller and the plant
//! wait on their events (no tick), so their transports include their
//! wake-up.
//!
//! Deadline misses: `count` is the growth of the HAL's `deadline_misses`
//! counter over the window; `longest_run` the longest run of consecutive
//! currents samples flagged HELD (a period that ended without a new
//! command), `held_commands_seen` how many the tool saw.
//!
//! # JSON of `pliant latency --json FILE` (schema `pliant-latency/v1`)
//!
//! ```text
//! {
//!   "schema": "pliant-latency/v1",
//!   "robot": "gen3", "iceoryx2_prefix": null | "…", "duration_s": 10.0,
//!   "window": { "sensor_seq_first", "sensor_seq_last", "cycles", "sensors_seen",
//!               "sensors_lost", "commands_first", "commands_last", "currents_lost",
//!               "torques_lost", "status_lost", "readings_lost",
//!               "hal_switches", "period_nominal_ns", "inverted_stamps" },   // integers
//!   "metrics": {
//!     "plant_to_hal" | "hal_to_controller" | "controller_to_hal" | "hal_to_plant" |
//!     "end_to_end" | "controller_compute" | "cycle_period" | "cycle_jitter" |
//!     "hal_tick_wait" | "plant_to_hal_transport" | "hal_forward" |
//!     "hal_to_controller_transport" | "controller_answer" |
//!     "controller_to_hal_transport" | "hal_to_plant_transport" | "plant_step": SUMMARY | null,
//!     "jitter_reference_ns": integer, "jitter_reference": "nominal" | "median"
//!   },
//!   "deadline_misses": { "count", "held_commands_seen", "longest_run" }      // integers
//! }
//! SUMMARY = { "count", "min_ns", "p50_ns", "p90_ns", "p99_ns", "p99_9_ns",
//!             "p99_99_ns", "max_ns" (integers, ns), "mean_ns" (number, ns) }
//! ```
//!
//! `null` means no sample of that kind was seen. Percentiles come from an
//! HdrHistogram at 3 significant digits (1 ns .. 60 s).
//!
//! # JSON of `pliant latency bench --json FILE` (schema `pliant-latency-bench/v1`)
//!
//! ```text
//! {
//!   "schema": "pliant-latency-bench/v1", "iterations", "iceoryx2_prefix",
//!   "pin": null | cpu, "fifo": null | prio, "mlock": bool,
//!   "ping_bytes", "pong_bytes",                                   // Sensors, Torques
//!   "cases": [ { "mode": "event" | "busy_poll" | "paced_1khz",
//!                "measure": "hop" | "round_trip",
//!                "pliant": SUMMARY, "raw": SUMMARY,
//!                "ratio": { "min", "p50", "p90", "p99", "p99_9", "p99_99", "max" } } ],
//!   "skipped": [ "reason", … ],
//!   "timer_lateness": SUMMARY,
//!   "leftover_files": [ ]                                         // must stay empty
//! }
//! ```

#![warn(missing_docs)]

pub mod attach;
pub mod bench;
pub mod ports;
pub mod record;
pub mod stats;

pub use attach::{AttachError, Measurement, Report, measure};
pub use bench::{BenchError, BenchOptions, BenchReport};
pub use stats::{LatencyHistogram, Summary};
