//! The UDP links on real sockets (127.0.0.1, instance ports 60–69 only): unsolicited
//! HEARTBEAT to the default remote, a full parameter download, two peers on one link, telemetry
//! sent after the tick showing its result, and one datagram per message at real time but one
//! per poll when the vehicle clock runs unpaced.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use autopilot::link::wire::{Payload, encode_v2, parse_datagram};
use autopilot::link::{FakeVehicle, GcsServer, LinkConfig, UdpEndpoint};
use autopilot::params::{ParamPersistence, ParamStore};
use mavlink_ext::airball::*;

const INSTANCE: u16 = 60;

fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// Instance 60's PX4 ports, with the GCS link's remote moved off the shared 14550 to instance
/// 61's API remote so that no other process's ground station port is touched.
fn config() -> LinkConfig {
    let mut cfg = LinkConfig::px4_sitl(INSTANCE);
    cfg.gcs = Some(UdpEndpoint {
        bind: addr(18570 + INSTANCE),
        remote: addr(14540 + INSTANCE + 1),
    });
    cfg
}

fn client(port: u16) -> UdpSocket {
    let s = UdpSocket::bind(addr(port)).expect("bind client");
    s.set_nonblocking(true).expect("non-blocking");
    s
}

/// Every decodable message waiting on `s`.
fn drain(s: &UdpSocket) -> Vec<(u8, MavMessage)> {
    let mut buf = [0u8; 65_536];
    let mut out = Vec::new();
    while let Ok(n) = s.recv(&mut buf) {
        parse_datagram(&buf[..n], |r| {
            if let Ok(f) = r
                && let Ok(m) = f.decode()
            {
                out.push((f.sys_id, m));
            }
        });
    }
    out
}

fn send(s: &UdpSocket, to: SocketAddr, msg: &MavMessage) {
    let mut buf = Vec::new();
    encode_v2(&mut buf, 0, 255, 190, &Payload::from_message(msg));
    s.send_to(&buf, to).expect("send");
}

/// Poll the server on a fake clock (4 ms per tick) until `done` or a 5 s wall-clock limit.
fn run(
    server: &mut GcsServer,
    veh: &mut FakeVehicle,
    now: &mut u64,
    mut done: impl FnMut() -> bool,
) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) {
        *now += 4_000;
        server.poll(*now, veh);
        std::thread::sleep(Duration::from_millis(1));
        if done() {
            return true;
        }
    }
    false
}

#[test]
fn unsolicited_heartbeat_param_download_and_two_peers() {
    let api_remote = client(14540 + INSTANCE);
    let gcs_remote = client(14540 + INSTANCE + 1);
    let mut server = GcsServer::new(config(), ParamStore::new(), ParamPersistence::disabled())
        .expect("bind links");
    let mut veh = FakeVehicle::new();
    let mut now = 0;
    let sysid = (1 + INSTANCE) as u8;

    // 1. Both default remotes get a HEARTBEAT without having sent anything.
    let mut got_api = Vec::new();
    let mut got_gcs = Vec::new();
    assert!(run(&mut server, &mut veh, &mut now, || {
        got_api.extend(drain(&api_remote));
        got_gcs.extend(drain(&gcs_remote));
        let hb = |v: &Vec<(u8, MavMessage)>| {
            v.iter().any(|(s, m)| *s == sysid && matches!(m, MavMessage::HEARTBEAT(h) if h.autopilot == MavAutopilot::MAV_AUTOPILOT_PX4))
        };
        hb(&got_api) && hb(&got_gcs)
    }));

    // 2. PARAM_REQUEST_LIST from the API client: every parameter arrives.
    let n = ParamStore::new().len();
    let api_link = server.local_addr(1).unwrap();
    assert_eq!(api_link, addr(14580 + INSTANCE));
    send(
        &api_remote,
        api_link,
        &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: sysid,
            target_component: 1,
        }),
    );
    let mut indices = std::collections::BTreeSet::new();
    assert!(
        run(&mut server, &mut veh, &mut now, || {
            for (_, m) in drain(&api_remote) {
                if let MavMessage::PARAM_VALUE(v) = m {
                    assert_eq!(usize::from(v.param_count), n);
                    indices.insert(v.param_index);
                }
            }
            indices.len() == n
        }),
        "got {} of {n} parameters",
        indices.len()
    );

    // 3. A second client on the same link (ephemeral port) says hello and gets traffic too,
    //    while the default remote keeps receiving.
    let other = UdpSocket::bind(addr(0)).unwrap();
    other.set_nonblocking(true).unwrap();
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    send(&other, api_link, &hb);
    let (mut other_n, mut remote_n) = (0, 0);
    assert!(
        run(&mut server, &mut veh, &mut now, || {
            other_n += drain(&other)
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
                .count();
            remote_n += drain(&api_remote)
                .iter()
                .filter(|(_, m)| matches!(m, MavMessage::ATTITUDE(_)))
                .count();
            other_n >= 10 && remote_n >= 10
        }),
        "peer got {other_n}, default remote got {remote_n}"
    );
    assert_eq!(server.peers(1), vec![other.local_addr().unwrap()]);
    assert!(
        !veh.gcs_heartbeats.is_empty(),
        "GCS heartbeat reported to the vehicle"
    );
    // The peer expires after 10 s of (sim-time) silence; the default remote stays.
    for _ in 0..2600 {
        now += 4_000;
        server.poll(now, &mut veh);
    }
    assert!(server.peers(1).is_empty());
    assert_eq!(server.remote_addr(1), Some(addr(14540 + INSTANCE)));
    let tx = server.tx_stats(1).unwrap();
    assert!(tx.datagrams > 0 && tx.errors == 0, "{tx:?}");
}

