//! The three C3D processor types and how each stores 16-bit integers and
//! 32-bit floats (header, parameters and data all use the file's type).

/// Processor type from byte 4 of the parameter section header
/// (83 + the C3D processor number).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Processor {
    /// 84: little-endian integers, IEEE floats.
    Intel,
    /// 85: little-endian integers, VAX F-floats.
    Dec,
    /// 86: big-endian integers and IEEE floats (SGI/MIPS).
    Mips,
}

impl Processor {
    pub fn from_byte(b: u8) -> Option<Processor> {
        match b {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Processor::Intel => "Intel",
            Processor::Dec => "DEC",
            Processor::Mips => "MIPS",
        }
    }

    /// Read a u16 from exactly two bytes.
    #[inline]
    pub fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
            Processor::Mips => u16::from_be_bytes(b),
        }
    }

    #[inline]
    pub fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    /// Read a 32-bit float. DEC stores VAX F-floats: the two 16-bit words
    /// are swapped relative to IEEE little-endian and the exponent bias is
    /// 128 instead of 126 with the hidden bit at 0.5, so after the word swap
    /// the IEEE value is 4 times too large.
    #[inline]
    pub fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => {
                let swapped = [b[2], b[3], b[0], b[1]];
                let bits = u32::from_le_bytes(swapped);
                let exponent = (bits >> 23) & 0xff;
                if exponent == 0 {
                    // VAX has no denormals: a zero exponent is zero (or a
                    // reserved operand when the sign is set; read it as 0).
                    0.0
                } else if exponent <= 2 {
                    // Would leave the normal range after the division.
                    f32::from_bits(bits) / 4.0
                } else {
                    // Subtract 2 from the exponent: exact division by 4.
                    f32::from_bits(bits - (2 << 23))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_float_is_word_swapped_ieee_over_four() {
        // -0.0833 as written in c3dorg_eb015vr_dec_float.c3d (POINT scale).
        let v = Processor::Dec.f32([0xaa, 0xbe, 0xab, 0xaa]);
        assert!((v + 0.083_333_34).abs() < 1e-7, "{v}");
        // 50 Hz rate from the same header.
        assert_eq!(Processor::Dec.f32([0x48, 0x43, 0x00, 0x00]), 50.0);
        assert_eq!(Processor::Dec.f32([0, 0, 0, 0]), 0.0);
        assert_eq!(Processor::Mips.f32(1.5f32.to_be_bytes()), 1.5);
        assert_eq!(Processor::Intel.f32(1.5f32.to_le_bytes()), 1.5);
        assert_eq!(Processor::Mips.i16([0xff, 0xfe]), -2);
        assert_eq!(Processor::Intel.i16([0xfe, 0xff]), -2);
    }
}
