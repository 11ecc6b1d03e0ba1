//! A progress reporter shared by the long commands: an indicatif bar on stderr when stderr is
//! a terminal, plain periodic lines on stderr when it is piped (logs, CI), or nothing.
//! Never writes to stdout, which `--json` reserves for results. Safe to update from rayon
//! workers.

use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    /// A bar if stderr is a terminal, otherwise lines every [`DEFAULT_LINE_INTERVAL`].
    Auto,
    Bar,
    /// A plain line at most every `interval` (and one at the end).
    Lines {
        interval: Duration,
    },
    Hidden,
}

/// Time between plain progress lines when stderr is not a terminal.
pub const DEFAULT_LINE_INTERVAL: Duration = Duration::from_secs(10);

enum Sink {
    Bar(indicatif::ProgressBar),
    Lines {
        interval: Duration,
        /// When the last line was written (None: never).
        last: Mutex<Option<Instant>>,
        out: Mutex<Box<dyn Write + Send>>,
    },
    Hidden,
}

/// Progress over `total` units of work (episodes, trials, cells).
pub struct Progress {
    label: String,
    unit: String,
    total: u64,
    done: AtomicU64,
    start: Instant,
    sink: Sink,
}

impl Progress {
    /// A reporter in `mode` writing to stderr.
    pub fn new(label: &str, unit: &str, total: u64, mode: ProgressMode) -> Progress {
        let mode = match mode {
            ProgressMode::Auto if std::io::stderr().is_terminal() => ProgressMode::Bar,
            ProgressMode::Auto => ProgressMode::Lines {
                interval: DEFAULT_LINE_INTERVAL,
            },
            m => m,
        };
        let sink = match mode {
            ProgressMode::Bar => {
                let bar = indicatif::ProgressBar::with_draw_target(
                    Some(total),
                    indicatif::ProgressDrawTarget::stderr(),
                );
                let template = format!(
                    "{label} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {unit} \
                     (eta {{eta}}) {{msg}}"
                );
                if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
                    bar.set_style(style);
                }
                Sink::Bar(bar)
            }
            ProgressMode::Lines { interval } => Sink::Lines {
                interval,
                last: Mutex::new(None),
                out: Mutex::new(Box::new(std::io::stderr())),
            },
            ProgressMode::Hidden | ProgressMode::Auto => Sink::Hidden,
        };
        Progress {
            label: label.to_string(),
            unit: unit.to_string(),
            total,
            done: AtomicU64::new(0),
            start: Instant::now(),
            sink,
        }
    }

    /// Plain lines into `out` (for tests and log files).
    pub fn lines_to(
        label: &str,
        unit: &str,
        total: u64,
        interval: Duration,
        out: Box<dyn Write + Send>,
    ) -> Progress {
        let mut p = Progress::new(label, unit, total, ProgressMode::Hidden);
        p.sink = Sink::Lines {
            interval,
            last: Mutex::new(None),
            out: Mutex::new(out),
        };
        p
    }

    /// Units done so far.
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// Wall time since the reporter was made.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// `count` per second of wall time so far (0 before any time has passed).
    pub fn rate_per_s(&self, count: u64) -> f64 {
        let s = self.elapsed().as_secs_f64();
        if s > 0.0 {
            count as f64 / s
        } else {
            0.0
        }
    }

    /// Marks `n` more units done; `message` (e.g. "3400 transitions/s, 12 falls") is only
    /// built when it will be shown.
    pub fn advance(&self, n: u64, message: impl FnOnce() -> String) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        match &self.sink {
            Sink::Bar(bar) => {
                bar.set_message(message());
                bar.inc(n);
            }
            Sink::Lines { interval, last, .. } => {
                let now = Instant::now();
                let due = {
                    let mut last = last.lock().unwrap_or_else(|e| e.into_inner());
                    let due = last.is_none_or(|t| now.duration_since(t) >= *interval);
                    if due {
                        *last = Some(now);
                    }
                    due
                };
                if due && done < self.total {
                    self.write_line(&self.line(done, &message()));
                }
            }
            Sink::Hidden => {}
        }
    }

    /// Ends the display with a final line (always shown, except when hidden).
    pub fn finish(&self, message: &str) {
        match &self.sink {
            Sink::Bar(bar) => bar.finish_with_message(message.to_string()),
            Sink::Lines { .. } => self.write_line(&self.line(self.done(), message)),
            Sink::Hidden => {}
        }
    }

    fn line(&self, done: u64, message: &str) -> String {
        let elapsed_s = self.elapsed().as_secs_f64();
        let percent = if self.total > 0 {
            100.0 * done as f64 / self.total as f64
        } else {
            100.0
        };
        let left = if done > 0 && done < self.total {
            let eta_s = elapsed_s * (self.total - done) as f64 / done as f64;
            format!(", ~{eta_s:.0} s left")
        } else {
            String::new()
        };
        let sep = if message.is_empty() { "" } else { "; " };
        format!(
            "{}: {done}/{} {} ({percent:.0}%), {elapsed_s:.1} s{left}{sep}{message}",
            self.label, self.total, self.unit
        )
    }

    fn write_line(&self, line: &str) {
        if let Sink::Lines { out, .. } = &self.sink {
            let mut out = out.lock().unwrap_or_else(|e| e.into_inner());
            // Progress is best effort: a closed stderr must not stop the work.
            let _ = writeln!(out, "{line}");
            let _ = out.flush();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Shared {
        fn text(&self) -> String {
            String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
        }
    }

    #[test]
    fn lines_mode_reports_counts_and_messages_from_many_threads() {
        let out = Shared::default();
        let p = Progress::lines_to(
            "collect",
            "episodes",
            8,
            Duration::ZERO,
            Box::new(out.clone()),
        );
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    p.advance(1, || "7 falls".into());
                    p.advance(1, || "7 falls".into());
                });
            }
        });
        p.finish("done: 8 episodes");
        assert_eq!(p.done(), 8);
        let text = out.text();
        let lines: Vec<&str> = text.lines().collect();
        // One line per unfinished advance (interval 0), then the final line.
        assert_eq!(lines.len(), 8, "{text}");
        assert!(lines.iter().all(|l| l.starts_with("collect: ")), "{text}");
        assert!(lines[..7].iter().all(|l| l.contains("7 falls")), "{text}");
        assert_eq!(
            lines[7].split(',').next().unwrap(),
            "collect: 8/8 episodes (100%)"
        );
        assert!(lines[7].ends_with("; done: 8 episodes"), "{text}");
    }

    #[test]
    fn lines_mode_waits_for_the_interval_and_hidden_mode_is_silent() {
        let out = Shared::default();
        let p = Progress::lines_to(
            "x",
            "items",
            100,
            Duration::from_secs(3600),
            Box::new(out.clone()),
        );
        for _ in 0..50 {
            p.advance(1, String::new);
        }
        // Only the first advance is due within an hour.
        assert_eq!(out.text().lines().count(), 1, "{}", out.text());
        assert!(
            out.text().starts_with("x: 1/100 items (1%)"),
            "{}",
            out.text()
        );

        let hidden = Progress::new("y", "items", 3, ProgressMode::Hidden);
        hidden.advance(3, || panic!("the message is not built when hidden"));
        hidden.finish("end");
        assert_eq!(hidden.done(), 3);
    }
}
