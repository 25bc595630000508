//! The ground station in the lockstep: a TCP proxy on the simulator link that holds each
//! HIL_SENSOR until the ground station has caught up with its sim time.
//!
//! The simulator is in lockstep with the autopilot only (DESIGN §1). A ground station on the
//! same two cores is not: on the shared machines here the host stops a vCPU for ~100 ms about
//! once a second (measured: a thread sleeping 1 ms sees 9–11 gaps > 50 ms in 10 s, even under
//! SCHED_FIFO), and at 10× real time that is the autopilot's whole offboard-loss timeout
//! (COM_OF_LOSS_T, 1 s of sim time). So `airball fly` puts itself in the loop: the autopilot's
//! `--sim` goes to this proxy, which forwards everything between it and `airball-sitl` at once,
//! except that a HIL_SENSOR stamped later than the gate's *allowed* time waits. The flight raises
//! the allowed time with every setpoint it sends (`vehicle clock + lead`), so the vehicle is
//! never more than `lead` of sim time ahead of its setpoint stream, whatever the scheduler
//! does, and `--speed-factor max` runs as fast as the three processes together can go.
//!
//! While nothing streams (connect, landing) the gate is open. A gate closed for longer than
//! [`GATE_ESCAPE`] of wall time opens by itself (and counts it), so a ground station that
//! stopped sending can stall a run but not deadlock it.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::frame::leading_frame_len;

/// HIL_SENSOR message id: its first field is `time_usec`, the lockstep time.
const HIL_SENSOR_ID: u32 = 107;
/// Wall time after which a closed gate opens by itself.
pub const GATE_ESCAPE: Duration = Duration::from_millis(500);
/// Gate value meaning "open".
const OPEN: u64 = u64::MAX;

/// The shared gate: the latest sim time [µs] the simulator may send sensors for.
#[derive(Debug)]
pub struct Gate {
    allowed_us: Mutex<u64>,
    changed: Condvar,
    held_us: AtomicU64,
    escapes: AtomicU64,
    stop: AtomicBool,
}

impl Gate {
    /// An open gate.
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            allowed_us: Mutex::new(OPEN),
            changed: Condvar::new(),
            held_us: AtomicU64::new(0),
            escapes: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        })
    }

    fn set(&self, v: u64) {
        let mut a = match self.allowed_us.lock() {
            Ok(a) => a,
            Err(p) => p.into_inner(),
        };
        if *a != v {
            *a = v;
            self.changed.notify_all();
        }
    }

    /// Let sensors through up to sim time `t_us`.
    pub fn allow_until(&self, t_us: u64) {
        self.set(t_us);
    }

    /// Let everything through.
    pub fn open(&self) {
        self.set(OPEN);
    }

    /// Wall time sensors were held back in all [µs].
    pub fn held_us(&self) -> u64 {
        self.held_us.load(Ordering::Relaxed)
    }

    /// Times the gate opened by itself after [`GATE_ESCAPE`].
    pub fn escapes(&self) -> u64 {
        self.escapes.load(Ordering::Relaxed)
    }

    /// Block until a sensor stamped `t_us` may pass (or the escape time passed, or stop).
    pub fn wait_for(&self, t_us: u64) {
        let start = Instant::now();
        let mut a = match self.allowed_us.lock() {
            Ok(a) => a,
            Err(p) => p.into_inner(),
        };
        while t_us > *a && !self.stop.load(Ordering::Relaxed) {
            let left = GATE_ESCAPE.saturating_sub(start.elapsed());
            if left.is_zero() {
                self.escapes.fetch_add(1, Ordering::Relaxed);
                break;
            }
            a = match self.changed.wait_timeout(a, left) {
                Ok((a, _)) => a,
                Err(p) => p.into_inner().0,
            };
        }
        let held = u64::try_from(start.elapsed().as_micros()).unwrap_or(u64::MAX);
        self.held_us.fetch_add(held, Ordering::Relaxed);
    }
}

