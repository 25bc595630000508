//! Progress on a terminal: the flight phase, then mission sim time against its duration and the
//! achieved speed (sim time / wall time). Hidden when stdout is not a terminal (CI, pipes), and
//! every message is also a plain line there.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// The bar, or nothing when stdout is not a terminal.
pub struct Progress {
    bar: ProgressBar,
    visible: bool,
    /// Print status lines when the bar is hidden.
    plain: bool,
    mission_start: Option<Instant>,
}

impl Progress {
    /// A bar on stdout if it is a terminal, hidden otherwise.
    pub fn new() -> Self {
        let visible = std::io::stdout().is_terminal();
        Self::with_visibility(visible, true)
    }

    /// No bar, status lines printed.
    pub fn hidden() -> Self {
        Self::with_visibility(false, true)
    }

    /// No bar and no status lines (tests, `--quiet`).
    pub fn silent() -> Self {
        Self::with_visibility(false, false)
    }

    fn with_visibility(visible: bool, plain: bool) -> Self {
        let target = if visible {
            ProgressDrawTarget::stdout()
        } else {
            ProgressDrawTarget::hidden()
        };
        let bar = ProgressBar::with_draw_target(None, target);
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.enable_steady_tick(Duration::from_millis(120));
        Self {
            bar,
            visible,
            plain,
            mission_start: None,
        }
    }

    /// Whether the bar is drawn.
    pub fn visible(&self) -> bool {
        self.visible
    }

    /// A status line: on the spinner when visible, printed when not.
    pub fn phase(&self, text: &str) {
        if self.visible {
            self.bar.set_message(text.to_string());
        } else if self.plain {
            println!("{text}");
        }
    }

    /// A line printed above the bar (or plainly).
    pub fn println(&self, text: &str) {
        if self.visible {
            self.bar.println(text);
        } else if self.plain {
            println!("{text}");
        }
    }

    /// Switch to the mission bar: `duration_s` of sim time.
    pub fn start_mission(&mut self, name: &str, duration_s: f64) {
        self.mission_start = Some(Instant::now());
        self.bar.set_length((duration_s * 1000.0).max(1.0) as u64);
        self.bar.set_position(0);
        self.bar.set_style(
            ProgressStyle::with_template(&format!("{{spinner}} {name} [{{wide_bar}}] {{msg}}"))
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
    }

    /// Mission time reached [s].
    pub fn mission_time(&self, t_s: f64, duration_s: f64) {
        if !self.visible {
            return;
        }
        let speed = self.mission_start.map_or(0.0, |t0| {
            let wall = t0.elapsed().as_secs_f64();
            if wall > 0.0 { t_s / wall } else { 0.0 }
        });
        self.bar.set_position((t_s.max(0.0) * 1000.0) as u64);
        self.bar.set_message(format!(
            "{t_s:.1}/{duration_s:.1} s sim, {speed:.0}× real time"
        ));
    }

    /// Back to the spinner (landing, report).
    pub fn end_mission(&mut self) {
        self.mission_start = None;
        self.bar.set_style(
            ProgressStyle::with_template("{spinner} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
    }

    /// Remove the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Default for Progress {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
