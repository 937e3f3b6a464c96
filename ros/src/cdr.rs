//! CDR as ROS 2 puts it on the wire: a 4-byte encapsulation header (`00 00` big-endian CDR,
//! `00 01` little-endian, then two option bytes), then the message in plain CDR (XCDR1), aligned
//! from the first byte after the header. The encoding itself is the `cdr-encoding` crate's
//! (RustDDS's, serde-based); this module adds the header and the errors.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};

/// The encapsulation header Cartomatic writes: plain CDR, little endian.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a CDR payload was not decoded.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CdrError {
    /// Shorter than the 4-byte header.
    #[error("CDR payload of {0} bytes: shorter than its 4-byte header")]
    NoHeader(usize),
    /// A representation other than plain CDR (PL_CDR, XCDR2 ...).
    #[error("CDR representation {0:#06x} is not plain CDR (0x0000 or 0x0001)")]
    Representation(u16),
    /// The payload ends before the message does.
    #[error("CDR payload cut short")]
    Truncated,
    /// A value the type cannot hold (a bad bool, bad UTF-8 ...).
    #[error("CDR payload malformed: {0}")]
    Malformed(String),
}

impl CdrError {
    /// The counter label of this error.
    pub fn kind(&self) -> &'static str {
        match self {
            CdrError::NoHeader(_) | CdrError::Truncated => "cdr_truncated",
            CdrError::Representation(_) => "cdr_representation",
            CdrError::Malformed(_) => "cdr_malformed",
        }
    }
}

fn map(e: cdr_encoding::Error) -> CdrError {
    match e {
        cdr_encoding::Error::Eof => CdrError::Truncated,
        other => CdrError::Malformed(other.to_string()),
    }
}

/// Decodes a message from `payload` (header included), borrowing its byte arrays.
pub fn decode<'a, T: Deserialize<'a>>(payload: &'a [u8]) -> Result<T, CdrError> {
    let (header, body) = payload
        .split_first_chunk::<4>()
        .ok_or(CdrError::NoHeader(payload.len()))?;
    let representation = u16::from_be_bytes([header[0], header[1]]);
    let decoded = match representation {
        0x0000 => cdr_encoding::from_bytes::<T, BigEndian>(body),
        0x0001 => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        other => return Err(CdrError::Representation(other)),
    };
    decoded.map(|(t, _)| t).map_err(map)
}

/// Encodes `msg` as little-endian plain CDR, header first.
pub fn encode<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = CDR_LE.to_vec();
    // Writing into a Vec fails only on a type serde cannot express in CDR (a map, say), which
    // none of this crate's messages is.
    if cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, msg).is_err() {
        out.truncate(CDR_LE.len());
    }
    out
}