/// Instance `i`'s ports with the GCS remote moved to instance i+1's API remote (as [`config`]
/// does), and the two remotes' sockets.
fn config_for(i: u16) -> (LinkConfig, UdpSocket, UdpSocket) {
    let mut cfg = LinkConfig::px4_sitl(i);
    cfg.gcs = Some(UdpEndpoint {
        bind: addr(18570 + i),
        remote: addr(14540 + i + 1),
    });
    (cfg, client(14540 + i), client(14540 + i + 1))
}

/// Frames per datagram waiting on `s`.
fn frames_per_datagram(s: &UdpSocket) -> Vec<usize> {
    let mut buf = [0u8; 65_536];
    let mut out = Vec::new();
    while let Ok(n) = s.recv(&mut buf) {
        let mut k = 0;
        parse_datagram(&buf[..n], |r| k += usize::from(r.is_ok()));
        out.push(k);
    }
    out
}

#[test]
fn transmit_after_the_tick_reports_the_vehicle_as_the_tick_left_it() {
    let (cfg, api_remote, _gcs_remote) = config_for(62);
    let mut server =
        GcsServer::new(cfg, ParamStore::new(), ParamPersistence::disabled()).expect("bind");
    let mut veh = FakeVehicle::new();
    let mut now = 0;
    assert!(run(&mut server, &mut veh, &mut now, || !drain(&api_remote)
        .is_empty()));
    std::thread::sleep(Duration::from_millis(20));
    drain(&api_remote);
    // The vehicle loop: links in, the tick changes the vehicle (here: it arms), reply to the
    // simulator, links out. The HEARTBEAT that goes out on the change must show it now.
    now += 4_000;
    server.receive(now, &mut veh);
    veh.snap.armed = true;
    server.transmit(now, &mut veh);
    std::thread::sleep(Duration::from_millis(20));
    let armed = drain(&api_remote).into_iter().any(|(_, m)| {
        matches!(m, MavMessage::HEARTBEAT(h)
            if h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
    });
    assert!(
        armed,
        "the change made by the tick went out in the same poll"
    );
}

#[test]
fn one_datagram_per_message_at_real_time_one_per_poll_when_unpaced() {
    let (cfg, api_remote, _gcs_remote) = config_for(64);
    let mut server =
        GcsServer::new(cfg, ParamStore::new(), ParamPersistence::disabled()).expect("bind");
    let mut veh = FakeVehicle::new();
    // Real time: 4 ms of vehicle time per 4 ms of wall time, for 0.3 s.
    let t0 = Instant::now();
    let mut now = 0u64;
    while t0.elapsed() < Duration::from_millis(300) {
        now = t0.elapsed().as_micros() as u64;
        server.poll(now, &mut veh);
        std::thread::sleep(Duration::from_millis(4));
    }
    let paced = frames_per_datagram(&api_remote);
    assert!(
        !paced.is_empty() && paced.iter().all(|&k| k == 1),
        "{paced:?}"
    );
    // Unpaced: 4 ms of vehicle time per poll, polls back to back (hundreds of × real time).
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_millis(150) {
        now += 4_000;
        server.poll(now, &mut veh);
        frames_per_datagram(&api_remote);
    }
    let mut unpaced = Vec::new();
    for _ in 0..250 {
        now += 4_000;
        server.poll(now, &mut veh);
        unpaced.extend(frames_per_datagram(&api_remote));
    }
    assert!(
        unpaced.len() <= 250,
        "at most one datagram per poll: {}",
        unpaced.len()
    );
    assert!(
        unpaced.iter().any(|&k| k > 1),
        "frames share datagrams: {unpaced:?}"
    );
}
