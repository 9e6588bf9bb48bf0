//! Calibration coefficients and the 52-byte block written to the instrument
//! (`calibration.md` §3, §4.1, §4.2).

use nalgebra::{Matrix3, Vector3};

use crate::error::Error;
use crate::shot::{FM, FN, FV};

/// Bytes of one sensor set's coefficient block.
pub const BLOCK_LEN: usize = 52;

/// The coefficients of one sensor set: `G = aG·(g + D(g)·nL) + bG` and `M = aM·m + bM`, on raw
/// readings scaled by 1/24000, where `D(g) = diag(gx² − ½, gy² − ½, gz² − ½)` (`calibration.md` §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// G matrix.
    pub a_g: Matrix3<f64>,
    /// G offset.
    pub b_g: Vector3<f64>,
    /// M matrix.
    pub a_m: Matrix3<f64>,
    /// M offset.
    pub b_m: Vector3<f64>,
    /// Non-linear G terms; zero for a linear calibration.
    pub n_l: Vector3<f64>,
}

impl Default for Coefficients {
    /// The neutral calibration: identity matrices, zero offsets, no non-linear term (the device's
    /// factory-reset block).
    fn default() -> Self {
        Self {
            a_g: Matrix3::identity(),
            b_g: Vector3::zeros(),
            a_m: Matrix3::identity(),
            b_m: Vector3::zeros(),
            n_l: Vector3::zeros(),
        }
    }
}

/// `D(g)·n`: the non-linear term added to a scaled g (`calibration.md` §3).
#[must_use]
#[inline]
pub fn nonlinear_term(g: &Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        (g.x * g.x - 0.5) * n.x,
        (g.y * g.y - 0.5) * n.y,
        (g.z * g.z - 0.5) * n.z,
    )
}

impl Coefficients {
    /// Whether every coefficient is a finite number.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.a_g
            .iter()
            .chain(self.b_g.iter())
            .chain(self.a_m.iter())
            .chain(self.b_m.iter())
            .chain(self.n_l.iter())
            .all(|x| x.is_finite())
    }

    /// Whether any non-linear term is set.
    #[must_use]
    pub fn is_nonlinear(&self) -> bool {
        self.n_l.iter().any(|&v| v != 0.0)
    }

    /// Calibrated G from a scaled g.
    #[must_use]
    #[inline]
    pub fn apply_g(&self, g: &Vector3<f64>) -> Vector3<f64> {
        self.b_g + self.a_g * (g + nonlinear_term(g, &self.n_l))
    }

    /// Calibrated M from a scaled m.
    #[must_use]
    #[inline]
    pub fn apply_m(&self, m: &Vector3<f64>) -> Vector3<f64> {
        self.b_m + self.a_m * m
    }

    /// The same calibration scaled so that calibrated G and M of the scaled readings `g`, `m`
    /// have unit length on average (Heeb's coefficients may have been rescaled for the
    /// device's words). Directions do not change.
    #[must_use]
    pub fn unit_scaled(&self, g: &[Vector3<f64>], m: &[Vector3<f64>]) -> Self {
        let sg = g.iter().map(|x| self.apply_g(x).norm()).sum::<f64>() / g.len() as f64;
        let sm = m.iter().map(|x| self.apply_m(x).norm()).sum::<f64>() / m.len() as f64;
        Self {
            a_g: self.a_g / sg,
            b_g: self.b_g / sg,
            a_m: self.a_m / sm,
            b_m: self.b_m / sm,
            n_l: self.n_l,
        }
    }

    /// Encodes the 52-byte block as TopoDroid writes it (`calibration.md` §4.1), with one fix:
    /// a word is clamped to ±32767, so that −32768 can no longer be written as 0x8000 and read
    /// back as +32768.
    #[must_use]
    pub fn to_block(&self) -> [u8; BLOCK_LEN] {
        let mut out = [0u8; BLOCK_LEN];
        let mut at = 0;
        for (b, a) in [(&self.b_g, &self.a_g), (&self.b_m, &self.a_m)] {
            for k in 0..3 {
                put_word(&mut out, at, encode_word(b[k] * FV));
                for l in 0..3 {
                    put_word(&mut out, at + 2 + 2 * l, encode_word(a[(k, l)] * FM));
                }
                at += 8;
            }
        }
        for k in 0..3 {
            out[48 + k] = encode_nl(self.n_l[k]);
        }
        out[51] = 0xFF;
        out
    }

    /// Decodes a 52-byte block (`calibration.md` §4.1, §4.2). Other lengths are refused.
    pub fn from_block(block: &[u8]) -> Result<Self, Error> {
        if block.len() != BLOCK_LEN {
            return Err(Error::BlockLength { len: block.len() });
        }
        let mut c = Self::default();
        let mut at = 0;
        for (b, a) in [(&mut c.b_g, &mut c.a_g), (&mut c.b_m, &mut c.a_m)] {
            for k in 0..3 {
                b[k] = f64::from(get_word(block, at)) / FV;
                for l in 0..3 {
                    a[(k, l)] = f64::from(get_word(block, at + 2 + 2 * l)) / FM;
                }
                at += 8;
            }
        }
        for k in 0..3 {
            c.n_l[k] = decode_nl(block[48 + k]);
        }
        Ok(c)
    }

    /// Decodes a block of one or two sensor sets (52 or 104 bytes).
    pub fn from_blocks(block: &[u8]) -> Result<Vec<Self>, Error> {
        if block.is_empty() || !block.len().is_multiple_of(BLOCK_LEN) || block.len() > 2 * BLOCK_LEN
        {
            return Err(Error::BlockLength { len: block.len() });
        }
        block.chunks(BLOCK_LEN).map(Self::from_block).collect()
    }
}

