//! `SetpointReply`: the controller's answer to one setpoint, controller →
//! tools.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for the refusal message, UTF-8, NUL-padded.
pub const SETPOINT_REPLY_MESSAGE_CAPACITY: usize = 480;

sample! {
    /// Whether the controller took a setpoint, and if not, why: the message
    /// names the bound (field, value, accepted range). A tool that published
    /// the setpoint waits for the reply whose [`SetpointReply::setpoint_seq`] is its
    /// setpoint's `seq`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
    #[type_name("pliant/SetpointReply/v1")]
    pub struct SetpointReply {
        /// Reply counter of the controller, 1 for its first reply.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the reply was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// `seq` of the setpoint answered (0: a sample that could not be decoded).
        pub setpoint_seq: u64,
        /// [`SetpointReply::ACCEPTED`] (1) or [`SetpointReply::REFUSED`] (2).
        pub verdict: u32,
        /// Bytes of `message` in use.
        pub message_len: u32,
        /// Why it was refused (empty when accepted), UTF-8, NUL-padded.
        pub message: [u8; SETPOINT_REPLY_MESSAGE_CAPACITY],
    }
}

impl Default for SetpointReply {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            setpoint_seq: 0,
            verdict: 0,
            message_len: 0,
            message: [0; SETPOINT_REPLY_MESSAGE_CAPACITY],
        }
    }
}

wire_sample!(SetpointReply, |s| {
    if s.verdict != SetpointReply::ACCEPTED && s.verdict != SetpointReply::REFUSED {
        return Err(WireError::UnknownCode {
            sample: <SetpointReply as super::WireSample>::TYPE_NAME,
            field: "verdict",
            value: s.verdict,
            accepted: "1 = accepted, 2 = refused",
        });
    }
    s.text().map(|_| ())
});

/// Writes into the message buffer, cutting at a character boundary when it
/// is full (allocates nothing).
struct MessageWriter<'a> {
    buf: &'a mut [u8; SETPOINT_REPLY_MESSAGE_CAPACITY],
    len: usize,
}

impl core::fmt::Write for MessageWriter<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let room = SETPOINT_REPLY_MESSAGE_CAPACITY - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        self.buf[self.len..self.len + take].copy_from_slice(&s.as_bytes()[..take]);
        self.len += take;
        Ok(())
    }
}

impl SetpointReply {
    /// The setpoint is the new goal.
    pub const ACCEPTED: u32 = 1;
    /// The setpoint was refused; the previous goal stays.
    pub const REFUSED: u32 = 2;

    /// Fills the reply to setpoint `setpoint_seq` in place: accepted when
    /// `refusal` is `None`, else refused with its text (cut to
    /// [`SETPOINT_REPLY_MESSAGE_CAPACITY`] bytes). Allocates nothing, so a
    /// control loop can answer. `seq` and `stamp_ns` are the caller's.
    pub fn fill(&mut self, setpoint_seq: u64, refusal: Option<&dyn core::fmt::Display>) {
        self.setpoint_seq = setpoint_seq;
        self.message = [0; SETPOINT_REPLY_MESSAGE_CAPACITY];
        let mut w = MessageWriter {
            buf: &mut self.message,
            len: 0,
        };
        match refusal {
            None => self.verdict = Self::ACCEPTED,
            Some(why) => {
                self.verdict = Self::REFUSED;
                // MessageWriter never fails; a Display that does leaves
                // what it wrote so far.
                let _ = core::fmt::write(&mut w, format_args!("{why}"));
            }
        }
        self.message_len = w.len as u32;
    }

    /// Whether the setpoint was accepted.
    pub fn accepted(&self) -> bool {
        self.verdict == Self::ACCEPTED
    }

    /// The refusal message (empty when accepted), or an error when the
    /// buffer is not NUL-padded UTF-8.
    pub fn text(&self) -> Result<&str, WireError> {
        let bad = || WireError::InvalidText {
            sample: <Self as super::WireSample>::TYPE_NAME,
            field: "message",
        };
        let len = self.message_len as usize;
        if len > SETPOINT_REPLY_MESSAGE_CAPACITY || self.message[len..].iter().any(|&b| b != 0) {
            return Err(bad());
        }
        core::str::from_utf8(&self.message[..len]).map_err(|_| bad())
    }
}
