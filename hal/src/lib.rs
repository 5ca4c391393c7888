//! Pliant HAL: wire contract, `Hal` trait and backends. Filled by the three-process issue.