/// Rounds half up (Java's `Math.round`), clamps to ±32767 and returns the word's 16 bits.
#[must_use]
pub fn encode_word(x: f64) -> u16 {
    let v = (x + 0.5).floor().clamp(-32767.0, 32767.0) as i32;
    (v & 0xFFFF) as u16
}

/// Decodes a 16-bit coefficient word as TopoDroid does: above 32768 it is negative.
#[must_use]
pub fn decode_coeff_word(u: u16) -> i32 {
    crate::shot::decode_word(u)
}

fn put_word(out: &mut [u8], at: usize, w: u16) {
    out[at..at + 2].copy_from_slice(&w.to_le_bytes());
}

fn get_word(block: &[u8], at: usize) -> i32 {
    decode_coeff_word(u16::from_le_bytes([block[at], block[at + 1]]))
}

/// Encodes one non-linear coefficient as a byte (`calibration.md` §4.2): 0 is 0xFF.
#[must_use]
pub fn encode_nl(n: f64) -> u8 {
    let mut v = (n * FN + 0.5).floor().clamp(-127.0, 127.0) as i32 - 1;
    if v <= 0 {
        v += 256;
    }
    (v & 0xFF) as u8
}

/// Decodes one non-linear coefficient byte (`calibration.md` §4.2).
#[must_use]
pub fn decode_nl(b: u8) -> f64 {
    let mut c = i32::from(b as i8) + 1;
    if c >= 128 {
        c -= 256;
    }
    f64::from(c) / FN
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn neutral_block_is_the_factory_reset() {
        let b = Coefficients::default().to_block();
        let mut want = [0u8; 52];
        for at in [2, 12, 22, 26, 36, 46] {
            want[at] = 0x00;
            want[at + 1] = 0x40;
        }
        want[48..].copy_from_slice(&[0xFF; 4]);
        assert_eq!(b, want);
    }

    #[test]
    fn nl_byte_table() {
        assert_eq!(encode_nl(0.0), 0xFF);
        assert_eq!(encode_nl(1.0 / FN), 0x00);
        assert_eq!(encode_nl(127.0 / FN), 0x7E);
        assert_eq!(encode_nl(-127.0 / FN), 0x80);
        assert_eq!(encode_nl(-1.0 / FN), 0xFE);
        assert!((decode_nl(0x7F) * FN + 128.0).abs() < 1e-9);
        for b in [0x00u8, 0x01, 0x7E, 0x80, 0xFE, 0xFF] {
            assert_eq!(encode_nl(decode_nl(b)), b);
        }
    }

    #[test]
    fn minus_32768_no_longer_flips_sign() {
        let c = Coefficients {
            b_g: Vector3::new(-32768.0 / FV, 0.0, 0.0),
            ..Coefficients::default()
        };
        let back = Coefficients::from_block(&c.to_block()).unwrap();
        assert!(back.b_g.x < 0.0);
        assert!((back.b_g.x * FV + 32767.0).abs() < 1e-9);
    }

    #[test]
    fn wrong_length_is_refused() {
        assert_eq!(
            Coefficients::from_block(&[0u8; 51]),
            Err(Error::BlockLength { len: 51 })
        );
        assert!(Coefficients::from_blocks(&[0u8; 104]).unwrap().len() == 2);
    }

    fn word() -> impl Strategy<Value = i32> {
        -32767i32..=32767
    }

    proptest! {
        #[test]
        fn block_round_trip(words in proptest::collection::vec(word(), 24),
                            nl in proptest::collection::vec(-127i32..=127, 3)) {
            let mut c = Coefficients::default();
            let mut it = words.iter().map(|&w| f64::from(w));
            for k in 0..3 { c.b_g[k] = it.next().unwrap() / FV; for l in 0..3 { c.a_g[(k, l)] = it.next().unwrap() / FM; } }
            for k in 0..3 { c.b_m[k] = it.next().unwrap() / FV; for l in 0..3 { c.a_m[(k, l)] = it.next().unwrap() / FM; } }
            for (k, &v) in nl.iter().enumerate() { c.n_l[k] = f64::from(v) / FN; }
            let block = c.to_block();
            let back = Coefficients::from_block(&block).unwrap();
            prop_assert_eq!(back, c);
            prop_assert_eq!(back.to_block(), block);
        }

        #[test]
        fn any_block_decodes_and_reencodes(bytes in proptest::collection::vec(any::<u8>(), 52)) {
            let c = Coefficients::from_block(&bytes).unwrap();
            let again = c.to_block();
            // Every word re-encodes to itself, except 0x8000 (+32768), which is clamped to 32767;
            // the non-linear bytes re-encode except 0x7F (-128, never produced); byte 51 is 0xFF.
            for w in 0..24 {
                let orig = u16::from_le_bytes([bytes[2 * w], bytes[2 * w + 1]]);
                let new = u16::from_le_bytes([again[2 * w], again[2 * w + 1]]);
                if orig == 0x8000 { prop_assert_eq!(new, 0x7FFF); } else { prop_assert_eq!(new, orig); }
            }
            for k in 48..51 {
                if bytes[k] == 0x7F { prop_assert_eq!(again[k], 0x80); } else { prop_assert_eq!(again[k], bytes[k]); }
            }
            prop_assert_eq!(again[51], 0xFF);
        }
    }
}
