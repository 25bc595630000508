//! The save writer: one thread that makes the parameter and mission files durable, so that the
//! control loop never waits for a disk.
//!
//! The loop hands a [`SaveWriter`] a job (path, a closure that renders the file's bytes from a
//! snapshot, a generation number, and where to answer) and goes on; the thread renders the
//! bytes and writes them atomically ([`super::write_atomic_mode`]: temporary file, fsync,
//! rename, directory fsync), then answers [`Done`] with the generation and the result. Jobs
//! waiting for the thread are coalesced by path (the latest state wins: a job that is replaced
//! is answered with the result of the one that replaced it, whose state includes it), and the
//! channel is bounded ([`QUEUE_DEPTH`]): a full queue refuses the job at once, it never blocks
//! the loop. The acknowledgement of a change (PARAM_VALUE, MISSION_ACK) is queued by the
//! protocol only when the [`Done`] of a generation that includes it arrives, so
//! "acknowledged ⇒ on disk" holds whatever the disk's latency.
//!
//! ## Test-only hook
//!
//! `AIRBALL_TEST_HOLD_SAVE=<dir>` (read once when the writer starts; **for tests only**, never
//! set it on a vehicle) lets a test stop a save inside its critical window: when the file
//! `<dir>/arm` exists as a save has written and fsynced its temporary file and not yet renamed
//! it, the writer removes `arm`, writes the temporary file's path and a newline to the FIFO
//! `<dir>/held`, and then blocks reading the FIFO `<dir>/release` until its writer closes it.
//! `tests/test_persistence.py` SIGKILLs the autopilot while a save is held, so every kill
//! lands inside the window instead of by luck.

use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, SyncSender};
use std::time::Duration;

use super::persist::{commit_temp, temp_path, write_temp};

/// Jobs that may wait for the writer at once. Each file has at most one write in flight and one
/// waiting (the protocols submit the next only after the previous is answered), so this is
/// never reached by the autopilot's two files; it bounds what a bug could queue.
pub const QUEUE_DEPTH: usize = 8;

/// The environment variable of the test-only hold hook (module docs).
pub const HOLD_ENV: &str = "AIRBALL_TEST_HOLD_SAVE";

/// Renders a file's bytes from a snapshot, on the writer thread.
pub type Render = Box<dyn FnOnce() -> Result<Vec<u8>, String> + Send>;

/// The answer to a job.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Done {
    /// The generation the job was submitted with.
    pub generation: u64,
    /// `Ok` once the file is durable; the error names the path and the OS error otherwise.
    pub result: Result<(), String>,
}

struct Job {
    path: PathBuf,
    mode: u32,
    generation: u64,
    render: Render,
    reply: Sender<Done>,
}

/// Why a job was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SubmitError {
    /// [`QUEUE_DEPTH`] jobs are waiting.
    #[error("save queue full")]
    Full,
    /// The writer thread is gone.
    #[error("save writer stopped")]
    Stopped,
}

/// A handle on the writer thread (cheap to clone; the thread ends when the last handle is
/// dropped, after the jobs already queued).
#[derive(Debug, Clone)]
pub struct SaveWriter {
    tx: SyncSender<Job>,
}

impl SaveWriter {
    /// Start the writer; the hold hook is taken from [`HOLD_ENV`] (test-only, module docs).
    pub fn spawn() -> std::io::Result<Self> {
        Self::spawn_with_hold(std::env::var_os(HOLD_ENV).map(PathBuf::from))
    }

    /// Start the writer with the hold hook in `hold` (a directory, module docs), or none.
    pub fn spawn_with_hold(hold: Option<PathBuf>) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::sync_channel::<Job>(QUEUE_DEPTH);
        std::thread::Builder::new()
            .name("airball-save".into())
            .spawn(move || run(&rx, hold.as_deref()))?;
        Ok(Self { tx })
    }

    /// Queue a write of `render()`'s bytes to `path` (created with permission bits `mode`);
    /// [`Done`] with `generation` goes to `reply`. Never blocks.
    pub fn submit(
        &self,
        path: &Path,
        mode: u32,
        generation: u64,
        render: Render,
        reply: Sender<Done>,
    ) -> Result<(), SubmitError> {
        let job = Job {
            path: path.to_owned(),
            mode,
            generation,
            render,
            reply,
        };
        self.tx.try_send(job).map_err(|e| match e {
            mpsc::TrySendError::Full(_) => SubmitError::Full,
            mpsc::TrySendError::Disconnected(_) => SubmitError::Stopped,
        })
    }
}

