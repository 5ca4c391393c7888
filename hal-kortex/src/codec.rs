//! Frame encode/decode and the TCP stream framing.
//!
//! A frame is the protobuf `Frame { Header header = 1; bytes payload = 2; }`.
//! On UDP one datagram carries one encoded frame. On TCP each frame is
//! preceded by a 12-byte prefix: the 8-byte magic [`TCP_MAGIC`] and the
//! frame's length in bytes as a big-endian `u32` (the length counts the
//! frame only, not the prefix).
//!
//! Encoders append to a caller-owned `Vec<u8>`, frames decode to a
//! borrowed payload and payloads into caller-owned messages, so that a loop
//! reusing them allocates nothing once capacities have grown to the frame
//! size. Decoders never panic: any
//! byte string gives a frame or a [`DecodeError`].

use prost::Message;

use super::header::{HeaderInfo, MAX_PAYLOAD_LEN};
use super::messages::Header;

/// The magic that opens every frame on the TCP stream ("\x07xEtRoK\x07").
pub const TCP_MAGIC: [u8; 8] = [0x07, 0x78, 0x45, 0x74, 0x52, 0x6F, 0x4B, 0x07];

/// Length of the TCP prefix: magic and big-endian `u32` length, bytes.
pub const TCP_PREFIX_LEN: usize = 12;

/// Default bound on one frame's length for [`TcpFramer`], bytes. The
/// servoing flow's frames are a few hundred bytes; 64 KiB also covers the
/// largest UDP datagram.
pub const DEFAULT_MAX_FRAME_LEN: usize = 64 * 1024;

/// Why bytes could not be turned into a frame or message.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than the structure needs.
    #[error("truncated {what}: need {needed} bytes, have {have}")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        have: usize,
    },
    /// The TCP prefix does not start with [`TCP_MAGIC`]; the stream is out
    /// of step and must be reconnected.
    #[error("bad TCP magic {found:02x?}, expected {TCP_MAGIC:02x?}")]
    BadMagic {
        /// The 8 bytes found where the magic should be.
        found: [u8; 8],
    },
    /// A declared length disagrees with the bytes present.
    #[error("{field} declares {declared} bytes but {actual} are present")]
    LengthMismatch {
        /// The length field (`payload_info.payloadLength`).
        field: &'static str,
        /// The declared length, bytes.
        declared: u32,
        /// The actual length, bytes.
        actual: usize,
    },
    /// A declared frame length exceeds the configured maximum.
    #[error("frame length {length} exceeds the maximum {max} bytes")]
    FrameTooLarge {
        /// The declared length, bytes.
        length: u32,
        /// The accepted maximum, bytes.
        max: usize,
    },
    /// `frame_info.frameType` is not one of 1, 2, 3, 5, 7, 8.
    #[error("unknown frame type {value} (accepted: 1, 2, 3, 5, 7, 8)")]
    UnknownFrameType {
        /// The 4-bit value found.
        value: u8,
    },
    /// `frame_info.headerVersion` is not the version this module speaks.
    #[error("unsupported header version {value}, expected {expected}")]
    UnsupportedHeaderVersion {
        /// The 4-bit value found.
        value: u8,
        /// The version accepted.
        expected: u8,
    },
    /// A `Frame` field arrived with the wrong protobuf wire type.
    #[error("{field} has wire type {wire_type}, expected 2 (length-delimited)")]
    UnexpectedWireType {
        /// The field (`Frame.header` or `Frame.payload`).
        field: &'static str,
        /// The wire type found.
        wire_type: u8,
    },
    /// The frame has no `header` field.
    #[error("frame has no header")]
    MissingHeader,
    /// The bytes are not a valid protobuf encoding of `message`.
    #[error("invalid protobuf for {message}: {source}")]
    Protobuf {
        /// The message type being decoded.
        message: &'static str,
        /// prost's description.
        source: prost::DecodeError,
    },
}

/// Why a frame could not be encoded.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A header value does not fit its bit field.
    #[error("header field {field} = {value} is out of range 0..={max}")]
    FieldOutOfRange {
        /// The bit field.
        field: &'static str,
        /// The value given.
        value: u32,
        /// The largest value the field holds.
        max: u32,
    },
}

