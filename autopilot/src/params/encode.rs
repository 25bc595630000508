//! Parameter value encoding in the PARAM_VALUE/PARAM_SET float slot (mavlink_compat.md §6.2).
//!
//! Outgoing (persona px4): integers are encoded *bytewise* — the int's bytes copied into the
//! float (`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`), as QGC, MAVSDK and MAVProxy expect
//! from a PX4 autopilot.
//!
//! Incoming PARAM_SET is decoded tolerantly because clients disagree: pymavlink's
//! `param_set_send` sends REAL32 even for integer parameters (a C-cast value), MAVProxy sends
//! bytewise ints. For an int wire type: a finite integral value below 2^24 is a C-cast, anything
//! else (denormals, NaN patterns — only bytewise ints produce them) is reinterpreted bitwise.

use super::registry::ParamKind;
use super::store::{ParamError, ParamValue};

/// MAV_PARAM_TYPE wire values used here.
pub mod wire_type {
    /// MAV_PARAM_TYPE_UINT8.
    pub const UINT8: u8 = 1;
    /// MAV_PARAM_TYPE_INT8.
    pub const INT8: u8 = 2;
    /// MAV_PARAM_TYPE_UINT16.
    pub const UINT16: u8 = 3;
    /// MAV_PARAM_TYPE_INT16.
    pub const INT16: u8 = 4;
    /// MAV_PARAM_TYPE_UINT32.
    pub const UINT32: u8 = 5;
    /// MAV_PARAM_TYPE_INT32.
    pub const INT32: u8 = 6;
    /// MAV_PARAM_TYPE_REAL32.
    pub const REAL32: u8 = 9;
}

/// Encode a value for PARAM_VALUE: (float slot, MAV_PARAM_TYPE).
pub fn encode_bytewise(v: ParamValue) -> (f32, u8) {
    match v {
        ParamValue::Int32(i) => (f32::from_bits(i as u32), wire_type::INT32),
        ParamValue::Float(x) => (x, wire_type::REAL32),
    }
}

/// Decode a PARAM_SET value sent with `wire` type for a parameter of `kind`.
pub fn decode_set(value: f32, wire: u8, kind: ParamKind) -> Result<ParamValue, ParamError> {
    match (wire, kind) {
        (wire_type::REAL32, ParamKind::Float) => Ok(ParamValue::Float(value)),
        (wire_type::REAL32, ParamKind::Int32) => c_cast(value).ok_or(ParamError::WrongType),
        (wire_type::UINT8..=wire_type::INT32, ParamKind::Int32) => Ok(c_cast_small(value)
            .unwrap_or_else(|| {
                let bits = value.to_bits();
                ParamValue::Int32(match wire {
                    wire_type::UINT8 => (bits & 0xFF) as i32,
                    wire_type::INT8 => i32::from((bits & 0xFF) as u8 as i8),
                    wire_type::UINT16 => (bits & 0xFFFF) as i32,
                    wire_type::INT16 => i32::from((bits & 0xFFFF) as u16 as i16),
                    _ => bits as i32,
                })
            })),
        // An integer wire type for a float parameter, or a 64-bit / unknown type.
        _ => Err(ParamError::WrongType),
    }
}

/// A float that holds an integer exactly (REAL32 sent for an int parameter).
fn c_cast(v: f32) -> Option<ParamValue> {
    let d = f64::from(v);
    (d.is_finite() && d.fract() == 0.0 && d.abs() <= f64::from(i32::MAX))
        .then_some(ParamValue::Int32(d as i32))
}

/// C-cast only when it cannot be a bytewise pattern: integral and |v| < 2^24, and not −0.0
/// (the bytes of i32::MIN; a C cast of 0 gives +0.0).
fn c_cast_small(v: f32) -> Option<ParamValue> {
    let d = f64::from(v);
    let negative_zero = v.to_bits() == 0x8000_0000;
    (d.is_finite() && d.fract() == 0.0 && d.abs() < 16_777_216.0 && !negative_zero)
        .then_some(ParamValue::Int32(d as i32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytewise_round_trip_for_ints() {
        for i in [0, 1, -1, 52000, i32::MAX, i32::MIN, 1_310_988] {
            let (f, t) = encode_bytewise(ParamValue::Int32(i));
            assert_eq!(t, wire_type::INT32);
            assert_eq!(f.to_bits(), i as u32);
            assert_eq!(
                decode_set(f, t, ParamKind::Int32),
                Ok(ParamValue::Int32(i)),
                "{i}"
            );
        }
    }

    #[test]
    fn real32_sent_for_an_int_is_a_c_cast() {
        assert_eq!(
            decode_set(3.0, wire_type::REAL32, ParamKind::Int32),
            Ok(ParamValue::Int32(3))
        );
        assert_eq!(
            decode_set(3.5, wire_type::REAL32, ParamKind::Int32),
            Err(ParamError::WrongType)
        );
        assert_eq!(
            decode_set(f32::NAN, wire_type::REAL32, ParamKind::Int32),
            Err(ParamError::WrongType)
        );
    }

    #[test]
    fn int_wire_types_accept_c_cast_and_bytewise() {
        assert_eq!(
            decode_set(5.0, wire_type::INT32, ParamKind::Int32),
            Ok(ParamValue::Int32(5))
        );
        assert_eq!(
            decode_set(f32::from_bits(5), wire_type::UINT8, ParamKind::Int32),
            Ok(ParamValue::Int32(5))
        );
        assert_eq!(
            decode_set(f32::from_bits(0xFF), wire_type::INT8, ParamKind::Int32),
            Ok(ParamValue::Int32(-1))
        );
        assert_eq!(
            decode_set(1.0, wire_type::INT32, ParamKind::Float),
            Err(ParamError::WrongType)
        );
        assert_eq!(
            decode_set(1.0, 10, ParamKind::Float),
            Err(ParamError::WrongType)
        );
    }
}
