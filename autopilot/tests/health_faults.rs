//! In-flight faults in process: the real simulator injects them, the real vehicle has to find
//! them from its sensors and fly on. Judged on ground truth: time to detect, attitude error,
//! position error, what the commander did.
//!
//! Frames without an IMU take the runtime's path (the plant link refuses them, the vehicle's
//! `sensor_dropout` decides the outputs). Every number is printed; the bounds are the measured
//! values with margin (run with `--nocapture` to see them).

mod common;

use autopilot::commander::FlightMode;
use autopilot::health::ActuatorFault;
use autopilot::plant::geo::Home;
use autopilot::types::PoseReference;
use common::{Rig, SUBSTEPS, quintic, to_inputs};
use nalgebra::{UnitQuaternion, Vector3};
use sitl::faults::FaultChange;
use sitl::sim::ActuatorCommand;

/// Hover height above the ground [m].
const HOVER_M: f64 = 2.0;

/// One control tick as the runtime runs it: a frame whose IMU is not finite is refused.
fn tick(rig: &mut Rig) {
    rig.sim.step_n(SUBSTEPS);
    let frame = rig.sim.sample_sensors();
    let imu = frame.imu;
    let ok = imu
        .accel_frd
        .iter()
        .chain(imu.gyro_frd.iter())
        .all(|x| x.is_finite());
    let out = if ok {
        let inputs = to_inputs(&Home::default(), &frame);
        rig.vehicle.step(frame.time_us, &inputs)
    } else {
        rig.vehicle.sensor_dropout();
        rig.vehicle.status().outputs
    };
    rig.sim
        .set_command(&ActuatorCommand::from_controls(&out.to_controls()));
}

/// Armed in offboard, hovering level `HOVER_M` up; returns the hover point (NED).
fn hovering(seed: u64) -> (Rig, Vector3<f64>) {
    let mut rig = Rig::new(seed);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    let hover = ground - Vector3::z() * HOVER_M;
    rig.climb_to(hover, 3.0);
    (rig, hover)
}

/// Worst errors against a reference over a window, and the vehicle's state at its end.
#[derive(Debug, Default)]
struct Outcome {
    detect_ms: Option<f64>,
    att_max_deg: f64,
    pos_max_m: f64,
    pos_xy_max_m: f64,
    pos_end_m: f64,
    att_end_deg: f64,
}

/// Fly `seconds` with the reference `r(t)` streamed as pose setpoints (as a ground station
/// does; after a failsafe the commander ignores them), judging the truth against the
/// commander's own reference in Hold and against `r` otherwise. `inject` runs once at `at_s`,
/// `each` before every tick.
fn fly_with(
    rig: &mut Rig,
    seconds: f64,
    at_s: f64,
    inject: &mut dyn FnMut(&mut Rig),
    each: &mut dyn FnMut(&mut Rig),
    r: &dyn Fn(f64) -> PoseReference,
) -> Outcome {
    let t0 = rig.now_us();
    let mut out = Outcome::default();
    let mut injected_us = None;
    loop {
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        if t >= seconds {
            break;
        }
        if injected_us.is_none() && t >= at_s {
            inject(rig);
            injected_us = Some(rig.now_us());
        }
        let now = rig.now_us();
        rig.vehicle.set_pose_target(now, r(t));
        each(rig);
        tick(rig);
        // What the vehicle flies is the commander's reference (the streamed one, or the Hold
        // point after a failsafe): judge the truth against it.
        let reference = rig.vehicle.status().reference;
        let truth = rig.truth();
        let ep = (truth.p_ned - reference.p_ned).norm();
        let ea = truth.q_ned_frd.angle_to(&reference.q_ned_frd).to_degrees();
        if injected_us.is_some() {
            out.pos_max_m = out.pos_max_m.max(ep);
            out.pos_xy_max_m = out
                .pos_xy_max_m
                .max((truth.p_ned.xy() - reference.p_ned.xy()).norm());
            out.att_max_deg = out.att_max_deg.max(ea);
        }
        out.pos_end_m = ep;
        out.att_end_deg = ea;
        if let (Some(inj), None, Some((_, at))) =
            (injected_us, out.detect_ms, rig.vehicle.health().first_fault)
        {
            out.detect_ms = Some(at.saturating_sub(inj) as f64 * 1e-3);
        }
    }
    out
}

