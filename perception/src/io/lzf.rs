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
//! Speed, and what the reader does with the output. The `lzf` crate (a pure-Rust port of
//! liblzf, the maintained choice) decodes these payloads at 0.75 GiB/s beside this decoder's
//! 1.01 GiB/s into a `Vec` and 1.16 GiB/s streaming (`cargo bench -p cartomatic-perception
//! --bench lzf`, BENCHMARKS.md), and it can only fill one whole buffer. [`decompress_to`]
//! hands the output on block by block from an L2-sized window, so the PCD reader writes the
//! points as they come and the 6 MB of field-major data never exist whole: that took the read
//! of a compressed Kinect frame from 16.3 to 6.1 ms. Binding the C liblzf would bring `unsafe`
//! FFI, which this workspace forbids. The input comes from files: every literal run and
//! back-reference is checked against the remaining input and the declared output size, so a
//! corrupt file yields an [`LzfError`] instead of a panic or an out-of-bounds read. The fast
//! paths (fixed-size copies into the window's unwritten part) stay in safe slice code.

use std::fmt;

/// Largest output one input byte can produce: a 3-byte long back-reference emits 264 bytes.
/// Any declared size above `88 × input length` is impossible, which lets the caller refuse to
/// allocate for a corrupt size field before decoding anything.
const MAX_EXPANSION: usize = 88;

/// Why an LZF stream could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LzfError {
    /// The declared output size cannot come from this much input.
    ImpossibleSize {
        /// Compressed bytes.
        input: usize,
        /// Declared uncompressed bytes.
        output: usize,
    },
    /// A token needs more input bytes than remain.
    InputEnds {
        /// Offset of the token in the input.
        at: usize,
    },
    /// A literal run or back-reference would write past the declared output size.
    OutputOverflow {
        /// Offset of the token in the input.
        at: usize,
        /// Declared uncompressed bytes.
        declared: usize,
    },
    /// A back-reference points before the start of the output.
    BadReference {
        /// Offset of the token in the input.
        at: usize,
        /// How far back it reaches.
        distance: usize,
        /// Bytes produced so far.
        produced: usize,
    },
    /// The stream ended before producing the declared number of bytes.
    OutputShort {
        /// Bytes produced.
        produced: usize,
        /// Declared uncompressed bytes.
        declared: usize,
    },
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

impl std::error::Error for LzfError {}

/// Decompresses `input`, which must decode to exactly `out_len` bytes.
///
/// The output buffer is reserved up front only after checking that `out_len` is achievable from
/// `input.len()` bytes, so a corrupt size cannot trigger a huge allocation.
pub fn decompress(input: &[u8], out_len: usize) -> Result<Vec<u8>, LzfError> {
    check_size(input, out_len)?;
    let mut out = Vec::with_capacity(out_len);
    decompress_to(input, out_len, |block| out.extend_from_slice(block))?;
    Ok(out)
}

/// Decompresses `input` (exactly `out_len` bytes) block by block: `sink` gets the output in
/// order, in pieces of about [`BLOCK`] bytes (the first up to 8 KB more), and nothing holds
/// the whole of it. A PCD
/// reader turns each piece into points at once, so the decompressed file never exists in
/// memory (issue #17: it was 6 MB per Kinect frame written, faulted in and read again).
///
/// On an error, `sink` has had the output up to some point; the caller discards it.
pub fn decompress_to(
    input: &[u8],
    out_len: usize,
    mut sink: impl FnMut(&[u8]),
) -> Result<(), LzfError> {
    check_size(input, out_len)?;
    // The window: the last HISTORY bytes (as far as a reference reaches), the block being
    // produced, and slack for the fixed-size copies' overshoot, so that no copy below needs
    // an end-of-buffer test.
    let mut win = vec![0u8; HISTORY + BLOCK + SLACK];
    let mut base = 0usize; // bytes produced before win[0]
    let mut op = 0usize; // write position in win
    let mut flushed = 0usize; // win[..flushed] has gone to the sink
    let mut ip = 0usize;
    while let Some(&ctrl) = input.get(ip) {
        let at = ip;
        ip += 1;
        let ctrl = usize::from(ctrl);
        let produced = base + op;
        if ctrl < 32 {
            let len = ctrl + 1;
            if produced + len > out_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    declared: out_len,
                });
            }
            if let (Some(src), Some(dst)) = (input.get(ip..ip + 32), win.get_mut(op..op + 32)) {
                // A fixed 32-byte copy is a few vector moves instead of a memcpy call; the
                // bytes past `len` land in the part of the window not produced yet.
                dst.copy_from_slice(src);
            } else if let (Some(src), Some(dst)) =
                (input.get(ip..ip + len), win.get_mut(op..op + len))
            {
                dst.copy_from_slice(src);
            } else {
                return Err(LzfError::InputEnds { at });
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
            if distance > produced {
                return Err(LzfError::BadReference {
                    at,
                    distance,
                    produced,
                });
            }
            if produced + len > out_len {
                return Err(LzfError::OutputOverflow {
                    at,
                    declared: out_len,
                });
            }
            copy_back(&mut win, op, distance, len);
            op += len;
        }
        if op >= HISTORY + BLOCK {
            sink(win.get(flushed..op).unwrap_or_default());
            win.copy_within(op - HISTORY..op, 0);
            base += op - HISTORY;
            op = HISTORY;
            flushed = HISTORY;
        }
    }
    if base + op != out_len {
        return Err(LzfError::OutputShort {
            produced: base + op,
            declared: out_len,
        });
    }
    sink(win.get(flushed..op).unwrap_or_default());
    Ok(())
}

