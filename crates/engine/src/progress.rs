//! Progress on stderr for `rgs run`, `rgs replay`, `rgs eval` and `rgs bench` (indicatif): a bar with
//! the rate and ETA when the total is known, a count with the rate when not. `auto` shows it
//! only when stderr is a terminal; `always` draws it even into a file; `never` hides it.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// When to show progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Mode {
    /// When stderr is a terminal.
    #[default]
    Auto,
    /// Always, even when stderr is not a terminal.
    Always,
    /// Never.
    Never,
}

/// A progress display (hidden when its mode says so).
#[derive(Debug, Clone)]
pub struct Progress(ProgressBar);

impl Progress {
    /// A display counting `unit`s up to `total` (when known).
    pub fn new(mode: Mode, total: Option<u64>, unit: &str) -> Progress {
        let target = match mode {
            Mode::Never => ProgressDrawTarget::hidden(),
            // indicatif hides a stderr target that is not a terminal
            Mode::Auto => ProgressDrawTarget::stderr(),
            Mode::Always => ProgressDrawTarget::term_like(Box::new(console::Term::stderr())),
        };
        let bar = ProgressBar::with_draw_target(total, target);
        let template = if total.is_some() {
            format!("[{{bar:30}}] {{pos}}/{{len}} {unit}, {{per_sec}}, ETA {{eta}} {{msg}}")
        } else {
            format!("{{pos}} {unit}, {{per_sec}} {{msg}}")
        };
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style.progress_chars("#>."));
        }
        Progress(bar)
    }

    /// A display of work that is not counted: `what` and the time it has taken so far.
    pub fn working(mode: Mode, what: &str) -> Progress {
        let p = Progress::new(mode, None, "");
        if let Ok(style) = ProgressStyle::with_template(&format!("{what}... {{elapsed}}")) {
            p.0.set_style(style);
        }
        p.0.enable_steady_tick(std::time::Duration::from_millis(250));
        p
    }

    /// A display that shows nothing.
    pub fn hidden() -> Progress {
        Progress::new(Mode::Never, None, "")
    }

    /// Counts `n` more.
    pub fn inc(&self, n: u64) {
        self.0.inc(n);
    }

    /// Sets the count (a resumed run starts past 0).
    pub fn set_position(&self, pos: u64) {
        self.0.set_position(pos);
    }

    /// Ends the display, leaving its last state on the terminal.
    pub fn finish(&self) {
        self.0.finish();
    }
}