/// [`fly_with`] without a per-tick hook.
fn fly(
    rig: &mut Rig,
    seconds: f64,
    at_s: f64,
    inject: &mut dyn FnMut(&mut Rig),
    r: &dyn Fn(f64) -> PoseReference,
) -> Outcome {
    fly_with(rig, seconds, at_s, inject, &mut |_| {}, r)
}

fn hold(p: Vector3<f64>) -> impl Fn(f64) -> PoseReference {
    move |_| PoseReference::hold(p, UnitQuaternion::identity())
}

/// Rotor `rotor` fails 1 s into a hover; returns the outcome after `seconds`, the health, and
/// (armed, mode, on the ground).
fn rotor_fails_in_hover(
    rotor: usize,
    seconds: f64,
) -> (
    Outcome,
    autopilot::health::HealthStatus,
    bool,
    FlightMode,
    bool,
) {
    let (mut rig, hover) = hovering(21 + rotor as u64);
    let o = fly(
        &mut rig,
        seconds,
        1.0,
        &mut |r: &mut Rig| r.sim.set_rotor_failed(rotor, true),
        &hold(hover),
    );
    let h = *rig.vehicle.health();
    (
        o,
        h,
        rig.vehicle.armed(),
        rig.vehicle.mode(),
        rig.truth().on_ground,
    )
}

#[test]
fn one_rotor_failing_in_hover_is_found_then_held_or_landed() {
    for rotor in [0usize, 1, 2, 3] {
        let (o, h, armed, mode, on_ground) = rotor_fails_in_hover(rotor, 9.0);
        println!(
            "rotor {} fails in hover: detected in {:.0} ms, attitude max {:.2}°, position max \
             {:.1} mm ({:.1} mm horizontal), authority cut {:.0} % -> {}, at the end {:.1} mm / \
             {:.2}°",
            rotor + 1,
            o.detect_ms.unwrap_or(f64::NAN),
            o.att_max_deg,
            o.pos_max_m * 1e3,
            o.pos_xy_max_m * 1e3,
            h.authority_level * 100.0,
            match (armed, on_ground) {
                (true, false) => format!("{mode:?}"),
                (false, true) => "landed and disarmed".into(),
                other => format!("{other:?}"),
            },
            o.pos_end_m * 1e3,
            o.att_end_deg
        );
        assert_eq!(
            h.first_fault.map(|f| f.0),
            Some(ActuatorFault::RotorFailed(rotor))
        );
        // FD_ACT_MOT_TOUT (100 ms) after the speed is 0.3 × 7372 RPM below the expected: at
        // most τ_down ln(2637 / (2637 − 2212)) = 109 ms from hover speed (less, as the
        // controller raises the command), plus two ticks.
        let d = o.detect_ms.expect("detected");
        assert!(d < 220.0, "detected after {d} ms");
        if h.authority_insufficient {
            // Not enough authority: landed where it was, and the landing disarmed.
            assert!(on_ground && !armed, "rotor {}: {mode:?} {armed}", rotor + 1);
            assert!(o.pos_xy_max_m < 0.3, "{o:?}");
        } else {
            assert!(armed && mode == FlightMode::Hold);
            assert!(o.pos_max_m < 0.2, "{o:?}");
            assert!(o.pos_end_m < 0.01 && o.att_end_deg < 0.5, "{o:?}");
        }
        assert!(o.att_max_deg < 35.0, "attitude {}°", o.att_max_deg);
    }
}

