//! A fast decoder for the `Observation` JSON of `design.md` (issue #6, ingest). Pure.
//!
//! Why hand-written: in the load benchmark (`bench/load.sh`, 100 robots), serde_json's decode
//! of the ~1.5 KB observation was 27 % of all the server's CPU. Its time went to scanning and
//! UTF-8-validating every key and string one by one (a quarter of the decode), to the number
//! parser, and to about twenty allocations as the vectors grew. `sonic-rs` was slower still
//! on this machine's build (no `target-cpu=native`), and the other JSON crates need a mutable
//! buffer (the payload is also logged as received).
//!
//! The contract is narrow so that it stays exactly serde_json's: [`observation`] returns
//! `Some` only for a payload that serde_json decodes to the *same* [`Observation`], and `None`
//! for everything it does not handle, where the caller decodes with serde_json (which gives the
//! value or the error). It handles what every agent writes: a JSON object, in any key order
//! and with any JSON whitespace, whose strings have no escapes, with the known keys once each
//! (`session` may be absent, as `#[serde(default)]` allows). It gives up on payloads that are
//! not UTF-8, escapes or control bytes in strings, unknown or repeated keys, fixed arrays of the wrong
//! length, integers out of range or written as floats, numbers serde_json refuses (leading
//! zeros, `1.`, `.5`, `+1`, out of `f64`'s range), arrays in place of objects, and trailing
//! bytes. Floats are parsed by the standard library, which rounds correctly, as serde_json
//! does with `float_roundtrip` (on in this workspace); integers into `f64` fields give the same
//! value either way. The tests below and the `observation` fuzz target check the equality.

use crate::{Candidate, Observation, Pose};

/// Decodes `bytes` as an [`Observation`], or `None` when the fast path does not apply (see the
/// module documentation): then serde_json decides.
pub fn observation(bytes: &[u8]) -> Option<Observation> {
    // One UTF-8 check of the whole payload (fast on ASCII), so that every string and number
    // below is a slice of it without a check of its own.
    let text = std::str::from_utf8(bytes).ok()?;
    let mut c = Cursor {
        s: text,
        b: bytes,
        i: 0,
    };
    let obs = c.observation()?;
    c.ws();
    (c.i == bytes.len()).then_some(obs)
}

struct Cursor<'a> {
    /// The payload as text, and as bytes (the same).
    s: &'a str,
    b: &'a [u8],
    i: usize,
}

/// The keys of [`Observation`], as bits of the set of keys seen.
const ROBOT_ID: u16 = 1;
const SESSION: u16 = 1 << 1;
const FRAME_SEQ: u16 = 1 << 2;
const OBJECT_INDEX: u16 = 1 << 3;
const STAMP_NS: u16 = 1 << 4;
const ROBOT_POSE: u16 = 1 << 5;
const POSITION: u16 = 1 << 6;
const POSITION_COVARIANCE: u16 = 1 << 7;
const SIZE: u16 = 1 << 8;
const POINT_COUNT: u16 = 1 << 9;
const FEATURES: u16 = 1 << 10;
const CANDIDATES: u16 = 1 << 11;
const CLASSIFIER: u16 = 1 << 12;
const MODEL_ID: u16 = 1 << 13;
/// Every key but `session` (`#[serde(default)]`).
const REQUIRED: u16 = (1 << 14) - 1 - SESSION;

/// The powers of ten that `f64` holds exactly.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The high bit of each byte of `w` that is `"`, `\\` or a control character (below 0x20),
/// exact for the lowest such byte (a borrow can flag bytes above it, never below): the SWAR
/// zero-byte test (`(x - 0x01…) & !x & 0x80…`) on `w` xor each character, and the same with
/// 0x20 for "below".
fn special_bytes(w: u64) -> u64 {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let quote = w ^ (LO * u64::from(b'"'));
    let backslash = w ^ (LO * u64::from(b'\\'));
    let zero = |x: u64| x.wrapping_sub(LO) & !x & HI;
    zero(quote) | zero(backslash) | (w.wrapping_sub(LO * 0x20) & !w & HI)
}

/// The value of the ASCII digit at `b[i]`, if it is one.
fn digit_at(b: &[u8], i: usize) -> Option<u64> {
    match b.get(i) {
        Some(&d @ b'0'..=b'9') => Some(u64::from(d - b'0')),
        _ => None,
    }
}