/// Jobs a newer one of the same file replaced: (generation, where to answer).
type Replaced = Vec<(u64, Sender<Done>)>;

fn run(rx: &Receiver<Job>, hold: Option<&Path>) {
    while let Ok(first) = rx.recv() {
        // Everything queued meanwhile, coalesced by path: the newest job of a file wins and
        // answers for the ones it replaced.
        let mut batch: Vec<(Job, Replaced)> = vec![(first, Vec::new())];
        while let Ok(job) = rx.try_recv() {
            match batch.iter_mut().find(|(j, _)| j.path == job.path) {
                Some((old, replaced)) => {
                    let old = std::mem::replace(old, job);
                    replaced.push((old.generation, old.reply));
                }
                None => batch.push((job, Vec::new())),
            }
        }
        for (job, replaced) in batch {
            let result = write(&job.path, job.mode, job.render, hold);
            for (generation, reply) in replaced {
                let _ = reply.send(Done {
                    generation,
                    result: result.clone(),
                });
            }
            let _ = job.reply.send(Done {
                generation: job.generation,
                result,
            });
        }
    }
}

fn write(path: &Path, mode: u32, render: Render, hold: Option<&Path>) -> Result<(), String> {
    let p = path.display();
    let bytes = render().map_err(|e| format!("{p}: {e}"))?;
    let tmp = write_temp(path, &bytes, mode)
        .map_err(|e| format!("{p}: writing {}: {e}", temp_path(path).display()))?;
    if let Some(dir) = hold {
        hold_here(dir, &tmp);
    }
    commit_temp(path, &tmp).map_err(|e| format!("{p}: rename or directory fsync: {e}"))
}

/// The test-only hold (module docs). Failures of the hook itself are reported and ignored.
fn hold_here(dir: &Path, tmp: &Path) {
    if fs::remove_file(dir.join("arm")).is_err() {
        return;
    }
    let held = || -> std::io::Result<()> {
        let mut f = fs::OpenOptions::new().write(true).open(dir.join("held"))?;
        writeln!(f, "{}", tmp.display())?;
        drop(f);
        let mut sink = Vec::new();
        fs::File::open(dir.join("release"))?.read_to_end(&mut sink)?;
        Ok(())
    };
    if let Err(e) = held() {
        eprintln!(
            "airball-autopilot: {HOLD_ENV} hook in {}: {e}",
            dir.display()
        );
    }
}

/// The client side of one file: generations, the one write in flight, and its answers. The
/// protocols own one each and call it from the loop; nothing here blocks except
/// [`Self::wait`].
#[derive(Debug)]
pub struct SaveSlot {
    path: PathBuf,
    mode: u32,
    writer: Result<SaveWriter, String>,
    reply_tx: Sender<Done>,
    reply_rx: Receiver<Done>,
    next_generation: u64,
    in_flight: Option<u64>,
    dirty: bool,
    /// Completed writes.
    pub writes: u64,
    /// Failed writes (I/O error, full queue, writer gone).
    pub failures: u64,
}