#[test]
fn a_rotor_failing_during_a_translation_stops_the_vehicle_on_five() {
    // 2 m along x in 3 s (peak 1.25 m/s); rotor 2 (on −y, tilting in x) fails half way.
    let (mut rig, hover) = hovering(31);
    let d = Vector3::new(2.0, 0.0, 0.0);
    let path = move |t: f64| {
        let (s, ds, dds) = quintic((t / 3.0).min(1.0));
        PoseReference {
            p_ned: hover + d * s,
            v_ned: d * (ds / 3.0),
            a_ned: d * (dds / 9.0),
            ..PoseReference::hold(hover, UnitQuaternion::identity())
        }
    };
    let o = fly(
        &mut rig,
        7.0,
        1.5,
        &mut |r: &mut Rig| r.sim.set_rotor_failed(1, true),
        &path,
    );
    let stop = rig.vehicle.status().reference.p_ned;
    println!(
        "rotor 2 fails at 1.25 m/s: detected in {:.0} ms, attitude max {:.2}°, error to the \
         reference max {:.1} mm, held at x = {:.2} m ({:.1} mm / {:.2}° at the end)",
        o.detect_ms.unwrap_or(f64::NAN),
        o.att_max_deg,
        o.pos_max_m * 1e3,
        stop.x - hover.x,
        o.pos_end_m * 1e3,
        o.att_end_deg
    );
    assert!(o.detect_ms.expect("detected") < 220.0);
    assert_eq!(rig.vehicle.mode(), FlightMode::Hold);
    assert!(rig.vehicle.armed());
    // Hold stops on the reference where the fault was declared: somewhere along the path.
    assert!((0.3..1.9).contains(&(stop.x - hover.x)), "{stop}");
    assert!(o.att_max_deg < 20.0 && o.pos_max_m < 0.3, "{o:?}");
    assert!(o.pos_end_m < 0.01 && o.att_end_deg < 0.5, "{o:?}");
}

#[test]
fn a_second_rotor_failure_lands() {
    let (mut rig, hover) = hovering(61);
    let t0 = rig.now_us();
    let (mut att_max, mut xy_max) = (0.0f64, 0.0f64);
    let mut texts = vec![];
    let mut touchdown_s = None;
    while rig.now_us() - t0 < 12_000_000 {
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        if (t - 1.0).abs() < 0.002 {
            rig.sim.set_rotor_failed(0, true);
        }
        if (t - 4.0).abs() < 0.002 {
            rig.sim.set_rotor_failed(1, true);
        }
        let now = rig.now_us();
        rig.vehicle
            .set_pose_target(now, PoseReference::hold(hover, UnitQuaternion::identity()));
        tick(&mut rig);
        texts.extend(rig.vehicle.take_events().map(|e| format!("{e:?}")));
        let tr = rig.truth();
        if tr.on_ground && t > 4.0 {
            touchdown_s.get_or_insert(t);
        }
        if t > 4.0 && touchdown_s.is_none() {
            att_max = att_max.max(tr.q_ned_frd.angle().to_degrees());
            xy_max = xy_max.max((tr.p_ned.xy() - hover.xy()).norm());
        }
    }
    let h = *rig.vehicle.health();
    println!(
        "rotors 1 then 2 fail: {:?}; attitude max {att_max:.1}°, horizontal max {:.0} mm, \
         touchdown {:.2} s after the second failure, armed at the end {}",
        texts,
        xy_max * 1e3,
        touchdown_s.unwrap_or(f64::NAN) - 4.0,
        rig.vehicle.armed(),
    );
    assert_eq!(h.failed_rotor_mask, 0b11);
    // The allocation reconfigures for one rotor only: the second failure lands at once.
    let i = texts
        .iter()
        .position(|t| t.contains("Rotor 2 failure"))
        .expect("second failure reported");
    assert!(texts[i + 1].contains("landing"), "{texts:?}");
    assert!(att_max < 30.0 && xy_max < 0.3, "{att_max}° {xy_max} m");
    assert!(touchdown_s.expect("landed") < 4.0 + 4.0);
}

