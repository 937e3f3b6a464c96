//! LZF decompression (Marc Lehmann's liblzf format), as used by PCL for `DATA binary_compressed`.
//!
//! # Format
//!
//! The compressed stream is a sequence of tokens, each starting with one control byte `c`:
//!
//! - `c < 32` — a **literal run**: the next `c + 1` bytes (1..=32) are copied to the output.
//! - `c >= 32` — a **back-reference**: `len = c >> 5` (1..=7); if `len == 7` one more byte is
//!   added to it (so up to 7 + 255). The copy length is `len + 2` (3..=264) bytes. The distance
//!   back from the current end of the output is `((c & 0x1f) << 8) + next_byte + 1` (1..=8192).
//!   Source and destination may overlap (distance < length), which repeats a short pattern,
//!   so the copy must proceed byte by byte in that case.
//!
//! There is no header or checksum in the stream itself: the uncompressed size travels separately
//! (PCL stores it in front of the payload), and decoding succeeds only if the stream produces
//! exactly that many bytes.
//!
//! # Why hand-written
//!
//! The decoder is under a hundred lines, so it does not justify a new dependency, and binding
//! the C liblzf would bring a C toolchain into the build and `unsafe` FFI, which this workspace
//! forbids. More importantly, the input comes from files: every literal run and back-reference
//! here is checked against both the remaining input and the declared output size, so a corrupt
//! file yields an [`LzfError`] instead of a panic or an out-of-bounds read. The fast paths
//! (fixed-size wild copies into the not-yet-written tail of the buffer) stay in safe slice code.

use std::fmt;

/// Largest output one input byte can produce: a 3-byte long back-reference emits 264 bytes.
/// Any declared size above `88 × input length` is impossible, which lets the caller refuse to
/// allocate for a corrupt size field before decoding anything.
const MAX_EXPANSION: usize = 88;

/// Why an LZF stream could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum LzfError {
    /// The declared output size cannot come from this much input.
    ImpossibleSize { input: usize, output: usize },
    /// A token needs more input bytes than remain.
    InputEnds { at: usize },
    /// A literal run or back-reference would write past the declared output size.
    OutputOverflow { at: usize, declared: usize },
    /// A back-reference points before the start of the output.
    BadReference {
        at: usize,
        distance: usize,
        produced: usize,
    },
    /// The stream ended before producing the declared number of bytes.
    OutputShort { produced: usize, declared: usize },
}

impl fmt::Display for LzfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ImpossibleSize { input, output } => write!(
                f,
                "declared uncompressed size {output} bytes is impossible for {input} compressed \
                 bytes (LZF expands at most {MAX_EXPANSION}×)"
            ),
            Self::InputEnds { at } => {
                write!(f, "LZF stream ends in the middle of a token at byte {at}")
            }
            Self::OutputOverflow { at, declared } => write!(
                f,
                "LZF token at byte {at} would produce more than the declared {declared} bytes"
            ),
            Self::BadReference {
                at,
                distance,
                produced,
            } => write!(
                f,
                "LZF back-reference at byte {at} reaches {distance} bytes back but only \
                 {produced} bytes have been produced"
            ),
            Self::OutputShort { produced, declared } => write!(
                f,
                "LZF stream produced {produced} bytes but {declared} were declared"
            ),
        }
    }
}

