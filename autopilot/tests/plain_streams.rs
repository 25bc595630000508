//! Offboard streams through the link in closed loop: the real protocol core (`GcsCore`, the
//! MAVLink decode and validation) hands setpoints to the real `Runtime` and `Vehicle`, flown
//! against the real simulator in lockstep; judged on the simulator's ground truth.
//!
//! - Plain streams (no derivatives) are followed with estimated feed-forward
//!   (`guidance::ff_estimate`): quaternion only at 50 Hz through a 360° yaw in 20 s within 1°
//!   after the first 0.5 s; position only at 1 m/s within 2 cm; both with 0–20 ms delivery
//!   jitter and 10 % of the setpoints dropped. The same flight with `OFB_FF_EST` = 0 (the
//!   behaviour before) is measured beside it.
//! - The envelope (`guidance::envelope`): the fly-away sequence of issue 12 (velocity-only
//!   8 m/s up for 1 s, then a position 1 m above, five cycles) is flown at MPC_Z_VEL_MAX_UP
//!   and reported once.

mod common;
mod link_support;

use autopilot::link::{CoreConfig, GcsCore, GeoPoint, LinkKind, Outgoing, RxFrame};
use autopilot::params::{ParamPersistence, ParamStore};
use autopilot::plant::geo::Home;
use autopilot::runtime::{Runtime, params_map};
use autopilot::vehicle::{Vehicle, VehicleConfig};
use common::{Rig, SUBSTEPS, to_inputs};
use link_support::{frame, texts};
use mavlink_ext::airball::*;
use nalgebra::{UnitQuaternion, Vector3};
use sitl::airframe::Airframe;
use sitl::sim::ActuatorCommand;

/// Deterministic xorshift in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The sender's clock runs this far ahead of the vehicle's [ms] (its own boot time).
const SENDER_OFFSET_MS: u32 = 5_000;

struct LinkRig {
    rig: Rig,
    rt: Runtime,
    core: GcsCore,
    home: Home,
    texts: Vec<String>,
    /// Frames in flight: (arrival time [µs], frame).
    in_flight: Vec<(u64, RxFrame)>,
}

impl LinkRig {
    /// Hover 3 m up in offboard, then hand the vehicle to a runtime behind a protocol core.
    fn hover(cfg: VehicleConfig) -> (Self, Vector3<f64>) {
        let mut rig = Rig::with(Airframe::default(), 5, cfg);
        rig.arm_offboard();
        let ground = rig.vehicle.status().estimate.p_ned;
        let origin = ground + Vector3::new(0.0, 0.0, -3.0);
        rig.climb_to(origin, 4.0);
        let vehicle = std::mem::replace(&mut rig.vehicle, Vehicle::new(cfg));
        let rt = Runtime::new(vehicle, GeoPoint::FLORIDA_TECH);
        let core = GcsCore::new(
            CoreConfig::default(),
            &[LinkKind::Gcs],
            ParamStore::new(),
            ParamPersistence::disabled(),
        );
        let r = Self {
            rig,
            rt,
            core,
            home: Home::default(),
            texts: Vec::new(),
            in_flight: Vec::new(),
        };
        (r, origin)
    }

    fn now_us(&self) -> u64 {
        self.rig.sim.time_us()
    }

    /// Send `f` now; it arrives after `delay_us`.
    fn send(&mut self, f: RxFrame, delay_us: u64) {
        let at = self.now_us() + delay_us;
        self.in_flight.push((at, f));
    }

    /// One tick: physics, the link poll with the frames that have arrived, the vehicle.
    fn tick(&mut self) {
        self.rig.sim.step_n(SUBSTEPS);
        let sensors = self.rig.sim.sample_sensors();
        let now = sensors.time_us;
        let mut arrived: Vec<(u64, RxFrame)> = Vec::new();
        self.in_flight.retain(|(at, f)| {
            let due = *at <= now;
            if due {
                arrived.push((*at, f.clone()));
            }
            !due
        });
        arrived.sort_by_key(|(at, _)| *at);
        let frames: Vec<(usize, RxFrame)> = arrived.into_iter().map(|(_, f)| (0, f)).collect();
        self.core.step(now, &frames, &mut self.rt);
        let out: Vec<Outgoing> = self.core.outbox().drain().collect();
        self.texts.extend(texts(&out));
        let inputs = to_inputs(&self.home, &sensors);
        let cmd = self.rt.step(now, &inputs);
        self.rig
            .sim
            .set_command(&ActuatorCommand::from_controls(&cmd.to_controls()));
    }