/// What the allocation does about a stuck servo.
#[derive(Clone, Copy, PartialEq)]
enum StuckStrategy {
    /// Its rotor along the fixed direction (the default reaction).
    FixedDirection,
    /// Its rotor stopped, as if failed (the simple alternative).
    StopRotor,
    /// Nothing: detection off, the allocator projects onto the measured shaft as always.
    Undetected,
}

/// Pitch to 30° and back in 2 s each (rotors 2 and 4 tilt with the pitch), servo 2 stuck at
/// level before it starts. Returns the outcome and the vehicle's health at the end.
fn pitch_with_stuck_servo(
    strategy: StuckStrategy,
) -> (Outcome, autopilot::health::HealthStatus, bool, f64) {
    let (mut rig, hover) = hovering(41);
    if strategy == StuckStrategy::Undetected {
        let mut cfg = *rig.vehicle.config();
        cfg.health.detector.enabled = false;
        rig.vehicle.set_config(cfg);
    }
    let pitch = move |t: f64| {
        let a = 30f64.to_radians();
        let (s, ds, _) = if t < 3.0 {
            quintic(((t - 1.0) / 2.0).clamp(0.0, 1.0))
        } else {
            let (s, ds, dds) = quintic(((t - 4.0) / 2.0).clamp(0.0, 1.0));
            (1.0 - s, -ds, -dds)
        };
        let mut r = PoseReference::hold(hover, UnitQuaternion::from_euler_angles(0.0, a * s, 0.0));
        r.omega_frd = Vector3::new(0.0, a * ds / 2.0, 0.0);
        r
    };
    let mut stopped = false;
    let o = fly_with(
        &mut rig,
        8.0,
        0.5,
        &mut |r: &mut Rig| r.sim.apply_fault(FaultChange::Servo(Some(1), true)),
        &mut |r: &mut Rig| {
            if strategy == StuckStrategy::StopRotor
                && !stopped
                && r.vehicle.health().first_fault.is_some()
            {
                stopped = r.vehicle.set_failed_rotor(Some(1));
            }
        },
        &pitch,
    );
    let h = *rig.vehicle.health();
    // The busiest rotor's thrust in the final hover: the margin left for control.
    let busiest = rig
        .vehicle
        .status()
        .outputs
        .thrust_n
        .iter()
        .fold(0.0f64, |a, &b| a.max(b));
    (o, h, rig.vehicle.armed(), busiest)
}

#[test]
fn a_stuck_servo_is_found_when_it_is_asked_to_tilt_and_flown_around() {
    let (o, h, armed, f_fixed) = pitch_with_stuck_servo(StuckStrategy::FixedDirection);
    let (stop, _, _, f_stop) = pitch_with_stuck_servo(StuckStrategy::StopRotor);
    let (blind, _, _, _) = pitch_with_stuck_servo(StuckStrategy::Undetected);
    println!(
        "servo 2 stuck, pitch to 30°: detected {:.0} ms after the fault (the pitch starts \
         500 ms after it); fixed direction: attitude max {:.2}°, position max {:.1} mm, busiest \
         rotor in hover {:.1} N; rotor stopped instead: {:.2}°, {:.1} mm, {:.1} N; undetected \
         (FD_ACT_EN 0, flying the pitch on): {:.2}°, {:.1} mm",
        o.detect_ms.unwrap_or(f64::NAN),
        o.att_max_deg,
        o.pos_max_m * 1e3,
        f_fixed,
        stop.att_max_deg,
        stop.pos_max_m * 1e3,
        f_stop,
        blind.att_max_deg,
        blind.pos_max_m * 1e3
    );
    let Some((ActuatorFault::ServoStuck(1, at), _)) = h.first_fault else {
        panic!("{:?}", h.first_fault);
    };
    assert!(at.abs() < 2f64.to_radians(), "stuck at {at} rad");
    // The shaft is asked to move once the pitch starts (0.5 s after the fault); it is 20° off
    // its command a few hundred ms later, then the 100 ms timeout.
    let d = o.detect_ms.expect("detected");
    assert!((500.0..1500.0).contains(&d), "{d} ms");
    assert!(armed && !h.authority_insufficient);
    assert!(o.att_max_deg < 5.0 && o.pos_max_m < 0.1, "{o:?}");
    assert!(o.pos_end_m < 0.01 && o.att_end_deg < 0.5, "{o:?}");
    // Why keep the rotor: the others carry less (a sixth of the weight stays on it).
    assert!(f_fixed < f_stop - 3.0, "{f_fixed} N vs {f_stop} N");
}

