//! The ground station in the lockstep: the station's end of the simulator's sim-time gate
//! (`sitl::server::gate`, where the protocol is described).
//!
//! The simulator is in lockstep with the autopilot only (DESIGN §1). A ground station on the
//! same two cores is not: on the shared machines here the host stops a vCPU for ~100 ms about
//! once a second (measured: a thread sleeping 1 ms sees 9–11 gaps > 50 ms in 10 s, even under
//! SCHED_FIFO), and at 10× real time that is the autopilot's whole offboard-loss timeout
//! (COM_OF_LOSS_T, 1 s of sim time). So `airball fly` starts `airball-sitl --gate ADDR`, and the
//! simulator sends no HIL_SENSOR stamped later than the time we last allowed. The flight raises
//! the allowed time with every setpoint it sends (`vehicle clock + lead`), so the vehicle is
//! never more than `lead` of sim time ahead of its setpoint stream, whatever the scheduler
//! does, and `--speed-factor max` runs as fast as the three processes together can go.
//!
//! While nothing streams (connect, landing) the gate is open. A frame held for longer than
//! [`GATE_ESCAPE`] of wall time goes out anyway (the simulator counts it), so a ground station
//! that stopped sending can slow a run but not deadlock it.
//!
//! Earlier versions held the frames in a TCP proxy on the autopilot's simulator link; that put
//! two thread wake-ups and two loopback hops into every exchange (about half of this process's
//! CPU time at `max`), where the simulator-side gate costs one datagram per setpoint.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Arc, Mutex};

pub use sitl::server::gate::GATE_ESCAPE;
use sitl::server::gate::{DATAGRAM_LEN, OPEN, decode_status, encode_allow};

/// Sends between two reads of the simulator's status datagrams (they only come after a hold).
const DRAIN_EVERY: u32 = 64;

#[derive(Debug)]
struct State {
    /// The allowance asked for last [µs] ([`OPEN`] = open).
    value: u64,
    /// Whether `value` has been sent (the simulator's address may not be known yet).
    sent: bool,
    seq: u32,
    /// The simulator's gate socket, from its hello.
    sim: Option<SocketAddr>,
    escapes: u64,
    held_us: u64,
    sends_since_drain: u32,
}

/// The station's end of the gate: a UDP socket on 127.0.0.1 the simulator says hello to.
#[derive(Debug)]
pub struct Gate {
    socket: UdpSocket,
    state: Mutex<State>,
}

impl Gate {
    /// Bind an ephemeral 127.0.0.1 port (pass [`Gate::local_addr`] to `airball-sitl --gate`).
    /// The gate is open until told otherwise.
    pub fn bind() -> io::Result<Arc<Self>> {
        let socket = UdpSocket::bind("127.0.0.1:0")?;
        socket.set_nonblocking(true)?;
        Ok(Arc::new(Self {
            socket,
            state: Mutex::new(State {
                value: OPEN,
                sent: true,
                seq: 0,
                sim: None,
                escapes: 0,
                held_us: 0,
                sends_since_drain: 0,
            }),
        }))
    }

    /// Where the simulator's gate must send (`--gate`).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        match self.state.lock() {
            Ok(s) => s,
            Err(p) => p.into_inner(),
        }
    }

    /// Read the simulator's STATUS datagrams (hello and hold reports) without blocking.
    fn drain(&self, st: &mut State) {
        let mut buf = [0u8; 64];
        for _ in 0..256 {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    let Some((escapes, held_us)) = decode_status(&buf[..n]) else {
                        continue;
                    };
                    if st.sim.is_none_or(|s| s == from) {
                        // The first status is the hello: it tells where the gate listens.
                        if st.sim.is_none() {
                            st.sim = Some(from);
                            st.sent = false;
                        }
                        st.escapes = u64::from(escapes);
                        st.held_us = held_us;
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => return,
            }
        }
    }

    fn set(&self, v: u64) {
        let mut st = self.state();
        if st.value == v && st.sent {
            return;
        }
        st.value = v;
        st.sent = false;
        st.sends_since_drain += 1;
        if st.sim.is_none() || st.sends_since_drain >= DRAIN_EVERY {
            st.sends_since_drain = 0;
            self.drain(&mut st);
        }
        let Some(sim) = st.sim else {
            return; // sent once the hello arrives
        };
        st.seq = st.seq.wrapping_add(1);
        let d = encode_allow(st.seq, st.value);
        debug_assert_eq!(d.len(), DATAGRAM_LEN);
        // Loopback UDP to a bound socket only fails when the simulator is gone, and then the
        // run is over anyway; the next change tries again.
        st.sent = self.socket.send_to(&d, sim).is_ok();
    }

    /// Let sensors through up to sim time `t_us`.
    pub fn allow_until(&self, t_us: u64) {
        self.set(t_us.min(OPEN - 1));
    }

    /// Let everything through.
    pub fn open(&self) {
        self.set(OPEN);
    }

    /// Whether the simulator's hello has arrived (the gate can hold it).
    pub fn connected(&self) -> bool {
        let mut st = self.state();
        if st.sim.is_none() {
            self.drain(&mut st);
        }
        st.sim.is_some()
    }

    /// Wall time the simulator held sensors in all [µs] (as it last reported).
    pub fn held_us(&self) -> u64 {
        let mut st = self.state();
        self.drain(&mut st);
        st.held_us
    }

    /// Frames the simulator let out after [`GATE_ESCAPE`] without our allowance.
    pub fn escapes(&self) -> u64 {
        let mut st = self.state();
        self.drain(&mut st);
        st.escapes
    }
}