/// The value of eight ASCII digits, or `None` if one of them is not a digit (SWAR, as in
/// Lemire's fast_float: a digit check on the whole word, then three multiply-and-shift steps
/// that combine pairs, quads and octets).
fn eight_digits(s: &[u8]) -> Option<u64> {
    let mut w = [0; 8];
    w.copy_from_slice(s.get(..8)?);
    let v = u64::from_le_bytes(w);
    let below = v.wrapping_sub(0x3030_3030_3030_3030);
    let above = v.wrapping_add(0x4646_4646_4646_4646);
    if (below | above) & 0x8080_8080_8080_8080 != 0 {
        return None;
    }
    let v = (below & 0x0f0f_0f0f_0f0f_0f0f).wrapping_mul(2561) >> 8;
    let v = (v & 0x00ff_00ff_00ff_00ff).wrapping_mul(6_553_601) >> 16;
    Some((v & 0x0000_ffff_0000_ffff).wrapping_mul(42_949_672_960_001) >> 32)
}

impl<'a> Cursor<'a> {
    /// Skips JSON whitespace (exactly what serde_json skips).
    fn ws(&mut self) {
        // A local index throughout (here and below): the cursor lives in memory, shared with
        // the closures of `object`, and a store per byte was most of the decode's time.
        let mut i = self.i;
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.b.get(i) {
            i += 1;
        }
        self.i = i;
    }

