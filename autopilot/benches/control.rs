//! Control-path micro-benchmarks (DESIGN §8: a control tick under 5 µs).
//!
//! - `allocation/solve`: the bare decomposition u = A⁺ w (12×6 matvec) plus 6 hypot + 6 atan2,
//!   the figure control_literature §4.2 quotes (84–104 ns on the prototype); target < 200 ns;
//! - `allocation/allocate_*`: the full physical allocator (weights, attitude priority, shaft
//!   logic, residual passes, servo model), in hover and mid-flip (shafts swinging, weighted);
//! - `controller/update`: one SMC tick;
//! - `tick/controller+allocation`: both, with the anti-windup feedback; the estimator is a
//!   separate module (another stage of the tick) and is not included here;
//! - `*_diff` (`allocation/allocate_hover_diff`, `allocation/allocate_flipping_diff`,
//!   `tick/controller+allocation_diff`): the same with the differential allocation
//!   (ALLOC_METHOD 1), side by side with the baseline.

// criterion_group! generates an undocumented public function.
#![allow(missing_docs)]

use autopilot::allocation::{AllocMethod, Allocator, AllocatorConfig};
use autopilot::control::{SmcConfig, SmcController};
use autopilot::model::VehicleModel;
use autopilot::types::{Estimate, PoseReference, ROTORS, Wrench};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;

const DT: f64 = 0.004;

fn hover_wrench(m: &VehicleModel, q: &UnitQuaternion<f64>) -> Wrench {
    Wrench {
        force_frd: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -m.weight_n())),
        torque_frd: Vector3::new(0.05, -0.1, 0.02),
    }
}

fn estimate(q: UnitQuaternion<f64>) -> Estimate {
    Estimate {
        time_us: 0,
        p_ned: Vector3::new(0.01, -0.02, 0.005),
        v_ned: Vector3::new(0.05, 0.0, -0.02),
        q_ned_frd: q,
        omega_frd: Vector3::new(0.1, 0.8, -0.05),
        attitude_valid: true,
        position_valid: true,
    }
}

fn config(method: AllocMethod) -> AllocatorConfig {
    AllocatorConfig {
        method,
        ..AllocatorConfig::default()
    }
}

fn bench(c: &mut Criterion) {
    let m = VehicleModel::default();
    let q = UnitQuaternion::from_euler_angles(0.3, 0.9, -0.2);
    let w = hover_wrench(&m, &q);

    let alloc = Allocator::new(m, AllocatorConfig::default());
    c.bench_function("allocation/solve", |b| {
        b.iter(|| {
            let u = alloc.solve(black_box(&w));
            let mut out = [(0.0, 0.0); ROTORS];
            for (i, o) in out.iter_mut().enumerate() {
                let (c, s) = (u[2 * i], u[2 * i + 1]);
                *o = ((c * c + s * s).sqrt(), s.atan2(c));
            }
            out
        })
    });

    for (method, suffix) in [
        (AllocMethod::Pinv, ""),
        (AllocMethod::Differential, "_diff"),
    ] {
        let mut settled = Allocator::new(m, config(method));
        for _ in 0..500 {
            settled.allocate(&w, None, DT);
        }
        c.bench_function(&format!("allocation/allocate_hover{suffix}"), |b| {
            b.iter(|| settled.allocate(black_box(&w), None, DT))
        });

        // Mid-flip: the demanded direction turns every call, shafts lag, weights are active.
        let mut flipping = Allocator::new(m, config(method));
        let mut angle = 0.0f64;
        c.bench_function(&format!("allocation/allocate_flipping{suffix}"), |b| {
            b.iter(|| {
                angle += 90f64.to_radians() * DT;
                let qf = UnitQuaternion::from_scaled_axis(Vector3::y() * angle);
                flipping.allocate(black_box(&hover_wrench(&m, &qf)), None, DT)
            })
        });
    }

    let mut ctrl = SmcController::new(SmcConfig::default(), m);
    let est = estimate(q);
    let mut r = PoseReference::hold(
        Vector3::zeros(),
        q * UnitQuaternion::from_euler_angles(0.01, 0.0, 0.02),
    );
    r.omega_frd = Vector3::new(0.0, 0.8, 0.0);
    c.bench_function("controller/update", |b| {
        b.iter(|| ctrl.update(black_box(&r), black_box(&est), DT))
    });

    for (method, suffix) in [
        (AllocMethod::Pinv, ""),
        (AllocMethod::Differential, "_diff"),
    ] {
        let mut ctrl = SmcController::new(SmcConfig::default(), m);
        let mut alloc = Allocator::new(m, config(method));
        let shafts = [0.1, -0.2, 0.3, 0.0, 1.0, -1.0];
        c.bench_function(&format!("tick/controller+allocation{suffix}"), |b| {
            b.iter(|| {
                let (w, status) = ctrl.update(black_box(&r), black_box(&est), DT);
                let out = alloc.allocate(&w, Some(black_box(&shafts)), DT);
                ctrl.note_allocation(&out.feedback());
                (out.to_outputs(true), status)
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