    fn sender_ms(&self) -> u32 {
        (self.now_us() / 1000) as u32 + SENDER_OFFSET_MS
    }
}

/// The configuration the binary flies with (registry defaults), `OFB_FF_EST` as given.
fn config(ff: bool) -> VehicleConfig {
    let mut cfg = params_map::vehicle_config(&ParamStore::new()).0;
    cfg.guidance.ff.enabled = ff;
    cfg
}

/// SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, position only (yaw and rates ignored).
fn position_only(stamp_ms: u32, p: Vector3<f64>) -> RxFrame {
    position_msg(stamp_ms, 0x0DF8, p, Vector3::zeros())
}

fn position_msg(stamp_ms: u32, mask: u16, p: Vector3<f64>, v: Vector3<f64>) -> RxFrame {
    frame(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: stamp_ms,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(mask),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        },
    ))
}

/// SET_ATTITUDE_TARGET with the quaternion only (rates and thrust ignored).
fn quaternion_only(stamp_ms: u32, q: UnitQuaternion<f64>) -> RxFrame {
    let c = q.into_inner().coords; // (x, y, z, w)
    frame(&MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: stamp_ms,
        q: [c.w as f32, c.x as f32, c.y as f32, c.z as f32],
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: 0.0,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_retain(0x47),
        thrust_body: [0.0; 3],
    }))
}

/// Errors of a tracked stream after its first 0.5 s: (max, RMS).
#[derive(Debug, Default)]
struct Track {
    max: f64,
    sum_sq: f64,
    n: u32,
}

impl Track {
    fn add(&mut self, e: f64) {
        self.max = self.max.max(e);
        self.sum_sq += e * e;
        self.n += 1;
    }
    fn rms(&self) -> f64 {
        (self.sum_sq / f64::from(self.n.max(1))).sqrt()
    }
}

/// Stream `sample(t)` frames at 50 Hz (stamped with the sender's sample time), delivered
/// 0–20 ms late, 10 % dropped, for `seconds`; `judge(t, rig)` after every tick.
fn stream(
    r: &mut LinkRig,
    seconds: f64,
    period_ms: u64,
    mut sample: impl FnMut(f64, u32) -> Vec<RxFrame>,
    mut judge: impl FnMut(f64, &LinkRig),
) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let t0 = r.now_us();
    let mut next_send = t0;
    while r.now_us() < t0 + (seconds * 1e6) as u64 {
        if r.now_us() >= next_send {
            let t = (r.now_us() - t0) as f64 * 1e-6;
            let stamp = r.sender_ms();
            for f in sample(t, stamp) {
                if rng.next() >= 0.1 {
                    let delay = (rng.next() * 20_000.0) as u64;
                    r.send(f, delay);
                }
            }
            next_send += period_ms * 1000;
        }
        r.tick();
        let t = (r.now_us() - t0) as f64 * 1e-6;
        judge(t, r);
    }
}

/// The yaw flight: attitude error on ground truth against the sender's trajectory at the
/// same instant, after the first 0.5 s [deg].
fn fly_yaw(ff: bool) -> Track {
    let (mut r, origin) = LinkRig::hover(config(ff));
    let rate = std::f64::consts::TAU / 20.0;
    let q_at = |t: f64| UnitQuaternion::from_euler_angles(0.0, 0.0, rate * t.max(0.0));
    let mut track = Track::default();
    stream(
        &mut r,
        20.0,
        20,
        |t, stamp| {
            vec![
                position_only(stamp, origin),
                quaternion_only(stamp, q_at(t)),
            ]
        },
        |t, r| {
            if t > 0.5 {
                let q = r.rig.sim.truth().q_ned_frd;
                track.add(q.angle_to(&q_at(t)).to_degrees());
            }
        },
    );
    println!(
        "quaternion-only 360° yaw in 20 s, OFB_FF_EST={}: max {:.3}°, RMS {:.3}°",
        u8::from(ff),
        track.max,
        track.rms()
    );
    track
}