/// Appends one encoded frame (header for `info`, `payload` encoded) to
/// `out`; returns the number of bytes appended. `payloadLength` is set to
/// the payload's encoded length.
pub fn encode_frame<M: Message>(
    info: &HeaderInfo,
    payload: &M,
    out: &mut Vec<u8>,
) -> Result<usize, EncodeError> {
    let start = out.len();
    let payload_len = payload.encoded_len();
    if payload_len > MAX_PAYLOAD_LEN {
        return Err(EncodeError::FieldOutOfRange {
            field: "payloadLength",
            value: u32::try_from(payload_len).unwrap_or(u32::MAX),
            max: MAX_PAYLOAD_LEN as u32,
        });
    }
    let header = info.pack(payload_len)?;
    // Frame field 1 (header, length-delimited): key (1 << 3) | 2.
    out.push(0x0A);
    header
        .encode_length_delimited(out)
        .expect("Vec<u8> grows on demand");
    // Frame field 2 (payload, length-delimited): key (2 << 3) | 2. An empty
    // bytes field is omitted, as every proto3 encoder does.
    if payload_len > 0 {
        out.push(0x12);
        payload
            .encode_length_delimited(out)
            .expect("Vec<u8> grows on demand");
    }
    Ok(out.len() - start)
}

/// Appends one frame wrapped for the TCP stream (magic, big-endian length,
/// frame) to `out`; returns the number of bytes appended.
pub fn encode_tcp_frame<M: Message>(
    info: &HeaderInfo,
    payload: &M,
    out: &mut Vec<u8>,
) -> Result<usize, EncodeError> {
    let start = out.len();
    out.extend_from_slice(&TCP_MAGIC);
    out.extend_from_slice(&[0; 4]);
    let n = match encode_frame(info, payload, out) {
        Ok(n) => n,
        Err(e) => {
            out.truncate(start);
            return Err(e);
        }
    };
    // n <= 12 + 5 + MAX_PAYLOAD_LEN + ..., far below u32::MAX.
    let len = (n as u32).to_be_bytes();
    out[start + 8..start + 12].copy_from_slice(&len);
    Ok(out.len() - start)
}

/// Decodes one frame from `bytes` and checks its header: version, frame
/// type and that `payloadLength` equals the payload's length. Returns the
/// header and the payload, borrowed from `bytes`.
///
/// The `Frame` message is walked by hand rather than through prost's
/// derived decoder, because prost copies a `bytes` field through a freshly
/// allocated buffer; this way decoding allocates nothing. Protobuf rules
/// are kept: unknown fields are skipped, a repeated `header` is merged and
/// the last `payload` wins.
pub fn decode_frame(bytes: &[u8]) -> Result<(HeaderInfo, &[u8]), DecodeError> {
    use prost::encoding::{DecodeContext, WireType, decode_key, decode_varint, skip_field};
    let pb = |source| DecodeError::Protobuf {
        message: "Kinova.Api.Frame",
        source,
    };
    let mut buf = bytes;
    let mut header: Option<Header> = None;
    let mut payload: &[u8] = &[];
    while !buf.is_empty() {
        let (tag, wire_type) = decode_key(&mut buf).map_err(pb)?;
        match (tag, wire_type) {
            (1 | 2, WireType::LengthDelimited) => {
                let len = decode_varint(&mut buf).map_err(pb)?;
                if len > buf.len() as u64 {
                    return Err(DecodeError::Truncated {
                        what: if tag == 1 {
                            "Frame.header"
                        } else {
                            "Frame.payload"
                        },
                        needed: usize::try_from(len).unwrap_or(usize::MAX),
                        have: buf.len(),
                    });
                }
                let (field, rest) = buf.split_at(len as usize);
                buf = rest;
                if tag == 1 {
                    header
                        .get_or_insert_with(Header::default)
                        .merge(field)
                        .map_err(|source| DecodeError::Protobuf {
                            message: "Kinova.Api.Header",
                            source,
                        })?;
                } else {
                    payload = field;
                }
            }
            (1 | 2, _) => {
                return Err(DecodeError::UnexpectedWireType {
                    field: if tag == 1 {
                        "Frame.header"
                    } else {
                        "Frame.payload"
                    },
                    wire_type: wire_type as u8,
                });
            }
            _ => skip_field(wire_type, tag, &mut buf, DecodeContext::default()).map_err(pb)?,
        }
    }
    let header = header.ok_or(DecodeError::MissingHeader)?;
    let (info, declared) = HeaderInfo::unpack(&header)?;
    if declared as usize != payload.len() {
        return Err(DecodeError::LengthMismatch {
            field: "payload_info.payloadLength",
            declared,
            actual: payload.len(),
        });
    }
    Ok((info, payload))
}

