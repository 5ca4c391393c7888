//! `ConfigRequest` and `ConfigReply`: the controller's live configuration,
//! tools ↔ controller (`pliant set gains`, `pliant set law`, `pliant config
//! show --live`).
//!
//! A change travels as TOML text: the keys of the `[controller]` table to
//! replace (e.g. `[gains]\nkp = 30.0`), merged over what the controller runs
//! now by the rule of every Pliant configuration and validated by the same
//! code as a file. Text keeps the contract independent of the law: any
//! parameter of any law, no per-parameter codes.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for the TOML text of a request or a reply, UTF-8,
/// NUL-padded: a complete configuration of a 16-joint arm with full 16×16
/// gain matrices fits.
pub const CONFIG_TEXT_CAPACITY: usize = 16384;

sample! {
    /// A request to the controller's configuration service.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
    #[type_name("pliant/ConfigRequest/v1")]
    pub struct ConfigRequest {
        /// Counter of the requesting tool, never 0: the reply carries it back.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the request was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// Identifies the requesting tool (e.g. its pid and start time), so it
        /// can pick its reply among those of other tools.
        pub client_id: u64,
        /// [`ConfigRequest::SHOW`] (1) or [`ConfigRequest::CHANGE`] (2).
        pub op: u32,
        /// Bytes of `text` in use.
        pub text_len: u32,
        /// CHANGE: the `[controller]` keys to replace, TOML; SHOW: empty.
        pub text: [u8; CONFIG_TEXT_CAPACITY],
    }
}

impl Default for ConfigRequest {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            client_id: 0,
            op: 0,
            text_len: 0,
            text: [0; CONFIG_TEXT_CAPACITY],
        }
    }
}

wire_sample!(ConfigRequest, |s| {
    let sample = <ConfigRequest as super::WireSample>::TYPE_NAME;
    if s.op != ConfigRequest::SHOW && s.op != ConfigRequest::CHANGE {
        return Err(WireError::UnknownCode {
            sample,
            field: "op",
            value: s.op,
            accepted: "1 = show, 2 = change",
        });
    }
    text(sample, "text", &s.text, s.text_len).map(|_| ())
});

/// The text does not fit a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "configuration text of {len} bytes: at most {CONFIG_TEXT_CAPACITY} bytes fit a request (give fewer keys per call)"
)]
pub struct ConfigTextTooLong {
    /// Bytes of the text given.
    pub len: usize,
}

impl ConfigRequest {
    /// Ask for the configuration the controller runs now.
    pub const SHOW: u32 = 1;
    /// Change the keys given in `text`.
    pub const CHANGE: u32 = 2;

    /// A request `op` with `text` (seq, stamp and client id are the caller's).
    pub fn new(op: u32, text: &str) -> Result<Self, ConfigTextTooLong> {
        let mut r = Self {
            op,
            ..Self::default()
        };
        r.text_len = fill(&mut r.text, text)?;
        Ok(r)
    }

    /// The request's text, or an error when it is not NUL-padded UTF-8.
    pub fn text(&self) -> Result<&str, WireError> {
        text(
            <Self as super::WireSample>::TYPE_NAME,
            "text",
            &self.text,
            self.text_len,
        )
    }
}

sample! {
    /// The controller's answer to one [`ConfigRequest`].
    ///
    /// An accepted change applied while the controller runs carries the torque
    /// figures of the handover: the new law is blended in over `blend_periods`
    /// periods, and the largest period-to-period change of τ_c during the blend
    /// (`tau_step_max`) is reported next to the largest one in the
    /// `window_periods` periods before the change (`tau_step_normal`).
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("pliant/ConfigReply/v1")]
    pub struct ConfigReply {
        /// Reply counter of the controller, 1 for its first reply.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the reply was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// `client_id` of the request answered.
        pub client_id: u64,
        /// `seq` of the request answered.
        pub request_seq: u64,
        /// The first sensor sample the new law answered (0: not applied while
        /// running; it runs from the next start).
        pub sensor_seq: u64,
        /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints and the blend's periods, Nm.
        #[unit = "Nm"]
        pub tau_step_max: f64,
        /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints in the `window_periods`
        /// periods before the change, Nm.
        #[unit = "Nm"]
        pub tau_step_normal: f64,
        /// Largest |τ_new,i − τ_old,i| at the change, Nm: what the blend spread.
        #[unit = "Nm"]
        pub tau_gap: f64,
        /// [`ConfigReply::ACCEPTED`] (1) or [`ConfigReply::REFUSED`] (2).
        pub verdict: u32,
        /// [`ConfigReply::APPLIED`] (1; running: handed over at a period
        /// boundary), [`ConfigReply::DEFERRED`] (2; not running: from the next
        /// start) or 0
        /// (a SHOW, or refused).
        pub applied: u32,
        /// Periods over which the new law's command was blended in.
        pub blend_periods: u32,
        /// Periods of the window before the change that `tau_step_normal` covers.
        pub window_periods: u32,
        /// Reserved, 0.
        pub reserved: u32,
        /// Bytes of `text` in use.
        pub text_len: u32,
        /// Accepted: the configuration the controller runs now, complete, TOML;
        /// refused: why (the key, the value, the accepted range).
        pub text: [u8; CONFIG_TEXT_CAPACITY],
    }
}

