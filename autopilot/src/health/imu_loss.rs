//! IMU loss: what the outputs do while the plant link delivers frames without an IMU.
//!
//! Without gyro and accelerometer there is no attitude, so nothing can be controlled (and the
//! plant link refuses such frames whole, so no other sensor gets through either). PX4's last
//! resort is flight termination. A fall from hover height is the worst landing there is, so
//! this does a little better with what is known at the moment of loss:
//!
//! 1. **bridge** (`bridge_s`, 0.2 s): hold the last outputs. They were balancing the vehicle a
//!    tick ago, so a short glitch passes with the attitude barely disturbed;
//! 2. **blind descent**: keep the last shaft angles and scale every rotor's thrust by
//!    `descent_thrust_ratio` (0.7), so the vehicle sinks at about g(1 − ratio) ≈ 2.9 m/s² with
//!    the torques still nearly balanced. It lasts the time to fall the last estimated height
//!    above the ground from the last vertical speed, plus `touchdown_margin_s` (0.3 s), capped
//!    at `max_descent_s` (2 s);
//! 3. **disarm**: motors off, on the ground (or, from higher than the cap covers, a fall for
//!    the rest of the way).
//!
//! Open loop the attitude diverges, and faster the longer the descent lasts: the descent drag
//! acts below the centre of mass and tilts the vehicle, the tilt turns thrust sideways. The
//! ratio trades impact speed against that drift; measured from 2 m in the simulator
//! (`tests/health_faults.rs`, seed 53, at touchdown):
//!
//! | ratio | down [m/s] | sideways [m/s] | offset [m] | tilt |
//! |---|---|---|---|---|
//! | motors cut | 5.9 | 0.0 | 0.01 | 5° |
//! | 0.6 | 3.9 | 0.3 | 0.10 | 14° |
//! | **0.7** | 3.4 | 0.6 | 0.19 | 20° |
//! | 0.85 | 2.6 | 1.8 | 0.83 | 38° |
//!
//! 0.7 takes two thirds of the impact energy of a fall away and stays within 0.2 m and 20°.
//! Pure.

use crate::model::VehicleModel;
use crate::types::{ActuatorOutputs, ROTORS};

/// IMU-loss settings (Copy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuLossConfig {
    /// Hold the last outputs this long before descending [s]. Default 0.2 s.
    pub bridge_s: f64,
    /// Thrust scale during the blind descent, in (0, 1]. Default 0.7.
    pub descent_thrust_ratio: f64,
    /// Extra descent time after the computed touchdown [s]. Default 0.3 s.
    pub touchdown_margin_s: f64,
    /// Longest blind descent [s]. Default 2 s (the open-loop tilt grows quickly after that).
    pub max_descent_s: f64,
}

impl Default for ImuLossConfig {
    fn default() -> Self {
        Self {
            bridge_s: 0.2,
            descent_thrust_ratio: 0.7,
            touchdown_margin_s: 0.3,
            max_descent_s: 2.0,
        }
    }
}

/// What to send while the IMU is missing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImuLossAction {
    /// Keep sending the last outputs (bridging, or not armed).
    Hold,
    /// The blind descent (the first tick of it is `starting`).
    Descend {
        /// Outputs to send.
        outputs: ActuatorOutputs,
        /// This is the first descent tick (for the failsafe event).
        starting: bool,
    },
    /// Time is up: disarm.
    Disarm,
}

/// IMU-loss state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuLoss {
    lost_s: f64,
    at_loss: Option<ActuatorOutputs>,
    descent_s: Option<f64>,
}

impl ImuLoss {
    /// Not lost.
    pub fn new() -> Self {
        Self::default()
    }

    /// A frame with an IMU arrived: the loss is over.
    pub fn on_frame(&mut self) {
        *self = Self::default();
    }

    /// How long the IMU has been missing [s] (0 when it is not).
    pub fn lost_s(&self) -> f64 {
        self.lost_s
    }