/// How far back a reference reaches (bytes).
const HISTORY: usize = 8192;
/// Most bytes [`decompress_to`] hands its sink at once: with the history, the window stays in
/// the core's L2 cache.
pub const BLOCK: usize = 56 * 1024;
/// Room past a block for one token (264 bytes) and a copy's overshoot (32).
const SLACK: usize = 512;

/// Refuses a declared size no stream of `input.len()` bytes can produce.
fn check_size(input: &[u8], out_len: usize) -> Result<(), LzfError> {
    if out_len > input.len().saturating_mul(MAX_EXPANSION) {
        return Err(LzfError::ImpossibleSize {
            input: input.len(),
            output: out_len,
        });
    }
    Ok(())
}

/// Copies `len` bytes from `distance` back to `op` in the window (`op ≥ distance`, and room
/// for the overshoot, both checked by the caller), the LZ way: where the two overlap, the
/// output repeats the last `distance` bytes.
///
/// Most references of a Kinect cloud are short (3 to 8 bytes) and near (4 to 64 bytes back),
/// so the copy moves fixed-size chunks (16 or 8 bytes, inlined as one load and one store each)
/// rather than calling `memmove` for a few bytes. A chunk may run past `len` into the part of
/// the window not produced yet; later tokens overwrite it. A chunk reads only bytes already
/// produced: its source ends at least `step` bytes before its destination ends. For a period
/// shorter than 8 the copy reads from a whole number of periods back (`step`, 8 to 14 bytes),
/// which holds the same bytes once the first `step − distance` of them are written one by one.
#[inline(always)]
fn copy_back(win: &mut [u8], op: usize, distance: usize, len: usize) {
    let start = op - distance;
    if distance >= 16 {
        let mut k = 0;
        while k < len {
            win.copy_within(start + k..start + k + 16, op + k);
            k += 16;
        }
        return;
    }
    let step = if distance >= 8 {
        distance
    } else {
        distance * 8usize.div_ceil(distance)
    };
    let head = (step - distance).min(len);
    for k in 0..head {
        win[op + k] = win[start + k];
    }
    let mut k = head;
    while k < len {
        win.copy_within(op + k - step..op + k - step + 8, op + k);
        k += 8;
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

    /// A random valid stream of `tokens` tokens mixing every kind and distance.
    fn random_stream(tokens: usize, state: &mut u32) -> (Vec<u8>, usize) {
        let mut rnd = |m: usize| {
            *state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (*state >> 8) as usize % m
        };
        let mut stream = Vec::new();
        let mut produced = 0usize;
        for _ in 0..tokens {
            if produced == 0 || rnd(3) == 0 {
                let len = rnd(32) + 1;
                stream.push((len - 1) as u8);
                for _ in 0..len {
                    stream.push(rnd(4) as u8);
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
        (stream, produced)
    }

    #[test]
    fn long_streams_match_the_reference_across_blocks() {
        // Several windows' worth: references reach back across every block boundary.
        let mut state = 0x5eed_u32;
        for tokens in [5000, 9001] {
            let (stream, produced) = random_stream(tokens, &mut state);
            assert!(produced > 3 * BLOCK, "{produced}");
            let want = reference(&stream).unwrap();
            let mut pieces = Vec::new();
            let mut got = Vec::new();
            decompress_to(&stream, produced, |b| {
                pieces.push(b.len());
                got.extend_from_slice(b);
            })
            .unwrap();
            assert!(
                pieces.iter().all(|&n| n <= HISTORY + BLOCK + 264),
                "{pieces:?}"
            );
            assert!(pieces.len() > 3);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn random_valid_streams_match_the_reference() {
        // Short streams, many of them ending right at the output's end.
        let mut state = 0xdead_beef_u32;
        for k in 0..300 {
            let (stream, produced) = random_stream(k % 60 + 1, &mut state);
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