#[test]
fn imu_loss_bridges_a_glitch_and_lands_blind_when_it_lasts() {
    // 0.12 s without IMU: bridged on the held outputs, the flight goes on.
    let (mut rig2, hover2) = hovering(52);
    let t0 = rig2.now_us();
    let (mut drift_max, mut tilt_max) = (0.0f64, 0.0f64);
    while rig2.now_us() - t0 < 3_000_000 {
        let t = (rig2.now_us() - t0) as f64 * 1e-6;
        let mut f = rig2.sim.faults();
        let off = (1.0..1.12).contains(&t);
        if f.imu_off() != off {
            f.set_imu_off(off);
            rig2.sim.set_faults(f);
        }
        let now = rig2.now_us();
        rig2.vehicle
            .set_pose_target(now, PoseReference::hold(hover2, UnitQuaternion::identity()));
        tick(&mut rig2);
        let tr = rig2.truth();
        if t > 1.0 {
            drift_max = drift_max.max((tr.p_ned - hover2).norm());
            tilt_max = tilt_max.max(tr.q_ned_frd.angle().to_degrees());
        }
    }
    println!(
        "IMU glitch 0.12 s in hover: position max {:.1} mm, attitude max {:.2}°, mode {:?}",
        drift_max * 1e3,
        tilt_max,
        rig2.vehicle.mode()
    );
    assert!(rig2.vehicle.armed() && rig2.vehicle.mode() == FlightMode::Offboard);
    assert!(rig2.vehicle.counters().sensor_dropouts >= 29);
    assert!(drift_max < 0.05 && tilt_max < 2.0, "{drift_max} {tilt_max}");

    // For good: bridge, blind descent, disarm on the ground.
    let td = lose_imu_for_good(53, None);
    println!(
        "IMU lost for good at {HOVER_M} m: touchdown at {:.2} s at {:.2} m/s down, {:.2} m/s \
         sideways (free fall: {:.2} m/s), {:.2} m from the hover point, tilt {:.1}°; disarmed \
         at {:.2} s, at rest {:.2} m away",
        td.at_s,
        td.v_down,
        td.v_side,
        (2.0 * 9.80665 * HOVER_M).sqrt(),
        td.offset_m,
        td.tilt_deg,
        td.disarmed_s,
        td.rest_offset_m
    );
    assert!(td.v_down < 4.0, "{td:?}");
    assert!(
        td.offset_m < 0.4 && td.tilt_deg < 30.0 && td.v_side < 1.0,
        "{td:?}"
    );
    assert!(td.disarmed_s > td.at_s && td.disarmed_s < 2.2, "{td:?}");
}

/// The vehicle at its first ground contact after losing the IMU in hover for good.
#[derive(Debug)]
struct Touchdown {
    at_s: f64,
    v_down: f64,
    v_side: f64,
    offset_m: f64,
    tilt_deg: f64,
    disarmed_s: f64,
    rest_offset_m: f64,
}