/// Sim time of a HIL_SENSOR frame, `None` for other frames.
pub fn hil_sensor_time_us(frame: &[u8]) -> Option<u64> {
    let (id, payload) = match frame.first()? {
        0xFD if frame.len() >= 12 => {
            let id = u32::from(frame[7]) | u32::from(frame[8]) << 8 | u32::from(frame[9]) << 16;
            (id, frame.get(10..10 + usize::from(frame[1]))?)
        }
        0xFE if frame.len() >= 8 => (
            u32::from(frame[5]),
            frame.get(6..6 + usize::from(frame[1]))?,
        ),
        _ => return None,
    };
    if id != HIL_SENSOR_ID {
        return None;
    }
    // MAVLink 2 trims trailing zeros: a short payload is zero-extended.
    let mut t = [0u8; 8];
    let n = payload.len().min(8);
    t[..n].copy_from_slice(&payload[..n]);
    Some(u64::from_le_bytes(t))
}

/// Forward `from` → `to`, holding each HIL_SENSOR at the gate. Bytes that are not frames pass
/// through unchanged (the endpoints judge them).
fn forward_gated(mut from: TcpStream, mut to: TcpStream, gate: &Gate) -> io::Result<()> {
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 16);
    let mut chunk = vec![0u8; 1 << 16];
    loop {
        let n = from.read(&mut chunk)?;
        if n == 0 {
            return Ok(());
        }
        buf.extend_from_slice(&chunk[..n]);
        let mut start = 0;
        let mut i = 0;
        while i < buf.len() {
            if buf[i] != 0xFD && buf[i] != 0xFE {
                i += 1;
                continue;
            }
            let Some(len) = leading_frame_len(&buf[i..]) else {
                break; // incomplete: wait for more bytes
            };
            if let Some(t) = hil_sensor_time_us(&buf[i..i + len]) {
                // Everything before this sensor goes out first, then it waits.
                to.write_all(&buf[start..i])?;
                start = i;
                gate.wait_for(t);
            }
            i += len;
        }
        to.write_all(&buf[start..i])?;
        buf.drain(..i);
    }
}

fn forward_plain(mut from: TcpStream, mut to: TcpStream) -> io::Result<()> {
    io::copy(&mut from, &mut to).map(|_| ())
}

/// The proxy: listens for the autopilot, connects to the simulator.
pub struct LockstepProxy {
    listener: TcpListener,
    sim: SocketAddr,
    gate: Arc<Gate>,
    threads: Vec<JoinHandle<()>>,
    streams: Vec<TcpStream>,
}

impl LockstepProxy {
    /// Listen on an ephemeral 127.0.0.1 port for the autopilot; `sim` is the simulator.
    pub fn bind(sim: SocketAddr, gate: Arc<Gate>) -> io::Result<Self> {
        Ok(Self {
            listener: TcpListener::bind("127.0.0.1:0")?,
            sim,
            gate,
            threads: Vec::new(),
            streams: Vec::new(),
        })
    }

    /// Where the autopilot's `--sim` must point.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Accept the autopilot (waiting up to `timeout`, and while `keep_waiting` says so),
    /// connect to the simulator and start forwarding.
    pub fn connect(
        &mut self,
        timeout: Duration,
        keep_waiting: &mut dyn FnMut() -> Result<(), String>,
    ) -> Result<(), String> {
        let io_err = |e: io::Error| format!("lockstep proxy: {e}");
        self.listener.set_nonblocking(true).map_err(io_err)?;
        let deadline = Instant::now() + timeout;
        let ap = loop {
            match self.listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    keep_waiting()?;
                    if Instant::now() > deadline {
                        return Err(format!(
                            "the autopilot did not connect to the lockstep proxy within {:.0} s",
                            timeout.as_secs_f64()
                        ));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(io_err(e)),
            }
        };
        self.start(ap).map_err(io_err)
    }

    fn start(&mut self, ap: TcpStream) -> io::Result<()> {
        ap.set_nonblocking(false)?;
        let sim = TcpStream::connect_timeout(&self.sim, Duration::from_secs(5))?;
        for s in [&ap, &sim] {
            s.set_nodelay(true)?;
        }
        self.streams = vec![ap.try_clone()?, sim.try_clone()?];
        let (ap_rx, sim_tx) = (ap.try_clone()?, sim.try_clone()?);
        let gate = self.gate.clone();
        self.threads.push(std::thread::spawn(move || {
            let _ = forward_gated(sim, ap, &gate);
        }));
        self.threads.push(std::thread::spawn(move || {
            let _ = forward_plain(ap_rx, sim_tx);
        }));
        Ok(())
    }
}

impl Drop for LockstepProxy {
    fn drop(&mut self) {
        self.gate.stop.store(true, Ordering::Relaxed);
        self.gate.open();
        for s in &self.streams {
            let _ = s.shutdown(Shutdown::Both);
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