    /// One refused frame, `dt_s` after the previous one. `last` are the outputs in force,
    /// `height_m` the last estimated height above the ground [m], `v_down_mps` the last
    /// estimated vertical speed [m/s, positive down].
    pub fn on_dropout(
        &mut self,
        cfg: &ImuLossConfig,
        model: &VehicleModel,
        dt_s: f64,
        last: &ActuatorOutputs,
        height_m: f64,
        v_down_mps: f64,
    ) -> ImuLossAction {
        let at_loss = *self.at_loss.get_or_insert(*last);
        if dt_s.is_finite() && dt_s > 0.0 {
            self.lost_s += dt_s.min(0.1);
        }
        if !at_loss.armed || self.lost_s < cfg.bridge_s {
            return ImuLossAction::Hold;
        }
        let starting = self.descent_s.is_none();
        let ratio = cfg.descent_thrust_ratio.clamp(0.05, 1.0);
        let descent_s = *self
            .descent_s
            .get_or_insert_with(|| descent_time_s(cfg, model, ratio, height_m, v_down_mps));
        if self.lost_s >= cfg.bridge_s + descent_s {
            return ImuLossAction::Disarm;
        }
        let mut outputs = at_loss;
        for i in 0..ROTORS {
            outputs.thrust_n[i] = at_loss.thrust_n[i] * ratio;
            outputs.throttle[i] = model.thrust_to_throttle(outputs.thrust_n[i]);
        }
        ImuLossAction::Descend { outputs, starting }
    }
}

/// Time to fall `height_m` from `v_down_mps` at g(1 − ratio), plus the margin, capped.
fn descent_time_s(
    cfg: &ImuLossConfig,
    model: &VehicleModel,
    ratio: f64,
    height_m: f64,
    v_down_mps: f64,
) -> f64 {
    let h = if height_m.is_finite() {
        height_m.max(0.0)
    } else {
        0.0
    };
    let v = if v_down_mps.is_finite() {
        v_down_mps
    } else {
        0.0
    };
    let a = (model.gravity_m_s2 * (1.0 - ratio)).max(0.1);
    let t = (-v + (v * v + 2.0 * a * h).sqrt()) / a;
    (t + cfg.touchdown_margin_s).clamp(0.0, cfg.max_descent_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bridges_then_descends_on_less_thrust_then_disarms() {
        let cfg = ImuLossConfig::default();
        let model = VehicleModel::default();
        let last = ActuatorOutputs {
            thrust_n: [12.2, 12.2, 12.2, 12.2, 0.0, 0.0],
            throttle: [0.36, 0.36, 0.36, 0.36, 0.0, 0.0],
            shaft_rad: [0.1; ROTORS],
            armed: true,
        };
        let mut l = ImuLoss::new();
        let mut actions = vec![];
        for _ in 0..1000 {
            let a = l.on_dropout(&cfg, &model, 0.004, &last, 2.0, 0.0);
            actions.push(a);
            if a == ImuLossAction::Disarm {
                break;
            }
        }
        let n_hold = actions
            .iter()
            .take_while(|a| **a == ImuLossAction::Hold)
            .count();
        assert_eq!(n_hold, 49, "0.2 s of 4 ms frames");
        let ImuLossAction::Descend { outputs, starting } = actions[n_hold] else {
            panic!("{:?}", actions[n_hold]);
        };
        assert!(starting);
        assert!((outputs.thrust_n[0] - 0.7 * 12.2).abs() < 1e-9);
        assert!(outputs.throttle[0] < 0.36 && outputs.shaft_rad == last.shaft_rad);
        // From 2 m at 0.3 g: √(2·2/2.94) = 1.17 s, + 0.3 s margin.
        let descend = actions.len() - n_hold - 1;
        let t = descend as f64 * 0.004;
        assert!((t - 1.466).abs() < 0.01, "{t}");
        assert_eq!(actions.last(), Some(&ImuLossAction::Disarm));
        // Back to normal, and nothing to do while disarmed.
        l.on_frame();
        assert_eq!(l.lost_s(), 0.0);
        let idle = ActuatorOutputs::default();
        for _ in 0..1000 {
            assert_eq!(
                l.on_dropout(&cfg, &model, 0.004, &idle, 2.0, 0.0),
                ImuLossAction::Hold
            );
        }
    }

    #[test]
    fn descent_time_uses_speed_and_is_bounded() {
        let cfg = ImuLossConfig::default();
        let m = VehicleModel::default();
        // Already sinking at 0.7 m/s (Land): shorter.
        let t_land = descent_time_s(&cfg, &m, 0.7, 2.0, 0.7);
        let t_hover = descent_time_s(&cfg, &m, 0.7, 2.0, 0.0);
        assert!(t_land < t_hover);
        assert_eq!(descent_time_s(&cfg, &m, 0.7, 500.0, 0.0), cfg.max_descent_s);
        assert_eq!(descent_time_s(&cfg, &m, 0.7, f64::NAN, f64::NAN), 0.3);
        assert_eq!(descent_time_s(&cfg, &m, 0.7, -1.0, 0.0), 0.3);
    }
}