/// Decompresses `input`, which must decode to exactly `out_len` bytes.
///
/// The output buffer is reserved up front only after checking that `out_len` is achievable from
/// `input.len()` bytes, so a corrupt size cannot trigger a huge allocation.
pub(crate) fn decompress(input: &[u8], out_len: usize) -> Result<Vec<u8>, LzfError> {
    if out_len > input.len().saturating_mul(MAX_EXPANSION) {
        return Err(LzfError::ImpossibleSize {
            input: input.len(),
            output: out_len,
        });
    }
    // Zero-filled up front (cheap: fresh pages from the allocator) so that every copy below is a
    // slice-to-slice memcpy rather than a per-byte push.
    let mut out = vec![0u8; out_len];
    let mut op = 0usize; // bytes produced so far
    let mut ip = 0usize;
    while let Some(&ctrl) = input.get(ip) {
        let at = ip;
        ip += 1;
        let ctrl = usize::from(ctrl);
        if ctrl < 32 {
            let len = ctrl + 1;
            if ip + len > input.len() {
                return Err(LzfError::InputEnds { at });
            }
            if op + len > out_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    declared: out_len,
                });
            }
            if let (Some(src), Some(dst)) = (input.get(ip..ip + 32), out.get_mut(op..op + 32)) {
                // Fast path: a fixed 32-byte copy compiles to a few vector moves instead of a
                // memcpy call. Bytes past `len` land in the not-yet-produced tail and are
                // overwritten by later tokens (the final `op == out_len` check guarantees that
                // every byte is eventually produced for real).
                dst.copy_from_slice(src);
            } else if let (Some(src), Some(dst)) =
                (input.get(ip..ip + len), out.get_mut(op..op + len))
            {
                dst.copy_from_slice(src);
            }
            ip += len;
            op += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(ip).ok_or(LzfError::InputEnds { at })?);
                ip += 1;
            }
            let len = len + 2;
            let low = usize::from(*input.get(ip).ok_or(LzfError::InputEnds { at })?);
            ip += 1;
            let distance = ((ctrl & 0x1f) << 8) + low + 1;
            let start = op.checked_sub(distance).ok_or(LzfError::BadReference {
                at,
                distance,
                produced: op,
            })?;
            if op + len > out_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    declared: out_len,
                });
            }
            let rounded = len.next_multiple_of(16);
            if distance >= 16 && op + rounded <= out_len {
                // Fast path: fixed 16-byte moves. With distance ≥ 16 every chunk reads only bytes
                // already produced; the overshoot past `len` is overwritten by later tokens.
                for k in (0..rounded).step_by(16) {
                    out.copy_within(start + k..start + k + 16, op + k);
                }
            } else if distance >= len {
                // Source and destination are disjoint: one copy.
                out.copy_within(start..start + len, op);
            } else {
                // Overlapping: the output repeats the last `distance` bytes. Everything from
                // `start` to the write position has that period, so each pass may copy as much
                // as has been written since `start` (keeping `done` a multiple of `distance`),
                // which doubles the chunk each time instead of copying byte by byte.
                let mut done = 0usize;
                while done < len {
                    let chunk = (len - done).min(distance + done);
                    out.copy_within(start..start + chunk, op + done);
                    done += chunk;
                }
            }
            op += len;
        }
    }
    if op == out_len {
        Ok(out)
    } else {
        Err(LzfError::OutputShort {
            produced: op,
            declared: out_len,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn empty_stream_gives_empty_output() {
        assert_eq!(decompress(&[], 0).unwrap(), Vec::<u8>::new());
    }

    #[test]
    fn literal_runs() {
        assert_eq!(decompress(&[0x02, b'a', b'b', b'c'], 3).unwrap(), b"abc");
        // Two runs back to back, the first of maximal length 32.
        let mut input = vec![31u8];
        input.extend(0..32u8);
        input.extend([0x01, 0xaa, 0xbb]);
        let out = decompress(&input, 34).unwrap();
        assert_eq!(
            out.get(..32).unwrap(),
            (0..32u8).collect::<Vec<_>>().as_slice()
        );
        assert_eq!(out.get(32..).unwrap(), &[0xaa, 0xbb]);
    }

    #[test]
    fn short_back_reference() {
        // "abc" then copy 3 bytes from 3 back: ctrl = (3-2)<<5 | 0, offset byte = 3-1.
        assert_eq!(
            decompress(&[0x02, b'a', b'b', b'c', 0x20, 0x02], 6).unwrap(),
            b"abcabc"
        );
        // Maximal short length: 6+2 = 8 bytes, disjoint source.
        let input = [0x07, 1, 2, 3, 4, 5, 6, 7, 8, 0xc0, 0x07];
        assert_eq!(
            decompress(&input, 16).unwrap(),
            [1, 2, 3, 4, 5, 6, 7, 8, 1, 2, 3, 4, 5, 6, 7, 8]
        );
    }

    #[test]
    fn overlapping_copy_repeats_a_run() {
        // "a" then copy 6 bytes from distance 1 → 7 × 'a'.
        assert_eq!(
            decompress(&[0x00, b'a', 0x80, 0x00], 7).unwrap(),
            b"aaaaaaa"
        );
        // "ab" then copy 5 bytes from distance 2 → "abababa".
        assert_eq!(
            decompress(&[0x01, b'a', b'b', 0x60, 0x01], 7).unwrap(),
            b"abababa"
        );
    }

    #[test]
    fn long_back_reference() {
        // "ab" then a long reference: len = 7 + 89, copied 96 + 2 = 98 bytes from distance 2.
        let out = decompress(&[0x01, b'a', b'b', 0xe0, 89, 0x01], 100).unwrap();
        assert_eq!(out.len(), 100);
        assert!(out.chunks_exact(2).all(|c| c == b"ab"));
        // Longest possible copy: 7 + 255 + 2 = 264 bytes.
        let out = decompress(&[0x00, 0x55, 0xe0, 0xff, 0x00], 265).unwrap();
        assert!(out.iter().all(|&b| b == 0x55));
    }

    #[test]
    fn far_back_reference_uses_high_offset_bits() {
        // 300 literal bytes (10 runs of 30), then copy 3 bytes from distance 300:
        // distance - 1 = 299 = 0x12b → ctrl = (1 << 5) | 0x01, low byte 0x2b.
        let data: Vec<u8> = (0..300u32).map(|i| (i * 7 % 251) as u8).collect();
        let mut input = Vec::new();
        for chunk in data.chunks(30) {
            input.push(29);
            input.extend_from_slice(chunk);
        }
        input.extend([0x21, 0x2b]);
        let out = decompress(&input, 303).unwrap();
        assert_eq!(out.get(..300).unwrap(), data.as_slice());
        assert_eq!(out.get(300..).unwrap(), data.get(..3).unwrap());
    }

    #[test]
    fn reference_before_start_is_an_error() {
        assert!(matches!(
            decompress(&[0x20, 0x05], 3),
            Err(LzfError::BadReference { .. })
        ));
        // One byte produced, reference reaches two back.
        assert!(matches!(
            decompress(&[0x00, b'a', 0x20, 0x01], 4),
            Err(LzfError::BadReference {
                at: 2,
                distance: 2,
                produced: 1
            })
        ));
    }

    #[test]
    fn truncated_tokens_are_errors() {
        // Literal run claims 6 bytes, only 1 present.
        assert_eq!(
            decompress(&[0x05, b'a'], 6),
            Err(LzfError::InputEnds { at: 0 })
        );
        // Long reference missing its length byte, then missing its offset byte.
        assert_eq!(
            decompress(&[0x00, b'a', 0xe0], 20),
            Err(LzfError::InputEnds { at: 2 })
        );
        assert_eq!(
            decompress(&[0x00, b'a', 0xe0, 0x01], 20),
            Err(LzfError::InputEnds { at: 2 })
        );
        // Short reference missing its offset byte.
        assert_eq!(
            decompress(&[0x00, b'a', 0x20], 4),
            Err(LzfError::InputEnds { at: 2 })
        );
    }

    #[test]
    fn output_size_is_enforced() {
        // Produces 7 bytes, 5 declared.
        assert!(matches!(
            decompress(&[0x00, b'a', 0x80, 0x00], 5),
            Err(LzfError::OutputOverflow { .. })
        ));
        // Literal run overflowing.
        assert!(matches!(
            decompress(&[0x02, 1, 2, 3], 2),
            Err(LzfError::OutputOverflow { .. })
        ));
        // Produces 3 bytes, 4 declared.
        assert_eq!(
            decompress(&[0x02, 1, 2, 3], 4),
            Err(LzfError::OutputShort {
                produced: 3,
                declared: 4
            })
        );
    }

    #[test]
    fn impossible_size_is_refused_before_allocating() {
        let err = decompress(&[0x00, 1], usize::MAX).unwrap_err();
        assert!(matches!(err, LzfError::ImpossibleSize { .. }));
        assert!(err.to_string().contains("impossible"), "{err}");
    }

    /// The plainest possible decoder, byte by byte, to check the fast paths against.
    fn reference(input: &[u8]) -> Option<Vec<u8>> {
        let mut out = Vec::new();
        let mut ip = 0;
        while ip < input.len() {
            let ctrl = usize::from(input[ip]);
            ip += 1;
            if ctrl < 32 {
                out.extend_from_slice(input.get(ip..ip + ctrl + 1)?);
                ip += ctrl + 1;
            } else {
                let mut len = ctrl >> 5;
                if len == 7 {
                    len += usize::from(*input.get(ip)?);
                    ip += 1;
                }
                let d = ((ctrl & 0x1f) << 8) + usize::from(*input.get(ip)?) + 1;
                ip += 1;
                let start = out.len().checked_sub(d)?;
                for k in 0..len + 2 {
                    out.push(out[start + k]);
                }
            }
        }
        Some(out)
    }

    #[test]
    fn random_valid_streams_match_the_reference() {
        // Random token sequences mixing all token kinds and distances (1 to far), including
        // ones ending right at the output's end so the no-slack fallbacks run too.
        let mut state = 0xdead_beef_u32;
        let mut rnd = |m: usize| {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as usize % m
        };
        for _ in 0..300 {
            let mut stream = Vec::new();
            let mut produced = 0usize;
            for _ in 0..rnd(60) + 1 {
                if produced == 0 || rnd(3) == 0 {
                    let len = rnd(32) + 1;
                    stream.push((len - 1) as u8);
                    for _ in 0..len {
                        stream.push(rnd(4) as u8); // few symbols: plenty of repeats
                    }
                    produced += len;
                } else {
                    let d = match rnd(3) {
                        0 => rnd(produced.min(16)) + 1,
                        _ => rnd(produced.min(8192)) + 1,
                    };
                    let len = if rnd(2) == 0 {
                        rnd(7) + 1
                    } else {
                        7 + rnd(256)
                    };
                    let code = len.min(7);
                    stream.push(((code << 5) | ((d - 1) >> 8)) as u8);
                    if code == 7 {
                        stream.push((len - 7) as u8);
                    }
                    stream.push(((d - 1) & 0xff) as u8);
                    produced += len + 2;
                }
            }
            let want = reference(&stream).unwrap();
            assert_eq!(want.len(), produced);
            assert_eq!(decompress(&stream, produced).unwrap(), want);
        }
    }

    #[test]
    fn arbitrary_garbage_never_panics() {
        // A small deterministic fuzz: every outcome is fine except a panic.
        let mut state = 0x1234_5678_u32;
        for _ in 0..2000 {
            let mut buf = Vec::new();
            for _ in 0..(state % 40) {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                buf.push((state >> 24) as u8);
            }
            let _ = decompress(&buf, (state % 300) as usize);
        }
    }
}