fn lose_imu_for_good(seed: u64, ratio: Option<f64>) -> Touchdown {
    let (mut rig, hover) = hovering(seed);
    if let Some(r) = ratio {
        let mut cfg = *rig.vehicle.config();
        cfg.health.imu_loss.descent_thrust_ratio = r;
        rig.vehicle.set_config(cfg);
    }
    let mut f = rig.sim.faults();
    f.set_imu_off(true);
    rig.sim.set_faults(f);
    let t0 = rig.now_us();
    let mut prev = rig.truth();
    let mut td: Option<Touchdown> = None;
    while rig.now_us() - t0 < 5_000_000 {
        tick(&mut rig);
        let tr = rig.truth();
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        if tr.on_ground && td.is_none() {
            td = Some(Touchdown {
                at_s: t,
                v_down: prev.v_ned.z,
                v_side: prev.v_ned.xy().norm(),
                offset_m: (prev.p_ned.xy() - hover.xy()).norm(),
                tilt_deg: prev.q_ned_frd.angle().to_degrees(),
                disarmed_s: f64::NAN,
                rest_offset_m: f64::NAN,
            });
        }
        if let Some(d) = td.as_mut()
            && d.disarmed_s.is_nan()
            && !rig.vehicle.armed()
        {
            d.disarmed_s = t;
        }
        prev = tr;
    }
    let mut d = td.expect("touched down");
    d.rest_offset_m = (prev.p_ned.xy() - hover.xy()).norm();
    d
}

/// The blind-descent thrust ratio against impact speed and open-loop drift (the table in
/// `health::imu_loss`).
#[test]
fn blind_descent_ratio_trades_impact_speed_against_drift() {
    let mut rows = vec![];
    for ratio in [0.05, 0.6, 0.7, 0.85] {
        let td = lose_imu_for_good(53, Some(ratio));
        println!(
            "ratio {ratio:4}: touchdown at {:.2} s, {:.2} m/s down, {:.2} m/s sideways, \
             {:.2} m off, tilt {:.1}°",
            td.at_s, td.v_down, td.v_side, td.offset_m, td.tilt_deg
        );
        rows.push(td);
    }
    for w in rows.windows(2) {
        assert!(w[1].v_down < w[0].v_down, "less thrust, harder landing");
        assert!(w[1].tilt_deg > w[0].tilt_deg, "longer descent, more tilt");
    }
}

