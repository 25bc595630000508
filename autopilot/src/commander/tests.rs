use super::*;

fn ok_ctx() -> Context {
    Context {
        attitude_valid: true,
        position_valid: true,
        landed: true,
        mission_available: true,
        ..Context::default()
    }
}

#[test]
fn px4_mode_encoding_matches_the_reference_table() {
    assert_eq!(FlightMode::Offboard.px4_custom_mode(), 393_216);
    assert_eq!(FlightMode::Hold.px4_custom_mode(), 50_593_792);
    assert_eq!(FlightMode::Takeoff.px4_custom_mode(), 33_816_576);
    assert_eq!(FlightMode::Mission.px4_custom_mode(), 67_371_008);
    assert_eq!(FlightMode::Land.px4_custom_mode(), 100_925_440);
    assert_eq!(FlightMode::Rtl.px4_custom_mode(), 84_148_224);
    for m in [
        FlightMode::Hold,
        FlightMode::Offboard,
        FlightMode::Land,
        FlightMode::Mission,
    ] {
        assert_eq!(FlightMode::from_px4_custom_mode(m.px4_custom_mode()), m);
    }
    assert_eq!(FlightMode::from_px4(4, 0), FlightMode::Mission);
    assert_eq!(FlightMode::from_px4(1, 0), FlightMode::Unsupported);
}

#[test]
fn arming_needs_a_valid_estimate_unless_forced() {
    let mut c = Commander::new(CommanderConfig::default());
    let bad = Context {
        position_valid: false,
        ..ok_ctx()
    };
    assert!(matches!(
        c.request(0, Request::Arm { force: false }, &bad),
        Err(Refusal::TemporarilyRejected(_))
    ));
    assert!(!c.armed());
    c.request(0, Request::Arm { force: true }, &bad).unwrap();
    assert!(c.armed());
}

#[test]
fn offboard_needs_a_fresh_stream_and_falls_back_on_loss() {
    let mut c = Commander::new(CommanderConfig::default());
    let mut ctx = ok_ctx();
    assert!(
        c.request(0, Request::SetMode(FlightMode::Offboard), &ctx)
            .is_err()
    );
    ctx.last_offboard_us = Some(1_000_000);
    c.request(1_100_000, Request::SetMode(FlightMode::Offboard), &ctx)
        .unwrap();
    c.request(1_100_000, Request::Arm { force: false }, &ctx)
        .unwrap();
    ctx.landed = false;
    c.update(1_900_000, &ctx);
    assert_eq!(c.mode(), FlightMode::Offboard);
    // 1 s after the last setpoint (COM_OF_LOSS_T) the failsafe holds.
    c.update(2_000_001, &ctx);
    assert_eq!(c.mode(), FlightMode::Hold);
    assert!(c.take_events().any(|e| matches!(e, Event::Failsafe(_))));
}

#[test]
fn landing_disarms_after_the_configured_delay() {
    let mut c = Commander::new(CommanderConfig::default());
    let mut ctx = ok_ctx();
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    c.request(
        0,
        Request::Takeoff {
            alt_above_home_m: None,
        },
        &ctx,
    )
    .unwrap();
    ctx.landed = false;
    c.update(1_000_000, &ctx);
    ctx.takeoff_done = true;
    c.update(2_000_000, &ctx);
    assert_eq!(c.mode(), FlightMode::Hold);
    assert!(
        c.request(2_000_000, Request::Disarm { force: false }, &ctx)
            .is_err()
    );
    c.request(3_000_000, Request::Land, &ctx).unwrap();
    ctx.landed = true;
    c.update(4_000_000, &ctx);
    assert!(c.armed());
    c.update(6_000_000, &ctx);
    assert!(!c.armed(), "COM_DISARM_LAND = 2 s after touchdown");
}

#[test]
fn idle_on_the_ground_disarms_after_preflight_timeout() {
    let mut c = Commander::new(CommanderConfig::default());
    let ctx = ok_ctx();
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    c.update(9_000_000, &ctx);
    assert!(c.armed());
    c.update(10_000_000, &ctx);
    assert!(!c.armed());
}

#[test]
fn estimate_loss_lands_or_disarms() {
    let mut c = Commander::new(CommanderConfig::default());
    let mut ctx = ok_ctx();
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    ctx.landed = false;
    ctx.position_valid = false;
    c.update(100, &ctx);
    assert_eq!(c.mode(), FlightMode::Land);
    ctx.attitude_valid = false;
    c.update(200, &ctx);
    assert!(!c.armed());
}

