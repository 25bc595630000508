//! Parameters → the loop's configuration. The controller, allocation and estimator own their
//! tunables' names and ranges (`SMC_PARAMS`, `ALLOCATOR_PARAMS`, `estimator::PARAMS`); the
//! registry serves them on the wire; this module copies values across on start and on every
//! PARAM_SET. A value the owner refuses keeps the owner's default (and is reported).

use crate::allocation::ALLOCATOR_PARAMS;
use crate::commander::FailsafeAction;
use crate::control::SMC_PARAMS;
use crate::estimator;
use crate::params::ParamStore;
use crate::vehicle::VehicleConfig;

/// Build the loop configuration from the parameter store; returns the names refused.
pub fn vehicle_config(store: &ParamStore) -> (VehicleConfig, Vec<&'static str>) {
    let mut cfg = VehicleConfig::default();
    let mut refused = Vec::new();
    for s in SMC_PARAMS.iter() {
        if let Some(v) = store.get(s.name).map(|v| v.as_f64())
            && cfg.smc.set(s.name, v).is_err()
        {
            refused.push(s.name);
        }
    }
    for s in ALLOCATOR_PARAMS.iter() {
        if let Some(v) = store.get(s.name).map(|v| v.as_f64())
            && cfg.allocator.set(s.name, v).is_err()
        {
            refused.push(s.name);
        }
    }
    for s in estimator::PARAMS {
        if let Some(v) = store.get(s.name).map(|v| v.as_f64())
            && cfg.estimator.set(s.name, v).is_err()
        {
            refused.push(s.name);
        }
    }
    let us = |name: &str, fallback_s: f64| (store.f64_or(name, fallback_s).max(0.0) * 1e6) as u64;
    let c = &mut cfg.commander;
    c.offboard_loss_timeout_us = us("COM_OF_LOSS_T", 1.0);
    c.offboard_loss_action =
        FailsafeAction::from_px4_obl_act(store.get_i32("COM_OBL_RC_ACT").unwrap_or(0));
    c.gcs_loss_timeout_us = us("COM_DL_LOSS_T", 10.0);
    c.gcs_loss_action = FailsafeAction::from_px4_dll_act(store.get_i32("NAV_DLL_ACT").unwrap_or(0));
    // PX4: a negative auto-disarm delay disables it (clamping it to 0 disarmed at once).
    let delay_us = |name: &str, fallback_s: f64| {
        let s = store.f64_or(name, fallback_s);
        if s < 0.0 { u64::MAX } else { (s * 1e6) as u64 }
    };
    c.disarm_after_land_us = delay_us("COM_DISARM_LAND", 2.0);
    c.disarm_preflight_us = delay_us("COM_DISARM_PRFLT", 10.0);
    c.takeoff_alt_m = store.f64_or("MIS_TAKEOFF_ALT", 2.5);
    let g = &mut cfg.guidance;
    g.takeoff_alt_m = c.takeoff_alt_m;
    g.takeoff_speed_mps = store.f64_or("MPC_TKO_SPEED", g.takeoff_speed_mps);
    g.land_speed_mps = store.f64_or("MPC_LAND_SPEED", g.land_speed_mps);
    g.acceptance_radius_m = store.f64_or("NAV_ACC_RAD", g.acceptance_radius_m);
    g.smoother.max_speed_mps = store.f64_or("MPC_XY_CRUISE", g.smoother.max_speed_mps);
    g.smoother.max_accel_mps2 = store.f64_or("MPC_ACC_HOR_MAX", g.smoother.max_accel_mps2);
    // The envelope every reference obeys (guidance::envelope).
    let e = &mut g.smoother.envelope;
    e.xy_vel_max_mps = store.f64_or("MPC_XY_VEL_MAX", e.xy_vel_max_mps);
    e.z_vel_max_up_mps = store.f64_or("MPC_Z_VEL_MAX_UP", e.z_vel_max_up_mps);
    e.z_vel_max_dn_mps = store.f64_or("MPC_Z_VEL_MAX_DN", e.z_vel_max_dn_mps);
    e.acc_hor_max_mps2 = store.f64_or("MPC_ACC_HOR_MAX", e.acc_hor_max_mps2);
    e.acc_up_max_mps2 = store.f64_or("MPC_ACC_UP_MAX", e.acc_up_max_mps2);
    e.acc_down_max_mps2 = store.f64_or("MPC_ACC_DOWN_MAX", e.acc_down_max_mps2);
    for (i, name) in ["MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"]
        .into_iter()
        .enumerate()
    {
        let deg = store.f64_or(name, e.rate_max_frd_radps[i].to_degrees());
        e.rate_max_frd_radps[i] = deg.to_radians();
    }
    g.ff.enabled = store.get_i32("OFB_FF_EST").map_or(g.ff.enabled, |v| v != 0);
    // Actuator failure detection (PX4 FD_ACT_* names; health::actuator_fd). The registry
    // bounds the values; the timeout is stored in ms, the tolerance in degrees.
    let d = &mut cfg.health.detector;
    d.enabled = store.get_i32("FD_ACT_EN").map_or(d.enabled, |v| v != 0);
    d.timeout_s = store
        .get_i32("FD_ACT_MOT_TOUT")
        .map_or(d.timeout_s, |ms| f64::from(ms) * 1e-3);
    d.motor_threshold = store.f64_or("FD_ACT_MOT_THR", d.motor_threshold);
    d.servo_tol_rad = store
        .f64_or("FD_ACT_SRV_TOL", d.servo_tol_rad.to_degrees())
        .to_radians();
    (cfg, refused)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamStore;

    /// Every tunable the stages define is a parameter, and the registry's default is the
    /// stage's own default: one source of truth, checked.
    #[test]
    fn every_stage_tunable_is_a_parameter_with_the_same_default() {
        let store = ParamStore::new();
        let d = VehicleConfig::default();
        let mut missing = vec![];
        let mut differ = vec![];
        let check =
            |name: &'static str, default: f64, missing: &mut Vec<_>, differ: &mut Vec<_>| {
                match store.get(name) {
                    None => missing.push(name),
                    Some(v) => {
                        let v = v.as_f64();
                        if (v - default).abs() > 1e-6 * default.abs().max(1e-6) {
                            differ.push((name, v, default));
                        }
                    }
                }
            };
        for s in SMC_PARAMS.iter() {
            check(
                s.name,
                d.smc.get(s.name).expect("smc"),
                &mut missing,
                &mut differ,
            );
        }
        for s in ALLOCATOR_PARAMS.iter() {
            check(
                s.name,
                d.allocator.get(s.name).expect("alloc"),
                &mut missing,
                &mut differ,
            );
        }
        for s in estimator::PARAMS {
            check(s.name, (s.get)(&d.estimator), &mut missing, &mut differ);
        }
        assert!(
            missing.is_empty(),
            "not in the parameter registry: {missing:?}"
        );
        assert!(
            differ.is_empty(),
            "registry defaults differ from the stage defaults: {differ:?}"
        );
        let (_, refused) = vehicle_config(&store);
        assert!(refused.is_empty(), "{refused:?}");
    }

    /// The FD_ACT_* registry defaults are the detector's defaults, and set values arrive in
    /// SI units.
    #[test]
    fn failure_detection_parameters_map_to_the_detector() {
        use crate::params::ParamValue;
        let mut store = ParamStore::new();
        let (cfg, _) = vehicle_config(&store);
        let (got, want) = (
            cfg.health.detector,
            VehicleConfig::default().health.detector,
        );
        assert_eq!(got.enabled, want.enabled);
        // Registry values are float32.
        for (g, w) in [
            (got.timeout_s, want.timeout_s),
            (got.motor_threshold, want.motor_threshold),
            (got.servo_tol_rad, want.servo_tol_rad),
        ] {
            assert!((g - w).abs() < 1e-6 * w, "{got:?} vs {want:?}");
        }
        for (name, v) in [
            ("FD_ACT_EN", ParamValue::Int32(0)),
            ("FD_ACT_MOT_TOUT", ParamValue::Int32(250)),
            ("FD_ACT_MOT_THR", ParamValue::Float(0.5)),
            ("FD_ACT_SRV_TOL", ParamValue::Float(10.0)),
        ] {
            store.set(name, v).expect(name);
        }
        let (cfg, refused) = vehicle_config(&store);
        let d = cfg.health.detector;
        assert!(refused.is_empty());
        assert!(!d.enabled);
        assert!((d.timeout_s - 0.25).abs() < 1e-9);
        assert!((d.motor_threshold - 0.5).abs() < 1e-6);
        assert!((d.servo_tol_rad - 10f64.to_radians()).abs() < 1e-6);
    }

    /// PX4: a negative auto-disarm delay disables it; zero disarms at once.
    #[test]
    fn negative_auto_disarm_delays_disable_it() {
        use crate::params::ParamValue;
        let mut store = ParamStore::new();
        store
            .set("COM_DISARM_PRFLT", ParamValue::Float(-1.0))
            .expect("set");
        store
            .set("COM_DISARM_LAND", ParamValue::Float(0.0))
            .expect("set");
        let (cfg, _) = vehicle_config(&store);
        assert_eq!(cfg.commander.disarm_preflight_us, u64::MAX);
        assert_eq!(cfg.commander.disarm_after_land_us, 0);
    }
}