/// Decodes a payload into `msg` (cleared first, capacity kept); `name` is
/// the protobuf type for the error message.
pub fn decode_payload<M: Message>(
    payload: &[u8],
    name: &'static str,
    msg: &mut M,
) -> Result<(), DecodeError> {
    msg.clear();
    msg.merge(payload).map_err(|source| DecodeError::Protobuf {
        message: name,
        source,
    })
}

/// Reads the TCP prefix at the start of `bytes`: checks the magic and
/// returns the frame length it declares (bytes after the prefix).
pub fn parse_tcp_prefix(bytes: &[u8]) -> Result<u32, DecodeError> {
    if bytes.len() < TCP_PREFIX_LEN {
        return Err(DecodeError::Truncated {
            what: "TCP prefix",
            needed: TCP_PREFIX_LEN,
            have: bytes.len(),
        });
    }
    let mut found = [0; 8];
    found.copy_from_slice(&bytes[..8]);
    if found != TCP_MAGIC {
        return Err(DecodeError::BadMagic { found });
    }
    Ok(u32::from_be_bytes([
        bytes[8], bytes[9], bytes[10], bytes[11],
    ]))
}

/// Accumulates bytes read from the TCP stream and yields whole frames.
///
/// ```
/// use hal_kortex::{TcpFramer, encode_tcp_frame, HeaderInfo, rpc, messages::Empty};
/// let mut wire = Vec::new();
/// encode_tcp_frame(&HeaderInfo::request(rpc::KEEP_ALIVE, 7, 1, 0), &Empty {}, &mut wire)?;
/// let mut framer = TcpFramer::new(1024);
/// framer.push(&wire[..5]);                       // a partial read
/// assert!(framer.next_frame()?.is_none());
/// framer.push(&wire[5..]);
/// assert_eq!(framer.next_frame()?.unwrap(), &wire[12..]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct TcpFramer {
    buf: Vec<u8>,
    /// Bytes at the front of `buf` already handed out by `next_frame`.
    consumed: usize,
    max_frame_len: usize,
}

impl TcpFramer {
    /// A framer refusing frames longer than `max_frame_len` bytes; the
    /// buffer is preallocated for one such frame and its prefix.
    pub fn new(max_frame_len: usize) -> Self {
        Self {
            buf: Vec::with_capacity(TCP_PREFIX_LEN + max_frame_len),
            consumed: 0,
            max_frame_len,
        }
    }

    /// The largest frame accepted, bytes.
    pub fn max_frame_len(&self) -> usize {
        self.max_frame_len
    }

    /// Bytes buffered and not yet returned as a frame.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.consumed
    }

    /// Drops the frame handed out last, moving the rest to the front.
    fn compact(&mut self) {
        if self.consumed > 0 {
            self.buf.drain(..self.consumed);
            self.consumed = 0;
        }
    }

    /// Appends bytes read from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.compact();
        self.buf.extend_from_slice(bytes);
    }

    /// Discards everything buffered (after an error, before reconnecting).
    pub fn reset(&mut self) {
        self.buf.clear();
        self.consumed = 0;
    }

    /// The next complete frame (without its prefix), `None` if more bytes
    /// are needed. The slice is valid until the next call. On error the
    /// stream is out of step: the buffer is discarded and the caller
    /// should reconnect.
    pub fn next_frame(&mut self) -> Result<Option<&[u8]>, DecodeError> {
        self.compact();
        let avail = self.buf.len();
        if avail < TCP_PREFIX_LEN {
            // Check the magic as soon as its bytes arrive, so garbage is
            // reported without waiting for a whole prefix.
            if self.buf[..avail.min(8)] != TCP_MAGIC[..avail.min(8)] {
                let mut found = [0; 8];
                found[..avail.min(8)].copy_from_slice(&self.buf[..avail.min(8)]);
                self.reset();
                return Err(DecodeError::BadMagic { found });
            }
            return Ok(None);
        }
        let length = match parse_tcp_prefix(&self.buf) {
            Ok(l) => l,
            Err(e) => {
                self.reset();
                return Err(e);
            }
        };
        if length as usize > self.max_frame_len {
            self.reset();
            return Err(DecodeError::FrameTooLarge {
                length,
                max: self.max_frame_len,
            });
        }
        let end = TCP_PREFIX_LEN + length as usize;
        if avail < end {
            return Ok(None);
        }
        self.consumed = end;
        Ok(Some(&self.buf[TCP_PREFIX_LEN..end]))
    }
}
