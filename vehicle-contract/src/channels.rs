//! The channel map of HIL_ACTUATOR_CONTROLS (DESIGN §2), as one encode/decode pair.
//!
//! Channels 0–5: rotor i+1 command in [0, 1] (fraction of maximum RPM, as an ESC throttle);
//! channels 6–11: shaft angle command of rotor i−5, value × 2π rad (travel ±360°); 12–15 unused.
//! All zero when disarmed.

use std::f64::consts::TAU;

use crate::rotors::ROTORS;

/// Number of HIL_ACTUATOR_CONTROLS channels.
pub const CHANNELS: usize = 16;
/// First shaft-angle channel.
pub const SHAFT_CHANNEL0: usize = ROTORS;

/// Actuator commands in engineering units: what the channels carry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorChannels {
    /// Rotor 1..6 command as a fraction of maximum RPM, in [0, 1].
    pub throttle: [f64; ROTORS],
    /// Rotor 1..6 shaft angle command [rad], within ±2π.
    pub shaft_rad: [f64; ROTORS],
}

impl ActuatorChannels {
    /// The channels, clamped to their ranges; all zero when `armed` is false.
    pub fn encode(&self, armed: bool) -> [f32; CHANNELS] {
        let mut c = [0.0f32; CHANNELS];
        if !armed {
            return c;
        }
        for i in 0..ROTORS {
            c[i] = self.throttle[i].clamp(0.0, 1.0) as f32;
            c[SHAFT_CHANNEL0 + i] = (self.shaft_rad[i] / TAU).clamp(-1.0, 1.0) as f32;
        }
        c
    }

    /// Decode `controls`: non-finite values become 0, values are clamped to their ranges.
    pub fn decode(controls: &[f32; CHANNELS]) -> Self {
        let finite_or_zero = |x: f32| {
            let x = f64::from(x);
            if x.is_finite() { x } else { 0.0 }
        };
        let mut out = Self::default();
        for i in 0..ROTORS {
            out.throttle[i] = finite_or_zero(controls[i]).clamp(0.0, 1.0);
            out.shaft_rad[i] = finite_or_zero(controls[SHAFT_CHANNEL0 + i]).clamp(-1.0, 1.0) * TAU;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_then_decode_is_the_command_within_float32() {
        let cmd = ActuatorChannels {
            throttle: [0.0, 0.25, 0.5, 0.75, 1.0, 0.6],
            shaft_rad: [0.0, 1.0, -1.0, 3.0, -6.0, 6.2],
        };
        let back = ActuatorChannels::decode(&cmd.encode(true));
        for i in 0..ROTORS {
            assert!((back.throttle[i] - cmd.throttle[i]).abs() < 1e-7);
            assert!((back.shaft_rad[i] - cmd.shaft_rad[i]).abs() < 1e-6);
        }
        assert_eq!(cmd.encode(false), [0.0; CHANNELS], "disarmed: all zero");
    }

    #[test]
    fn out_of_range_and_non_finite_channels_are_clamped_or_zeroed() {
        let mut c = [0.0f32; CHANNELS];
        c[0] = 1.5;
        c[1] = f32::NAN;
        c[SHAFT_CHANNEL0] = -3.0;
        c[SHAFT_CHANNEL0 + 1] = f32::INFINITY;
        let d = ActuatorChannels::decode(&c);
        assert_eq!((d.throttle[0], d.throttle[1]), (1.0, 0.0));
        assert_eq!((d.shaft_rad[0], d.shaft_rad[1]), (-TAU, 0.0));
        let wild = ActuatorChannels {
            throttle: [2.0; ROTORS],
            shaft_rad: [100.0; ROTORS],
        };
        let e = wild.encode(true);
        assert_eq!((e[0], e[SHAFT_CHANNEL0]), (1.0, 1.0));
    }
}