impl SaveSlot {
    /// Writes of `path` (mode bits `mode`) through `writer` (or the reason there is none).
    pub fn new(path: PathBuf, mode: u32, writer: Result<SaveWriter, String>) -> Self {
        let (reply_tx, reply_rx) = mpsc::channel();
        Self {
            path,
            mode,
            writer,
            reply_tx,
            reply_rx,
            next_generation: 1,
            in_flight: None,
            dirty: false,
            writes: 0,
            failures: 0,
        }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The writer thread (to share it), if it runs.
    pub fn writer(&self) -> Option<SaveWriter> {
        self.writer.as_ref().ok().cloned()
    }

    /// A change was made: it goes out with the next write; returns that write's generation
    /// (an acknowledgement waits for a [`Done`] of at least this generation).
    pub fn mark_dirty(&mut self) -> u64 {
        self.dirty = true;
        self.next_generation
    }

    /// A write is in flight or due: the file may differ from the live state.
    pub fn busy(&self) -> bool {
        self.dirty || self.in_flight.is_some()
    }

    /// A change waits and no write is in flight: [`Self::submit_if_due`] would submit.
    pub fn due(&self) -> bool {
        self.dirty && self.in_flight.is_none()
    }

    /// Forget the change not yet submitted (after a rollback).
    pub fn cancel(&mut self) {
        self.dirty = false;
    }

    /// When a change is due and no write is in flight: submit `render` (a snapshot taken now).
    /// Returns the generation submitted; a submission that fails is answered at once (a
    /// [`Done`] with the error, seen by the next [`Self::poll`]).
    pub fn submit_if_due(&mut self, render: impl FnOnce() -> Render) -> Option<u64> {
        if !self.due() {
            return None;
        }
        self.dirty = false;
        let generation = self.next_generation;
        self.next_generation += 1;
        self.in_flight = Some(generation);
        let sent = match &self.writer {
            Ok(w) => w
                .submit(
                    &self.path,
                    self.mode,
                    generation,
                    render(),
                    self.reply_tx.clone(),
                )
                .map_err(|e| e.to_string()),
            Err(e) => Err(e.clone()),
        };
        if let Err(e) = sent {
            let _ = self.reply_tx.send(Done {
                generation,
                result: Err(format!("{}: {e}", self.path.display())),
            });
        }
        Some(generation)
    }

    /// The answer to the write in flight, if it has arrived.
    pub fn poll(&mut self) -> Option<Done> {
        self.in_flight?;
        let done = self.reply_rx.try_recv().ok()?;
        Some(self.settle(done))
    }

    /// Wait up to `timeout` for the answer to the write in flight (tests, shutdown).
    pub fn wait(&mut self, timeout: Duration) -> Option<Done> {
        self.in_flight?;
        match self.reply_rx.recv_timeout(timeout) {
            Ok(done) => Some(self.settle(done)),
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => None,
        }
    }

    fn settle(&mut self, done: Done) -> Done {
        if self.in_flight.is_some_and(|g| g <= done.generation) {
            self.in_flight = None;
        }
        match done.result {
            Ok(()) => self.writes += 1,
            Err(_) => self.failures += 1,
        }
        done
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn jobs_waiting_for_the_writer_coalesce_by_path_and_the_queue_is_bounded() {
        let dir = std::env::temp_dir().join(format!("airball-writer-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let hold = dir.join("hold");
        fs::create_dir_all(&hold).unwrap();
        for fifo in ["held", "release"] {
            let st = std::process::Command::new("mkfifo")
                .arg(hold.join(fifo))
                .status()
                .unwrap();
            assert!(st.success());
        }
        let w = SaveWriter::spawn_with_hold(Some(hold.clone())).unwrap();
        let path = dir.join("f.toml");
        let renders = Arc::new(AtomicUsize::new(0));
        let job = |n: u64| -> Render {
            let renders = renders.clone();
            Box::new(move || {
                renders.fetch_add(1, Ordering::SeqCst);
                Ok(format!("n = {n}\n").into_bytes())
            })
        };
        let (tx, rx) = mpsc::channel();
        fs::write(hold.join("arm"), b"").unwrap();
        w.submit(&path, 0o666, 1, job(1), tx.clone()).unwrap();
        // The writer holds job 1 inside its window.
        let mut line = String::new();
        fs::File::open(hold.join("held"))
            .unwrap()
            .read_to_string(&mut line)
            .unwrap();
        assert!(line.trim_end().ends_with(".f.toml.tmp"), "{line}");
        for n in 2..=(QUEUE_DEPTH as u64 + 1) {
            w.submit(&path, 0o666, n, job(n), tx.clone()).unwrap();
        }
        let over = QUEUE_DEPTH as u64 + 2;
        assert_eq!(
            w.submit(&path, 0o666, over, job(over), tx.clone()),
            Err(SubmitError::Full),
            "a full queue refuses at once"
        );
        drop(
            fs::OpenOptions::new()
                .write(true)
                .open(hold.join("release"))
                .unwrap(),
        );
        let mut answered: Vec<u64> = (0..=QUEUE_DEPTH)
            .map(|_| {
                let d = rx.recv().unwrap();
                assert_eq!(d.result, Ok(()));
                d.generation
            })
            .collect();
        answered.sort_unstable();
        assert_eq!(answered, (1..=QUEUE_DEPTH as u64 + 1).collect::<Vec<_>>());
        // The held write plus one for everything queued behind it; the newest state won.
        assert_eq!(renders.load(Ordering::SeqCst), 2);
        assert_eq!(
            fs::read_to_string(&path).unwrap(),
            format!("n = {}\n", QUEUE_DEPTH + 1)
        );
        let _ = fs::remove_dir_all(&dir);
    }
}