    /// The next byte after whitespace, not consumed.
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.b.get(self.i).copied()
    }

    fn eat(&mut self, byte: u8) -> Option<()> {
        (self.peek()? == byte).then(|| self.i += 1)
    }

    /// A string without escapes or control characters (the payload is valid UTF-8).
    fn str(&mut self) -> Option<&'a str> {
        self.eat(b'"')?;
        let start = self.i;
        let mut i = start;
        // Eight bytes at a time while none of them ends the string or needs care.
        while let Some(word) = self.b.get(i..i + 8) {
            let mut w = [0; 8];
            w.copy_from_slice(word);
            let special = special_bytes(u64::from_le_bytes(w));
            if special != 0 {
                i += (special.trailing_zeros() / 8) as usize;
                break;
            }
            i += 8;
        }
        loop {
            match *self.b.get(i)? {
                b'"' => break,
                b'\\' | 0..=0x1f => return None,
                _ => i += 1,
            }
        }
        self.i = i + 1;
        self.s.get(start..i)
    }

    /// A JSON number (RFC 8259 grammar, which serde_json keeps to) as `f64`.
    ///
    /// While it scans the token it gathers the decimal digits; when there are at most 19 and
    /// they and the power of ten are exact in `f64` (Clinger's fast path: mantissa ≤ 2⁵³,
    /// |exponent| ≤ 22), one IEEE multiplication or division gives the correctly rounded
    /// value. Otherwise the standard library parses the token, also correctly rounded.
    fn f64(&mut self) -> Option<f64> {
        self.ws();
        let b = self.b;
        let start = self.i;
        let mut i = start;
        let digit = |i: usize| digit_at(b, i);
        let negative = b.get(i) == Some(&b'-');
        if negative {
            i += 1;
        }
        let (mut mantissa, mut digits, mut exponent) = (0u64, 0u32, 0i64);
        match digit(i)? {
            0 => {
                i += 1;
                if digit(i).is_some() {
                    return None; // a leading zero: serde_json refuses it
                }
            }
            _ => {
                while let Some(d) = digit(i) {
                    mantissa = mantissa.wrapping_mul(10).wrapping_add(d);
                    digits += 1;
                    i += 1;
                }
            }
        }
        if b.get(i) == Some(&b'.') {
            i += 1;
            let from = i;
            while let Some(d) = digit(i) {
                // Eight digits at a time once they are significant: most observation numbers
                // are full-precision doubles, 16 or 17 digits after the point.
                if mantissa != 0
                    && let Some(v) = b.get(i..i + 8).and_then(eight_digits)
                {
                    mantissa = mantissa.wrapping_mul(100_000_000).wrapping_add(v);
                    digits += 8;
                    i += 8;
                    continue;
                }
                // Leading zeros of the fraction are not significant.
                if mantissa != 0 || d != 0 {
                    mantissa = mantissa.wrapping_mul(10).wrapping_add(d);
                    digits += 1;
                }
                i += 1;
            }
            if i == from {
                return None;
            }
            exponent -= (i - from) as i64;
        }
        if let Some(b'e' | b'E') = b.get(i) {
            i += 1;
            let sign = match b.get(i) {
                Some(b'-') => {
                    i += 1;
                    -1
                }
                Some(b'+') => {
                    i += 1;
                    1
                }
                _ => 1,
            };
            let from = i;
            let mut e = 0i64;
            while let Some(d) = digit(i) {
                e = (e * 10 + d as i64).min(1 << 40);
                i += 1;
            }
            if i == from {
                return None;
            }
            exponent += sign * e;
        }
        self.i = i;
        if digits <= 19 && mantissa <= 1 << 53 && (-22..=22).contains(&exponent) {
            let m = mantissa as f64;
            let p = POW10[exponent.unsigned_abs() as usize];
            let v = if exponent >= 0 { m * p } else { m / p };
            return Some(if negative { -v } else { v });
        }
        // serde_json refuses numbers beyond f64's range; leave those to it.
        let token = self.s.get(start..i)?;
        token.parse::<f64>().ok().filter(|v| v.is_finite())
    }

    /// An unsigned integer. No sign, fraction or exponent: serde_json refuses a negative (or
    /// `-0`) and a float for an unsigned field, and reads an overflow as a float, refused too.
    fn u64(&mut self) -> Option<u64> {
        self.ws();
        let b = self.b;
        let mut i = self.i;
        let digit = |i: usize| digit_at(b, i);
        let mut v = digit(i)?;
        i += 1;
        if v == 0 && digit(i).is_some() {
            return None; // a leading zero
        }
        while let Some(d) = digit(i) {
            v = v.checked_mul(10)?.checked_add(d)?;
            i += 1;
        }
        self.i = i;
        match b.get(i) {
            Some(b'.' | b'e' | b'E') => None,
            _ => Some(v),
        }
    }

    fn u32(&mut self) -> Option<u32> {
        u32::try_from(self.u64()?).ok()
    }

    fn bool(&mut self) -> Option<bool> {
        self.ws();
        let rest = self.b.get(self.i..)?;
        if rest.starts_with(b"true") {
            self.i += 4;
            Some(true)
        } else if rest.starts_with(b"false") {
            self.i += 5;
            Some(false)
        } else {
            None
        }
    }

    fn f64s<const N: usize>(&mut self) -> Option<[f64; N]> {
        self.eat(b'[')?;
        let mut out = [0.0; N];
        for (k, v) in out.iter_mut().enumerate() {
            if k > 0 {
                self.eat(b',')?;
            }
            *v = self.f64()?;
        }
        self.eat(b']')?;
        Some(out)
    }

    /// `[e, e, ...]`, each element read by `element`.
    fn list<T>(
        &mut self,
        capacity: usize,
        mut element: impl FnMut(&mut Self) -> Option<T>,
    ) -> Option<Vec<T>> {
        self.eat(b'[')?;
        let mut out = Vec::with_capacity(capacity);
        if self.peek()? == b']' {
            self.i += 1;
            return Some(out);
        }
        loop {
            out.push(element(self)?);
            match self.peek()? {
                b',' => self.i += 1,
                b']' => {
                    self.i += 1;
                    return Some(out);
                }
                _ => return None,
            }
        }
    }

    /// `{"key": value, ...}`, each value read by `field(cursor, key)`.
    fn object(&mut self, mut field: impl FnMut(&mut Self, &'a str) -> Option<()>) -> Option<()> {
        self.eat(b'{')?;
        if self.peek()? == b'}' {
            self.i += 1;
            return Some(());
        }
        loop {
            let key = self.str()?;
            self.eat(b':')?;
            field(self, key)?;
            match self.peek()? {
                b',' => self.i += 1,
                b'}' => {
                    self.i += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    fn pose(&mut self) -> Option<Pose> {
        let (mut position, mut orientation) = (None, None);
        self.object(|c, key| match key {
            "position" if position.is_none() => {
                position = Some(c.f64s::<3>()?);
                Some(())
            }
            "orientation" if orientation.is_none() => {
                orientation = Some(c.f64s::<4>()?);
                Some(())
            }
            _ => None,
        })?;
        Some(Pose {
            position: position?,
            orientation: orientation?,
        })
    }

    fn candidate(&mut self) -> Option<Candidate> {
        let (mut class, mut score, mut member) = (None, None, None);
        self.object(|c, key| match key {
            "class" if class.is_none() => {
                class = Some(c.str()?);
                Some(())
            }
            "score" if score.is_none() => {
                score = Some(c.f64()?);
                Some(())
            }
            "member" if member.is_none() => {
                member = Some(c.bool()?);
                Some(())
            }
            _ => None,
        })?;
        Some(Candidate {
            class: class?.to_owned(),
            score: score?,
            member: member?,
        })
    }

    fn observation(&mut self) -> Option<Observation> {
        let mut seen = 0u16;
        let mut o = Observation {
            robot_id: String::new(),
            session: 0,
            frame_seq: 0,
            object_index: 0,
            stamp_ns: 0,
            robot_pose: Pose {
                position: [0.0; 3],
                orientation: [0.0; 4],
            },
            position: [0.0; 3],
            position_covariance: [[0.0; 3]; 3],
            size: [0.0; 3],
            point_count: 0,
            features: Vec::new(),
            candidates: Vec::new(),
            classifier: String::new(),
            model_id: String::new(),
        };
        self.object(|c, key| {
            let bit = match key {
                "robot_id" => ROBOT_ID,
                "session" => SESSION,
                "frame_seq" => FRAME_SEQ,
                "object_index" => OBJECT_INDEX,
                "stamp_ns" => STAMP_NS,
                "robot_pose" => ROBOT_POSE,
                "position" => POSITION,
                "position_covariance" => POSITION_COVARIANCE,
                "size" => SIZE,
                "point_count" => POINT_COUNT,
                "features" => FEATURES,
                "candidates" => CANDIDATES,
                "classifier" => CLASSIFIER,
                "model_id" => MODEL_ID,
                _ => return None, // unknown: serde_json skips it (and checks it)
            };
            if seen & bit != 0 {
                return None; // repeated: serde_json refuses it
            }
            seen |= bit;
            match bit {
                ROBOT_ID => o.robot_id = c.str()?.to_owned(),
                SESSION => o.session = c.u32()?,
                FRAME_SEQ => o.frame_seq = c.u64()?,
                OBJECT_INDEX => o.object_index = c.u32()?,
                STAMP_NS => o.stamp_ns = c.u64()?,
                ROBOT_POSE => o.robot_pose = c.pose()?,
                POSITION => o.position = c.f64s()?,
                POSITION_COVARIANCE => {
                    c.eat(b'[')?;
                    for k in 0..3 {
                        if k > 0 {
                            c.eat(b',')?;
                        }
                        o.position_covariance[k] = c.f64s()?;
                    }
                    c.eat(b']')?;
                }
                SIZE => o.size = c.f64s()?,
                POINT_COUNT => o.point_count = c.u64()?,
                // The capacities fit what agents send (12 features, 10 classes) in one
                // allocation each.
                FEATURES => o.features = c.list(16, Cursor::f64)?,
                CANDIDATES => o.candidates = c.list(16, Cursor::candidate)?,
                CLASSIFIER => o.classifier = c.str()?.to_owned(),
                _ => o.model_id = c.str()?.to_owned(),
            }
            Some(())
        })?;
        (seen & REQUIRED == REQUIRED).then_some(o)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    fn sample() -> Observation {
        Observation {
            robot_id: "robot-07".into(),
            session: 12345,
            frame_seq: 42,
            object_index: 3,
            stamp_ns: 1_765_000_000_123_456_789,
            robot_pose: Pose {
                position: [1.25, -0.5, 0.0],
                orientation: [0.0, 0.0, 0.382_683_432_365_089_8, 0.923_879_532_511_286_7],
            },
            position: [2.0 / 3.0, -1e-7, 0.31],
            position_covariance: [[0.01, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.005]],
            size: [0.45, 0.3, 0.1],
            point_count: 1834,
            features: (0..12).map(|k| f64::from(k).sqrt() * 0.1).collect(),
            candidates: vec![
                Candidate {
                    class: "blue_box".into(),
                    score: 0.9,
                    member: true,
                },
                Candidate {
                    class: "white_box".into(),
                    score: 0.1,
                    member: false,
                },
            ],
            classifier: "rbf".into(),
            model_id: "sha256:0123".into(),
        }
    }

    fn serde(bytes: &[u8]) -> Option<Observation> {
        serde_json::from_slice(bytes).ok()
    }

    #[test]
    fn decodes_what_serde_json_writes_to_the_same_value() {
        let o = sample();
        let compact = serde_json::to_vec(&o).expect("serialise");
        assert_eq!(observation(&compact), Some(o.clone()));
        let pretty = serde_json::to_vec_pretty(&o).expect("serialise");
        assert_eq!(observation(&pretty), Some(o));
    }

    /// The lowest flagged byte of [`special_bytes`] is the first special one, for every byte
    /// value at every position, whatever the bytes above it.
    #[test]
    fn the_word_scan_finds_the_first_special_byte() {
        for v in 0..=255u8 {
            let special = v == b'"' || v == b'\\' || v < 0x20;
            for p in 0..8 {
                for above in [b'a', 0x00, b'"', 0xff] {
                    let mut w = [b'a'; 8];
                    w[p] = v;
                    w[p + 1..].fill(above);
                    let m = special_bytes(u64::from_le_bytes(w));
                    let first = w.iter().position(|&c| c == b'"' || c == b'\\' || c < 0x20);
                    assert_eq!(
                        (m != 0).then(|| (m.trailing_zeros() / 8) as usize),
                        first,
                        "{w:?}"
                    );
                    if special {
                        assert_eq!(first, Some(p));
                    }
                }
            }
        }
    }

    #[test]
    fn eight_digits_at_once_read_as_one_by_one() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        for _ in 0..100_000 {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let text = format!("{:08}", x % 100_000_000);
            assert_eq!(
                eight_digits(text.as_bytes()),
                Some(x % 100_000_000),
                "{text}"
            );
            let mut bad = text.into_bytes();
            bad[(x >> 40) as usize % 8] =
                [b'/', b':', b' ', b'.', 0xb0, 0x80][(x >> 50) as usize % 6];
            assert_eq!(eight_digits(&bad), None, "{bad:?}");
        }
        assert_eq!(eight_digits(b"1234567"), None);
    }

    #[test]
    fn strings_may_hold_any_unicode_without_escapes() {
        let mut o = sample();
        o.candidates[0].class = "bl\u{e9}_\u{1f916}".into();
        let json = serde_json::to_vec(&o).expect("serialise");
        assert_eq!(observation(&json), Some(o));
        assert_eq!(observation(b"{\"robot_id\":\"\xff\"}"), None);
    }

    #[test]
    fn session_may_be_absent_like_serde_default() {
        let json = br#"{"robot_id":"r","frame_seq":1,"object_index":0,"stamp_ns":5,
            "robot_pose":{"orientation":[0,0,0,1],"position":[0,0,0]},"position":[1,2,3],
            "position_covariance":[[1,0,0],[0,1,0],[0,0,1]],"size":[1,1,1],"point_count":9,
            "features":[],"candidates":[],"classifier":"c","model_id":"m"}"#;
        let fast = observation(json).expect("handled");
        assert_eq!(fast.session, 0);
        assert_eq!(Some(fast), serde(json));
    }

    #[test]
    fn numbers_read_exactly_as_serde_json_reads_them() {
        for n in [
            "0",
            "-0",
            "-0.0",
            "1e-400",
            "123456789012345678901234567890",
            "-9223372036854775809",
            "18446744073709551615",
            "0.1000000000000000055511151231257827",
            "2.2250738585072011e-308",
            "9007199254740993",
            "1E+2",
            "4.9e-324",
        ] {
            let json = serde_json::to_string(&sample())
                .expect("serialise")
                .replace(
                    "\"position\":[0.6666666666666666",
                    &format!("\"position\":[{n}"),
                );
            assert!(json.contains(n), "{n}");
            let fast = observation(json.as_bytes()).expect(n);
            let slow = serde(json.as_bytes()).expect(n);
            assert_eq!(
                fast.position[0].to_bits(),
                slow.position[0].to_bits(),
                "{n}"
            );
        }
    }

    /// Random doubles (all bit patterns, as Rust and serde_json print them) and random decimal
    /// strings (1 to 24 digits, a point anywhere, an exponent): the same bits as serde_json.
    #[test]
    fn random_numbers_read_exactly_as_serde_json_reads_them() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut tokens = Vec::new();
        for _ in 0..20_000 {
            let v = f64::from_bits(next());
            if v.is_finite() {
                tokens.push(serde_json::to_string(&v).expect("finite"));
                tokens.push(format!("{v:e}"));
            }
            let digits = 1 + next() % 24;
            let mut t: String = (0..digits)
                .map(|_| char::from(b'0' + (next() % 10) as u8))
                .collect();
            if t.len() > 1 {
                t = t.trim_start_matches('0').to_owned();
                if t.is_empty() {
                    t.push('0');
                }
            }
            if next() % 2 == 0 && t.len() > 1 {
                let at = 1 + (next() as usize) % (t.len() - 1);
                t.insert(at, '.');
            }
            if next() % 3 == 0 {
                t = format!("{t}e{}", (next() % 80) as i64 - 40);
            }
            if next() % 2 == 0 {
                t.insert(0, '-');
            }
            tokens.push(t);
        }
        let mut fast_paths = 0;
        for t in &tokens {
            let mut c = Cursor {
                s: t,
                b: t.as_bytes(),
                i: 0,
            };
            let fast = c.f64().filter(|_| c.i == t.len());
            let slow = serde_json::from_str::<f64>(t).ok();
            assert_eq!(fast.map(f64::to_bits), slow.map(f64::to_bits), "{t}");
            fast_paths += usize::from(fast.is_some());
        }
        assert!(fast_paths > tokens.len() * 9 / 10, "{fast_paths}");
    }

    #[test]
    fn leaves_to_serde_json_what_it_does_not_handle() {
        let base = serde_json::to_string(&sample()).expect("serialise");
        let cases = [
            // serde_json accepts these (the value is the same or differs): not handled here.
            base.replace(
                "\"robot_id\":\"robot-07\"",
                "\"robot_id\":\"robot\\u002d07\"",
            ),
            base.replace("{\"robot_id\"", "{\"extra\":[1,{\"a\":null}],\"robot_id\""),
            // serde_json refuses these.
            base.replace("\"frame_seq\":42", "\"frame_seq\":42.0"),
            base.replace("\"frame_seq\":42", "\"frame_seq\":-1"),
            base.replace("\"frame_seq\":42", "\"frame_seq\":042"),
            base.replace("\"session\":12345", "\"session\":4294967296"),
            base.replace("\"frame_seq\":42", "\"frame_seq\":42,\"frame_seq\":43"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[0.45,0.3]"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[0.45,0.3,0.1,1]"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[1e400,0.3,0.1]"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[.5,0.3,0.1]"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[5.,0.3,0.1]"),
            base.replace("\"size\":[0.45,0.3,0.1]", "\"size\":[+5,0.3,0.1]"),
            base.replace(",\"model_id\":\"sha256:0123\"", ""),
            base.replace("\"member\":true", "\"member\":1"),
            format!("{base} x"),
            format!("\u{feff}{base}"),
            base.replace('}', ",}"),
        ];
        for (k, json) in cases.iter().enumerate() {
            assert_ne!(json, &base, "case {k} did not change the payload");
            assert_eq!(observation(json.as_bytes()), None, "case {k}: {json}");
        }
        // The first two are valid for serde_json.
        for json in &cases[..2] {
            assert!(serde(json.as_bytes()).is_some(), "{json}");
        }
        for json in &cases[2..] {
            assert!(serde(json.as_bytes()).is_none(), "{json}");
        }
    }

    /// Every prefix and every one-byte change of a payload: whenever the fast path answers,
    /// serde_json answers the same.
    #[test]
    fn never_disagrees_with_serde_json_on_damaged_payloads() {
        let base = serde_json::to_vec(&sample()).expect("serialise");
        let mut handled = 0;
        let mut check = |bytes: &[u8]| {
            if let Some(fast) = observation(bytes) {
                handled += 1;
                let slow = serde(bytes);
                // As JSON too, which tells -0.0 from 0.0.
                let json = |o: &Observation| serde_json::to_string(o).ok();
                assert_eq!(slow.as_ref().and_then(json), json(&fast));
                assert_eq!(Some(fast), slow, "{}", String::from_utf8_lossy(bytes));
            }
        };
        for end in 0..base.len() {
            check(&base[..end]);
        }
        for i in 0..base.len() {
            for b in [
                b' ', b'0', b'9', b'-', b'.', b'e', b'"', b',', b':', b'}', b']', b'x',
            ] {
                let mut m = base.clone();
                m[i] = b;
                check(&m);
                m.insert(i, b);
                check(&m);
            }
            let mut m = base.clone();
            m.remove(i);
            check(&m);
        }
        assert!(handled > base.len(), "only {handled} handled");
    }
}