#[test]
fn gcs_loss_action_applies_only_when_configured() {
    let cfg = CommanderConfig {
        gcs_loss_timeout_us: 5_000_000,
        gcs_loss_action: FailsafeAction::Land,
        ..CommanderConfig::default()
    };
    let mut c = Commander::new(cfg);
    let mut ctx = ok_ctx();
    ctx.last_gcs_heartbeat_us = Some(0);
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    ctx.landed = false;
    c.update(4_000_000, &ctx);
    assert_eq!(c.mode(), FlightMode::Hold);
    c.update(5_000_001, &ctx);
    assert_eq!(c.mode(), FlightMode::Land);
}

#[test]
fn termination_cuts_motors_and_latches() {
    let mut c = Commander::new(CommanderConfig::default());
    let ctx = Context {
        landed: false,
        ..ok_ctx()
    };
    c.request(0, Request::Arm { force: true }, &ctx).unwrap();
    let g = c.generation();
    c.request(10, Request::Terminate, &ctx).unwrap();
    assert!(!c.armed());
    assert!(c.terminated());
    assert_ne!(c.generation(), g);
}

#[test]
fn actuator_failure_is_critical_then_holds_or_lands() {
    let mut c = Commander::new(CommanderConfig::default());
    let mut ctx = ok_ctx();
    ctx.last_offboard_us = Some(0);
    c.request(0, Request::SetMode(FlightMode::Offboard), &ctx)
        .unwrap();
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    c.take_events().for_each(drop);
    c.actuator_failure("Rotor 2 failure detected", false);
    assert_eq!(c.mode(), FlightMode::Hold);
    let ev: Vec<_> = c.take_events().collect();
    assert_eq!(ev[0], Event::Critical("Rotor 2 failure detected"));
    assert!(ev.contains(&Event::Failsafe("actuator failure: holding position")));
    // Not enough authority: land; a second report while landing keeps landing.
    c.failsafe(FailsafeAction::Land, "insufficient authority");
    assert_eq!(c.mode(), FlightMode::Land);
    c.actuator_failure("Servo 3 stuck", false);
    assert_eq!(c.mode(), FlightMode::Land);
    c.failsafe(FailsafeAction::Land, "again");
    let ev: Vec<_> = c.take_events().collect();
    assert_eq!(
        ev.iter()
            .filter(|e| matches!(e, Event::Failsafe(_)))
            .count(),
        1
    );
    c.actuator_failure("Servo 3 stuck", true);
    assert_eq!(c.mode(), FlightMode::Land);
    // Disarmed: reported, nothing flown.
    c.request(0, Request::Disarm { force: true }, &ctx).unwrap();
    c.actuator_failure("Rotor 1 failure detected", true);
    assert!(!c.armed());
    assert!(
        c.take_events()
            .any(|e| e == Event::Critical("Rotor 1 failure detected"))
    );
}

#[test]
fn a_takeoff_altitude_out_of_range_is_refused() {
    let mut c = Commander::new(CommanderConfig::default());
    let ctx = ok_ctx();
    c.request(0, Request::Arm { force: false }, &ctx).unwrap();
    for alt in [1e9, -1e9, MAX_TAKEOFF_ALT_M + 1.0] {
        let r = c.request(
            0,
            Request::Takeoff {
                alt_above_home_m: Some(alt),
            },
            &ctx,
        );
        assert!(matches!(r, Err(Refusal::Denied(_))), "{alt}: {r:?}");
    }
    assert_ne!(c.mode(), FlightMode::Takeoff);
    c.request(
        0,
        Request::Takeoff {
            alt_above_home_m: Some(3.0),
        },
        &ctx,
    )
    .unwrap();
    assert_eq!(c.mode(), FlightMode::Takeoff);
}

#[test]
fn an_estimator_failure_is_reported_critical_and_the_position_loss_lands() {
    let mut c = Commander::new(CommanderConfig::default());
    let mut ctx = ok_ctx();
    ctx.last_offboard_us = Some(0);
    c.request(0, Request::SetMode(FlightMode::Offboard), &ctx)
        .expect("offboard");
    c.request(0, Request::Arm { force: false }, &ctx)
        .expect("arm");
    ctx.landed = false;
    c.update(4_000, &ctx);
    c.take_events().for_each(drop);
    c.estimator_failure("Position invalid: mocap innovations rejected");
    ctx.position_valid = false;
    c.update(8_000, &ctx);
    let events: Vec<_> = c.take_events().collect();
    assert_eq!(
        events[0],
        Event::Critical("Position invalid: mocap innovations rejected")
    );
    assert!(events.contains(&Event::Failsafe("position estimate lost: landing")));
    assert_eq!(c.mode(), FlightMode::Land);
    assert!(c.armed());
}
