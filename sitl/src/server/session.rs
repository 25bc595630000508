//! One autopilot connection: reading, the freewheel/lockstep loop and frame output; what each
//! frame does is [`super::ingress`].

use std::fmt;
use std::io::{self, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::codec::Frame;
use super::ingress::HilIngress;
use super::lockstep::{Every, LockstepState, Reply};
use super::messages;
use super::{MAX_PENDING_OUT, Server};
use crate::sim::SensorFrame;

/// Why a connection ended.
#[derive(Debug)]
pub(super) enum End {
    /// The autopilot closed the connection.
    Closed,
    /// A socket error (reset, broken pipe, ...).
    Error(io::Error),
    /// The server is shutting down.
    Shutdown,
    /// The physics state stopped being finite; the server stops.
    Diverged,
}

impl fmt::Display for End {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            End::Closed => write!(f, "closed by the autopilot"),
            End::Error(e) => write!(f, "{e}"),
            End::Shutdown => write!(f, "shutdown"),
            End::Diverged => write!(f, "physics diverged"),
        }
    }
}

/// Reads per [`Server::pump`] call (each up to the parser's free space, ≥ 8 KiB).
const MAX_READS_PER_PUMP: usize = 16;

/// Longest single blocking read, so the shutdown flag is checked often enough.
const MAX_BLOCK: Duration = Duration::from_millis(100);

/// The socket plus its current mode, so that mode switches cost a syscall only when they change.
struct Conn {
    stream: TcpStream,
    nonblocking: bool,
    read_timeout: Option<Duration>,
}

impl Conn {
    fn set_nonblocking(&mut self, on: bool) -> io::Result<()> {
        if self.nonblocking != on {
            self.stream.set_nonblocking(on)?;
            self.nonblocking = on;
        }
        Ok(())
    }

    fn set_read_timeout(&mut self, t: Duration) -> io::Result<()> {
        if self.read_timeout != Some(t) {
            self.stream.set_read_timeout(Some(t))?;
            self.read_timeout = Some(t);
        }
        Ok(())
    }
}

/// Per-connection state.
struct Session {
    lockstep: LockstepState,
    /// Lockstep replies that asked for a step and have not been served yet.
    pending_steps: u32,
    /// When the current lockstep wait began, and whether it was logged as a stall.
    waiting_since: Option<(Instant, bool)>,
    /// When the last lockstep frame was written (its reply not read yet).
    sent_at: Option<Instant>,
    /// When the reply that the next frame answers was read.
    reply_at: Option<Instant>,
}

impl Server {
    /// Serve one autopilot until it disconnects or `shutdown` is set.
    pub(super) fn serve(&mut self, stream: TcpStream, shutdown: &AtomicBool) -> End {
        let mut conn = Conn {
            stream,
            nonblocking: false,
            read_timeout: None,
        };
        if let Err(e) = conn
            .stream
            .set_nodelay(true)
            .and_then(|()| conn.set_nonblocking(true))
        {
            return End::Error(e);
        }
        self.parser.clear();
        self.writer.out.clear();
        self.hil_state = None;
        self.heartbeat = Every::new(1_000_000, self.sim.time_us());
        self.pacer.reset();
        self.freewheel_pacer.reset();
        let mut s = Session {
            lockstep: LockstepState::new(self.period_us),
            pending_steps: 0,
            waiting_since: None,
            sent_at: None,
            reply_at: None,
        };
        let end = match self.session_loop(&mut conn, &mut s, shutdown) {
            Ok(end) => end,
            Err(e) => End::Error(e),
        };
        self.counters.stale_replies += s.lockstep.stale_replies();
        end
    }

    fn session_loop(
        &mut self,
        conn: &mut Conn,
        s: &mut Session,
        shutdown: &AtomicBool,
    ) -> io::Result<End> {
        loop {
            if shutdown.load(Ordering::Relaxed) {
                return Ok(End::Shutdown);
            }
            if self.sim.non_finite_at_us().is_some() {
                return Ok(End::Diverged);
            }
            if s.lockstep.is_active() {
                if !self.lockstep_turn(conn, s)? {
                    return Ok(End::Closed);
                }
                continue;
            }
            if !self.pump(conn, s)? {
                return Ok(End::Closed);
            }
            if s.lockstep.is_active() {
                // The first lockstep reply arrived: the blocking lockstep reads take over.
                self.enter_lockstep(conn)?;
                continue;
            }
            let next_us = self.sim.time_us() + self.period_us;
            match self.freewheel_pacer.deadline(next_us) {
                Some(deadline) if deadline > Instant::now() => {
                    if !self.wait_for_data(conn, Some(deadline))? {
                        return Ok(End::Closed);
                    }
                }
                _ => self.exchange(conn, s, false)?,
            }
        }
    }