impl Default for ConfigReply {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            client_id: 0,
            request_seq: 0,
            sensor_seq: 0,
            tau_step_max: 0.0,
            tau_step_normal: 0.0,
            tau_gap: 0.0,
            verdict: 0,
            applied: 0,
            blend_periods: 0,
            window_periods: 0,
            reserved: 0,
            text_len: 0,
            text: [0; CONFIG_TEXT_CAPACITY],
        }
    }
}

wire_sample!(ConfigReply, |s| {
    let sample = <ConfigReply as super::WireSample>::TYPE_NAME;
    if s.verdict != ConfigReply::ACCEPTED && s.verdict != ConfigReply::REFUSED {
        return Err(WireError::UnknownCode {
            sample,
            field: "verdict",
            value: s.verdict,
            accepted: "1 = accepted, 2 = refused",
        });
    }
    text(sample, "text", &s.text, s.text_len).map(|_| ())
});

impl ConfigReply {
    /// The request was carried out.
    pub const ACCEPTED: u32 = 1;
    /// The request was refused; nothing changed.
    pub const REFUSED: u32 = 2;
    /// The change was handed over while running.
    pub const APPLIED: u32 = 1;
    /// The change takes effect at the next start (the controller was not running).
    pub const DEFERRED: u32 = 2;

    /// Sets the verdict and the text (cut at a character boundary to
    /// [`CONFIG_TEXT_CAPACITY`] bytes).
    pub fn set(&mut self, verdict: u32, text: &str) {
        self.verdict = verdict;
        let mut take = text.len().min(CONFIG_TEXT_CAPACITY);
        while !text.is_char_boundary(take) {
            take -= 1;
        }
        self.text_len = fill(&mut self.text, &text[..take]).expect("cut to capacity");
    }

    /// Whether the request was carried out.
    pub fn accepted(&self) -> bool {
        self.verdict == Self::ACCEPTED
    }

    /// The reply's text, or an error when it is not NUL-padded UTF-8.
    pub fn text(&self) -> Result<&str, WireError> {
        text(
            <Self as super::WireSample>::TYPE_NAME,
            "text",
            &self.text,
            self.text_len,
        )
    }
}

fn fill(buf: &mut [u8; CONFIG_TEXT_CAPACITY], s: &str) -> Result<u32, ConfigTextTooLong> {
    if s.len() > CONFIG_TEXT_CAPACITY {
        return Err(ConfigTextTooLong { len: s.len() });
    }
    buf.fill(0);
    buf[..s.len()].copy_from_slice(s.as_bytes());
    Ok(s.len() as u32)
}

fn text<'a>(
    sample: &'static str,
    field: &'static str,
    buf: &'a [u8; CONFIG_TEXT_CAPACITY],
    len: u32,
) -> Result<&'a str, WireError> {
    let bad = || WireError::InvalidText { sample, field };
    let len = len as usize;
    if len > CONFIG_TEXT_CAPACITY || buf[len..].iter().any(|&b| b != 0) {
        return Err(bad());
    }
    core::str::from_utf8(&buf[..len]).map_err(|_| bad())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WireSample;

    #[test]
    fn request_round_trip_and_checks() {
        let r = ConfigRequest::new(ConfigRequest::CHANGE, "[gains]\nkp = 30.0\n").unwrap();
        assert_eq!(r.text().unwrap(), "[gains]\nkp = 30.0\n");
        assert!(r.check().is_ok());
        let mut bad = r;
        bad.op = 7;
        assert!(bad.check().unwrap_err().to_string().contains("op"));
        let long = "x".repeat(CONFIG_TEXT_CAPACITY + 1);
        let e = ConfigRequest::new(ConfigRequest::CHANGE, &long).unwrap_err();
        assert!(e.to_string().contains("16384"), "{e}");
    }

    #[test]
    fn reply_text_is_cut_at_a_character_boundary() {
        let mut r = ConfigReply::default();
        let s = "é".repeat(CONFIG_TEXT_CAPACITY);
        r.set(ConfigReply::REFUSED, &s);
        assert!(r.text_len as usize <= CONFIG_TEXT_CAPACITY);
        assert!(r.text().unwrap().chars().all(|c| c == 'é'));
        assert!(!r.accepted());
        assert!(r.check().is_ok());
    }
}
