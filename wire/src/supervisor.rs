//! `SupervisorRequest`: a request to the process supervisor (`pliant up`),
//! tools → supervisor.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for the extra HAL arguments, NUL-separated UTF-8.
pub const SUPERVISOR_ARGS_CAPACITY: usize = 1024;

sample! {
    /// Ask the supervisor to replace the running HAL: it starts a new HAL of
    /// backend [`SupervisorRequest::backend`] with the extra `args` as its own
    /// child, then asks the old instance to release its ports
    /// ([`HalControl::RELEASE`](super::HalControl::RELEASE)), and does not count
    /// the old HAL's exit as a crash.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
    #[type_name("pliant/SupervisorRequest/v1")]
    pub struct SupervisorRequest {
        /// Counter of the requesting tool (unique per request: tools use the
        /// monotonic clock), never 0.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the request was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// The HAL instance to replace (0: whichever runs).
        pub old_instance_id: u64,
        /// What is asked: [`SupervisorRequest::SWAP_HAL`] (1).
        pub request: u32,
        /// Bytes of `args` in use.
        pub args_len: u32,
        /// The new HAL's backend name (`sim`, later `kortex`), NUL-padded UTF-8.
        pub backend: [u8; 16],
        /// Extra arguments for the new HAL, NUL-separated UTF-8.
        pub args: [u8; SUPERVISOR_ARGS_CAPACITY],
    }
}

impl Default for SupervisorRequest {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            old_instance_id: 0,
            request: 0,
            args_len: 0,
            backend: [0; 16],
            args: [0; SUPERVISOR_ARGS_CAPACITY],
        }
    }
}

wire_sample!(SupervisorRequest, |s| {
    let sample = <SupervisorRequest as super::WireSample>::TYPE_NAME;
    if s.request != SupervisorRequest::SWAP_HAL {
        return Err(WireError::UnknownCode {
            sample,
            field: "request",
            value: s.request,
            accepted: "1 = swap hal",
        });
    }
    s.backend_name()?;
    s.arg_list().map(|_| ())
});

/// Why a supervisor request could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SupervisorRequestError {
    /// The backend name is empty, longer than 16 bytes or contains NUL.
    #[error("backend name {name:?} is invalid: 1..=16 bytes without NUL are accepted")]
    Backend {
        /// The name given.
        name: String,
    },
    /// The arguments do not fit or one contains a NUL byte.
    #[error(
        "HAL arguments take {len} bytes (NUL-separated) or contain NUL: at most {SUPERVISOR_ARGS_CAPACITY} bytes are accepted"
    )]
    Args {
        /// Bytes needed.
        len: usize,
    },
}

impl SupervisorRequest {
    /// Replace the HAL (start the new one, release the old one).
    pub const SWAP_HAL: u32 = 1;

    /// A swap request: new HAL of `backend` with `args`, replacing instance
    /// `old_instance_id` (0: whichever runs).
    pub fn swap_hal(
        backend: &str,
        args: &[String],
        old_instance_id: u64,
    ) -> Result<Self, SupervisorRequestError> {
        let b = backend.as_bytes();
        if b.is_empty() || b.len() > 16 || b.contains(&0) {
            return Err(SupervisorRequestError::Backend {
                name: backend.to_owned(),
            });
        }
        let len: usize = args.iter().map(|a| a.len() + 1).sum();
        if len > SUPERVISOR_ARGS_CAPACITY || args.iter().any(|a| a.as_bytes().contains(&0)) {
            return Err(SupervisorRequestError::Args { len });
        }
        let mut s = Self {
            old_instance_id,
            request: Self::SWAP_HAL,
            args_len: len as u32,
            ..Self::default()
        };
        s.backend[..b.len()].copy_from_slice(b);
        let mut at = 0;
        for a in args {
            s.args[at..at + a.len()].copy_from_slice(a.as_bytes());
            at += a.len() + 1; // the NUL separator is already there
        }
        Ok(s)
    }

    fn bad(field: &'static str) -> WireError {
        WireError::InvalidText {
            sample: <Self as super::WireSample>::TYPE_NAME,
            field,
        }
    }

    /// The backend name, or an error when it is not NUL-padded UTF-8.
    pub fn backend_name(&self) -> Result<&str, WireError> {
        let end = self.backend.iter().position(|&b| b == 0).unwrap_or(16);
        if self.backend[end..].iter().any(|&b| b != 0) || end == 0 {
            return Err(Self::bad("backend"));
        }
        core::str::from_utf8(&self.backend[..end]).map_err(|_| Self::bad("backend"))
    }

    /// The extra HAL arguments (allocates; not for a control loop).
    pub fn arg_list(&self) -> Result<Vec<String>, WireError> {
        let len = self.args_len as usize;
        if len > SUPERVISOR_ARGS_CAPACITY || self.args[len..].iter().any(|&b| b != 0) {
            return Err(Self::bad("args"));
        }
        if len == 0 {
            return Ok(Vec::new());
        }
        if self.args[len - 1] != 0 {
            return Err(Self::bad("args"));
        }
        self.args[..len - 1]
            .split(|&b| b == 0)
            .map(|a| {
                core::str::from_utf8(a)
                    .map(str::to_owned)
                    .map_err(|_| Self::bad("args"))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WireSample;

    #[test]
    fn args_round_trip_and_bad_input_is_refused() {
        let args = vec!["--watchdog".to_string(), "5".to_string(), String::new()];
        let r = SupervisorRequest::swap_hal("sim", &args, 7).unwrap();
        assert_eq!(r.backend_name().unwrap(), "sim");
        assert_eq!(r.arg_list().unwrap(), args);
        assert!(r.check().is_ok());
        let none = SupervisorRequest::swap_hal("sim", &[], 0).unwrap();
        assert!(none.arg_list().unwrap().is_empty());
        assert!(SupervisorRequest::swap_hal("", &[], 0).is_err());
        let long = vec!["x".repeat(SUPERVISOR_ARGS_CAPACITY)];
        assert!(matches!(
            SupervisorRequest::swap_hal("sim", &long, 0),
            Err(SupervisorRequestError::Args { .. })
        ));
        let mut bad = r;
        bad.request = 9;
        assert!(bad.check().is_err());
    }
}