    /// Lockstep from here on: the socket blocks (at most [`MAX_BLOCK`] per read or write), so
    /// that a wait for the autopilot costs one `read` and no mode switches, unless a spin is
    /// configured.
    fn enter_lockstep(&mut self, conn: &mut Conn) -> io::Result<()> {
        conn.stream.set_write_timeout(Some(MAX_BLOCK))?;
        conn.set_read_timeout(MAX_BLOCK)?;
        conn.set_nonblocking(false)
    }

    /// One turn of the lockstep loop: act on the frames read so far (step when a reply asks for
    /// it), else wait for the autopilot. `Ok(false)`: end of stream.
    fn lockstep_turn(&mut self, conn: &mut Conn, s: &mut Session) -> io::Result<bool> {
        let before = s.pending_steps;
        while let Some(frame) = self.parser.next_frame() {
            self.dispatch(frame, s);
        }
        if before == 0
            && s.pending_steps > 0
            && let Some(sent) = s.sent_at.take()
        {
            self.timing.reply_wait.record(sent.elapsed());
            s.reply_at = Some(Instant::now());
        }
        if !self.writer.out.is_empty() {
            self.flush(conn)?;
        }
        if s.pending_steps > 0 {
            s.pending_steps -= 1;
            s.waiting_since = None;
            self.exchange(conn, s, true)?;
            return Ok(true);
        }
        if self.parser.resync_stalled() {
            return Ok(true);
        }
        let (since, logged) = *s.waiting_since.get_or_insert((Instant::now(), false));
        let waited = since.elapsed();
        if !logged && waited >= Duration::from_millis(self.cfg.stall_log_ms) {
            self.counters.stalls += 1;
            s.waiting_since = Some((since, true));
            self.log(format_args!(
                "no HIL_ACTUATOR_CONTROLS for {:.1} s of wall time at sim time {:.3} s; \
                 still waiting",
                waited.as_secs_f64(),
                self.sim_s()
            ));
        }
        self.read_lockstep(conn)
    }

    /// Wait for the autopilot's bytes: spin on non-blocking reads for `spin_us` when configured,
    /// then one blocking read (at most [`MAX_BLOCK`]; the caller loops and checks shutdown and
    /// stalls). `Ok(false)`: end of stream.
    fn read_lockstep(&mut self, conn: &mut Conn) -> io::Result<bool> {
        let spin = Duration::from_micros(self.cfg.spin_us);
        if !spin.is_zero() {
            conn.set_nonblocking(true)?;
            let start = Instant::now();
            loop {
                match self.parser.fill_from(&mut conn.stream) {
                    Ok(0) => return Ok(false),
                    // The socket stays non-blocking: the next turn spins first again.
                    Ok(_) => return Ok(true),
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                        if start.elapsed() >= spin {
                            break;
                        }
                        std::hint::spin_loop();
                    }
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            }
            conn.set_nonblocking(false)?;
        }
        still_open(self.parser.fill_from(&mut conn.stream))
    }