/// The pytest translation card (tests/test_faults.py) in process, for the open five-rotor
/// hold problem (issue 12/16): binary-default parameters, 2.5 m up, one constant target 3 m
/// north at MPC_XY_CRUISE 1 m/s, rotor 2 off FAIL_S (default 1.5) s after the start, the
/// actuator command applied DELAY (default 3) control ticks late, as the real binaries' link
/// adds. Prints a timeline every EVERY s; knobs MINW, PH, AW, ATTK, POSK, STEP, ALZ override the
/// alignment weight floor, partner hold, anti-windup τ, attitude/position gain scales, servo
/// step and zero-weight misalignment. Measured on main 5dc4a1f (tilt max after the fault /
/// land declared at): DELAY 0: 8.7°, 9.0°, 6.1° for FAIL_S 1.5/2.0/2.5; DELAY 2: 8.3°, 13.6°,
/// 14.3° (lands at 0.88 s); DELAY 3: 66.7° (lands at 2.6 s), 8.4°, 8.0°; DELAY 4: 14.1°, 43°
/// (lands 1.51 s), 59° (0.88 s); six rotors (no fault in the window) fail from DELAY 5.
/// Ignored: it fails today; the bounds are the card's (tilt < 35°, held or landed safely).
#[test]
#[ignore = "open: the five-rotor hold after a translation has too little delay margin"]
fn five_rotor_hold_after_a_translation_with_link_latency() {
    use autopilot::guidance::offboard::PositionTarget;
    let fail_after: f64 = std::env::var("FAIL_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.5);
    let seed: u64 = std::env::var("SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(31);
    let (mut cfg, _) =
        autopilot::runtime::params_map::vehicle_config(&autopilot::params::ParamStore::new());
    let mut rig = Rig::with(sitl::airframe::Airframe::default(), seed, cfg);
    rig.arm_offboard();
    let ground = rig.vehicle.status().estimate.p_ned;
    let hover = ground - Vector3::z() * 2.5;
    rig.climb_to(hover, 3.0);
    cfg.guidance.smoother.max_speed_mps = 1.0;
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    if let Some(v) = env("MINW") {
        cfg.allocator.min_weight = v;
    }
    if let Some(v) = env("PH") {
        cfg.health.partner_hold_s = v;
    }
    if let Some(v) = env("AW") {
        cfg.smc.aw_tau_s = v;
    }
    if let Some(v) = env("ATTK") {
        cfg.smc.att_k *= v;
        cfg.smc.att_lambda *= v;
    }
    if let Some(v) = env("POSK") {
        cfg.smc.pos_k *= v;
        cfg.smc.pos_lambda *= v;
    }
    if let Some(v) = env("STEP") {
        cfg.allocator.max_step_rad = v;
    }
    if let Some(v) = env("ALZ") {
        cfg.allocator.align_zero_rad = v;
    }
    rig.vehicle.set_config(cfg);
    let target = hover + Vector3::new(3.0, 0.0, 0.0);
    let t0 = rig.now_us();
    let mut failed_at = None;
    let mut last_print = -1.0;
    let delay: usize = std::env::var("DELAY")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let every: f64 = std::env::var("EVERY")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.05);
    let mut queue = std::collections::VecDeque::new();
    let mut tilt_max_deg: f64 = 0.0;
    loop {
        let t = (rig.now_us() - t0) as f64 * 1e-6;
        if t > fail_after + 8.0 {
            break;
        }
        if failed_at.is_none() && t >= fail_after {
            rig.sim.set_rotor_failed(1, true);
            failed_at = Some(t);
            println!("fail at x={:.3}", rig.truth().p_ned.x - hover.x);
        }
        let now = rig.now_us();
        rig.vehicle.set_position_target(
            now,
            PositionTarget {
                p_ned: [Some(target.x), Some(target.y), Some(target.z)],
                ..Default::default()
            },
        );
        {
            rig.sim.step_n(SUBSTEPS);
            let frame = rig.sim.sample_sensors();
            let inputs = to_inputs(&Home::default(), &frame);
            let out = rig.vehicle.step(frame.time_us, &inputs);
            queue.push_back(ActuatorCommand::from_controls(&out.to_controls()));
            while queue.len() > delay {
                let c = queue.pop_front().unwrap();
                rig.sim.set_command(&c);
            }
        }
        if let Some(tf) = failed_at {
            let tt = t - tf;
            if tt - last_print >= every {
                last_print = tt;
                let tr = rig.truth();
                let st = rig.vehicle.status();
                let tilt = (tr.q_ned_frd * Vector3::z())
                    .angle(&Vector3::z())
                    .to_degrees();
                tilt_max_deg = tilt_max_deg.max(tilt);
                let (sat, fs, ts, thr, sh) = st
                    .allocation
                    .map(|a| {
                        (
                            a.saturation,
                            a.force_scale,
                            a.torque_scale,
                            a.thrust_n,
                            a.shaft_ref_rad,
                        )
                    })
                    .unwrap_or_default();
                println!(
                    "{tt:5.2} {:?} p=({:+.3},{:+.3},{:+.3}) tilt={tilt:5.1} ref=({:+.3},{:+.3}) sat={sat:#06x} fs={fs:.2} ts={ts:.2} thr={:?} sh={:?} F={:?} M={:?}",
                    rig.vehicle.mode(),
                    tr.p_ned.x - hover.x,
                    tr.p_ned.y - hover.y,
                    tr.p_ned.z - hover.z,
                    st.reference.p_ned.x - hover.x,
                    st.reference.v_ned.x,
                    thr.map(|x| (x * 10.0).round() / 10.0),
                    sh.map(|x| (x.to_degrees()).round()),
                    st.wrench
                        .force_frd
                        .map(|x| (x * 10.0).round() / 10.0)
                        .as_slice(),
                    st.wrench
                        .torque_frd
                        .map(|x| (x * 100.0).round() / 100.0)
                        .as_slice()
                );
            }
        }
    }
    println!(
        "tilt max {tilt_max_deg:.1}° after the fault, {:?} at the end",
        rig.vehicle.mode()
    );
    assert!(tilt_max_deg < 35.0, "tilt {tilt_max_deg:.1}°");
}
