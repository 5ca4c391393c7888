//! `--log`: the true state of every control period, kept in a buffer
//! allocated at start-up and written as CSV at exit (the loop never touches
//! the file system).

use std::io::Write;
use std::path::{Path, PathBuf};

use sim_plant::TrueState;

/// Preallocated rows of (t, q, q̇, θ, θ̇, τ_J): 1 + 5 n values each, SI units
/// (s, rad, rad/s, rad, rad/s, Nm), joints in model order.
pub struct TrueStateLog {
    path: PathBuf,
    n: usize,
    capacity: usize,
    values: Vec<f64>,
    dropped: u64,
}

impl TrueStateLog {
    /// A log for `n` joints with room for `capacity` rows, written to `path`.
    pub fn new(path: PathBuf, n: usize, capacity: usize) -> Self {
        Self {
            path,
            n,
            capacity,
            values: Vec::with_capacity(capacity * (1 + 5 * n)),
            dropped: 0,
        }
    }

    /// Where the CSV goes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows the buffer holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Rows recorded so far.
    pub fn rows(&self) -> usize {
        self.values.len() / (1 + 5 * self.n)
    }

    /// Rows that did not fit.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Append one row; never reallocates (a full buffer counts the row as
    /// dropped instead).
    #[inline]
    pub fn record(&mut self, s: &TrueState) {
        if self.rows() >= self.capacity {
            self.dropped += 1;
            return;
        }
        self.values.push(s.t);
        for v in [&s.q, &s.qd, &s.theta, &s.theta_dot, &s.tau_j] {
            self.values.extend_from_slice(v.as_slice());
        }
    }

    /// Write the CSV: a header `t,q_1..q_n,qd_1..,theta_1..,thetad_1..,tau_j_1..`
    /// then one row per period. Floats are printed in Rust's shortest
    /// round-trip form, so equal runs give byte-identical files.
    pub fn write(&self) -> std::io::Result<()> {
        let file = std::fs::File::create(&self.path)?;
        let mut w = std::io::BufWriter::new(file);
        write!(w, "t")?;
        for name in ["q", "qd", "theta", "thetad", "tau_j"] {
            for i in 1..=self.n {
                write!(w, ",{name}_{i}")?;
            }
        }
        writeln!(w)?;
        for row in self.values.chunks_exact(1 + 5 * self.n) {
            write!(w, "{}", row[0])?;
            for v in &row[1..] {
                write!(w, ",{v}")?;
            }
            writeln!(w)?;
        }
        w.flush()
    }
}