/// The position flight: 1 m/s north after a 2 s smooth ramp-up; error on ground truth
/// against the sender's trajectory at the same instant, from 2.5 s [m].
fn fly_north(ff: bool) -> Track {
    let (mut r, origin) = LinkRig::hover(config(ff));
    // Speed ramps 0 → 1 m/s over 2 s as the minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵,
    // τ = t / 2; its integral 2 (2.5τ⁴ − 3τ⁵ + τ⁶) reaches 1 m at 2 s; then constant.
    let dist = |t: f64| {
        if t < 2.0 {
            let tau = t / 2.0;
            2.0 * (2.5 * tau.powi(4) - 3.0 * tau.powi(5) + tau.powi(6))
        } else {
            1.0 + (t - 2.0)
        }
    };
    let p_at = |t: f64| origin + Vector3::new(dist(t.max(0.0)), 0.0, 0.0);
    let mut track = Track::default();
    stream(
        &mut r,
        10.0,
        20,
        |t, stamp| vec![position_only(stamp, p_at(t))],
        |t, r| {
            if t > 2.5 {
                track.add((r.rig.sim.truth().p_ned - p_at(t)).norm());
            }
        },
    );
    println!(
        "position-only 1 m/s, OFB_FF_EST={}: max {:.4} m, RMS {:.4} m",
        u8::from(ff),
        track.max,
        track.rms()
    );
    track
}

#[test]
fn a_quaternion_only_yaw_stream_is_tracked_within_a_degree() {
    let with = fly_yaw(true);
    assert!(with.max < 1.0, "{with:?}");
    // Without the estimate (the behaviour before) the same stream lags by degrees.
    let without = fly_yaw(false);
    assert!(without.max > 5.0, "{without:?}");
}

#[test]
fn a_position_only_stream_at_1_mps_is_tracked_within_2_cm() {
    let with = fly_north(true);
    assert!(with.max < 0.02, "{with:?}");
    let without = fly_north(false);
    assert!(without.max > 0.1, "{without:?}");
}

/// Issue 12's fly-away sequence through the link: velocity-only 8 m/s up for 1 s (20 Hz),
/// then a position 1 m above the reported position for 6 s (20 Hz), five times. Flown at
/// MPC_Z_VEL_MAX_UP (3 m/s) and said once; never more than 30° of tilt; every stop within
/// 0.3 m from 4 s after it was commanded to its end.
#[test]
fn the_fly_away_sequence_is_flown_at_the_climb_limit_and_reported_once() {
    let (mut r, _) = LinkRig::hover(config(true));
    let (mut peak_climb, mut peak_tilt): (f64, f64) = (0.0, 0.0);
    let mut worst_settled: f64 = 0.0;
    for _cycle in 0..5 {
        let t0 = r.now_us();
        while r.now_us() < t0 + 1_000_000 {
            if (r.now_us() - t0) % 50_000 < 4000 {
                let stamp = r.sender_ms();
                r.send(
                    position_msg(
                        stamp,
                        0x0DC7,
                        Vector3::zeros(),
                        Vector3::new(0.0, 0.0, -8.0),
                    ),
                    0,
                );
            }
            r.tick();
            let truth = r.rig.sim.truth();
            peak_climb = peak_climb.max(-truth.v_ned.z);
            peak_tilt = peak_tilt.max((truth.q_ned_frd * Vector3::z()).z.acos().to_degrees());
        }
        let target = r.rt.vehicle.status().estimate.p_ned + Vector3::new(0.0, 0.0, -1.0);
        let t1 = r.now_us();
        while r.now_us() < t1 + 6_000_000 {
            if (r.now_us() - t1) % 50_000 < 4000 {
                let stamp = r.sender_ms();
                r.send(position_only(stamp, target), 0);
            }
            r.tick();
            let truth = r.rig.sim.truth();
            peak_climb = peak_climb.max(-truth.v_ned.z);
            peak_tilt = peak_tilt.max((truth.q_ned_frd * Vector3::z()).z.acos().to_degrees());
            if r.now_us() >= t1 + 4_000_000 {
                worst_settled = worst_settled.max((truth.p_ned - target).norm());
            }
        }
    }
    let limited: Vec<_> = r.texts.iter().filter(|t| t.contains("limited")).collect();
    println!(
        "fly-away x5: peak climb {peak_climb:.2} m/s, tilt {peak_tilt:.1}°, worst settled {worst_settled:.3} m, texts {limited:?}"
    );
    assert!(peak_climb < 3.3, "{peak_climb}");
    assert!(peak_tilt < 30.0, "{peak_tilt}");
    assert!(worst_settled < 0.3, "{worst_settled}");
    assert_eq!(
        limited,
        ["Offboard vel limited to 3.0 m/s (MPC_Z_VEL_MAX_UP)"],
        "{:?}",
        r.texts
    );
}