    /// Read and dispatch everything available without blocking. `Ok(false)`: end of stream.
    fn pump(&mut self, conn: &mut Conn, s: &mut Session) -> io::Result<bool> {
        // Bounded, so that a client flooding the link cannot starve the frames it should get.
        for _ in 0..MAX_READS_PER_PUMP {
            while let Some(frame) = self.parser.next_frame() {
                self.dispatch(frame, s);
            }
            if !self.writer.out.is_empty() {
                self.flush(conn)?;
            }
            if s.pending_steps > 0 {
                // Step first; whatever else is queued is read on the next pass.
                return Ok(true);
            }
            match self.parser.fill_from(&mut conn.stream) {
                Ok(0) => return Ok(false),
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    if !self.parser.resync_stalled() {
                        return Ok(true);
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(true)
    }

    /// Freewheel: wait until bytes arrive (they land in the parser) or `deadline` passes,
    /// blocking for at most [`MAX_BLOCK`] (the caller loops). `Ok(false)`: end of stream.
    fn wait_for_data(&mut self, conn: &mut Conn, deadline: Option<Instant>) -> io::Result<bool> {
        let mut block = MAX_BLOCK;
        if let Some(d) = deadline {
            block = block.min(d.saturating_duration_since(Instant::now()));
        }
        if !self.writer.out.is_empty() {
            // Output is still pending (the client reads slowly): come back soon to write more.
            block = block.min(Duration::from_millis(1));
        }
        if block < Duration::from_micros(20) {
            // Not worth two mode switches; let the caller act on the deadline.
            return Ok(true);
        }
        conn.set_read_timeout(block)?;
        conn.set_nonblocking(false)?;
        let r = self.parser.fill_from(&mut conn.stream);
        conn.set_nonblocking(true)?;
        still_open(r)
    }

    /// Hand one frame to the link ingress and count its lockstep reply.
    fn dispatch(&mut self, frame: Frame, s: &mut Session) {
        let mut ingress = HilIngress {
            cmd: &mut self.cmd,
            watchdog: &mut self.watchdog,
            hil_state: &mut self.hil_state,
            out: &mut self.writer,
        };
        match ingress.handle(frame, &mut self.sim, &mut s.lockstep) {
            Some(Reply::Step) => s.pending_steps += 1,
            Some(Reply::Drain) => self.counters.drained_replies += 1,
            None => {}
        }
    }

    /// Advance one control period and send the frame.
    fn exchange(&mut self, conn: &mut Conn, s: &mut Session, lockstep: bool) -> io::Result<()> {
        if let Some(gate) = &mut self.gate {
            // Hold before stepping: the ground station has not caught up with this frame yet.
            gate.wait_for(self.sim.time_us() + self.period_us);
        }
        let frame = self.advance();
        if let Some(t_us) = self.sim.non_finite_at_us() {
            // No frame of NaNs: tell the autopilot why the link is about to close instead.
            self.writer
                .push(&messages::statustext_critical(&super::divergence_text(
                    t_us,
                )));
            return self.flush(conn);
        }
        if lockstep {
            self.counters.exchanges += 1;
            self.pacer.pace(frame.time_us);
        } else {
            self.counters.freewheel_frames += 1;
            if self.writer.out.len() > MAX_PENDING_OUT {
                self.counters.dropped_frames += 1;
                return Ok(());
            }
        }
        self.emit_frame(&frame);
        s.lockstep.on_frame_sent(frame.time_us);
        self.flush(conn)?;
        if lockstep {
            let now = Instant::now();
            if let Some(reply) = s.reply_at.take() {
                self.timing.sim_turn.record(now - reply);
            }
            s.sent_at = Some(now);
        }
        self.publish_truth();
        Ok(())
    }

    /// Append one frame's messages in protocol order, HIL_SENSOR last.
    fn emit_frame(&mut self, frame: &SensorFrame) {
        let t = frame.time_us;
        if self.heartbeat.due(t) {
            self.writer.push(&messages::heartbeat());
        }
        if let Some(gps) = &frame.gps {
            let utc = self.utc_at_zero_us + t;
            self.writer.push(&messages::hil_gps(utc, gps));
        }
        if let Some(m) = &frame.mocap {
            self.writer.push(&messages::mocap_odometry(m));
        }
        if let Some(every) = &mut self.hil_state
            && every.due(t)
        {
            self.writer
                .push(&messages::hil_state_quaternion(&self.sim.truth()));
        }
        let (cmd, rpm, thrust) = self.commanded_rotors();
        self.writer.push(&messages::actuator_status(
            t,
            &cmd,
            &rpm,
            &thrust,
            &frame.actuators,
        ));
        self.writer
            .push(&messages::hil_sensor(frame, &mut self.held));
    }

    /// Write as much pending output as the socket takes now.
    fn flush(&mut self, conn: &mut Conn) -> io::Result<()> {
        let out = &mut self.writer.out;
        while !out.is_empty() {
            match conn.stream.write(out) {
                Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
                Ok(n) if n == out.len() => out.clear(),
                Ok(n) => {
                    out.drain(..n);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

/// A read's outcome as "the peer is still there": end of stream is a close; a timeout, an empty
/// non-blocking read or a signal only means nothing arrived yet.
fn still_open(r: io::Result<usize>) -> io::Result<bool> {
    match r {
        Ok(0) => Ok(false),
        Ok(_) => Ok(true),
        Err(e)
            if matches!(
                e.kind(),
                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
            ) =>
        {
            Ok(true)
        }
        Err(e) => Err(e),
    }
}
