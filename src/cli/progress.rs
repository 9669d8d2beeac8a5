//! The build's progress on stderr: a bar on a terminal, a line per stage off it.

/// The build's progress sink: draws the running count on the terminal bar and keeps
/// the stage's counts for its line. Off a terminal (`lines`) a long count also prints
/// a line every [`PROGRESS_LINE_EVERY`], so a two-minute registration is not silent.
pub(super) struct StageBar {
    bar: indicatif::ProgressBar,
    /// The counts of the running stage (a stage may count several things: registration
    /// counts scans, then loop closures), each with its total when known.
    counted: std::sync::Mutex<Vec<(&'static str, Option<u64>, u64)>>,
    /// Print progress lines (stderr is not a terminal), naming this input.
    lines: Option<String>,
    /// When the last progress line was printed (or the count started).
    last_line: std::sync::Mutex<std::time::Instant>,
}

/// How often a running count prints a line off a terminal.
const PROGRESS_LINE_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

impl StageBar {
    pub(super) fn new(bar: indicatif::ProgressBar, lines: Option<String>) -> StageBar {
        StageBar {
            bar,
            counted: std::sync::Mutex::new(Vec::new()),
            lines,
            last_line: std::sync::Mutex::new(std::time::Instant::now()),
        }
    }

    /// The counts of the stage that just ended, as " (n what, m other)", cleared for
    /// the next stage; empty when it counted nothing.
    pub(super) fn take(&self) -> String {
        let counts = self
            .counted
            .lock()
            .map(|mut c| std::mem::take(&mut *c))
            .unwrap_or_default();
        if counts.is_empty() {
            return String::new();
        }
        let parts: Vec<String> = counts.iter().map(|(w, _, n)| format!("{n} {w}")).collect();
        format!(" ({})", parts.join(", "))
    }
}

impl crate::progress::Sink for StageBar {
    fn start(&self, what: &'static str, total: Option<u64>) {
        if let Ok(mut c) = self.counted.lock() {
            c.push((what, total, 0));
        }
        if let Ok(mut t) = self.last_line.lock() {
            *t = std::time::Instant::now();
        }
        self.bar.set_position(0);
        match total {
            Some(n) => {
                self.bar.set_length(n);
                self.bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} {msg} [{bar:30}] {human_pos}/{human_len} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                    .progress_chars("=> "),
                );
            }
            None => {
                self.bar.unset_length();
                self.bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} {msg} {human_pos} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
                );
            }
        }
        self.bar.set_message(what);
    }

    fn advance(&self, n: u64) {
        let Ok(mut c) = self.counted.lock() else {
            return;
        };
        let Some((what, total, k)) = c.last_mut() else {
            return;
        };
        *k += n;
        self.bar.inc(n);
        let Some(shown) = &self.lines else { return };
        if let Ok(mut t) = self.last_line.lock()
            && t.elapsed() >= PROGRESS_LINE_EVERY
        {
            *t = std::time::Instant::now();
            match total {
                Some(total) => eprintln!("linemap: {shown}: {k}/{total} {what}"),
                None => eprintln!("linemap: {shown}: {k} {what}"),
            }
        }
    }
}

/// A spinner on stderr, hidden when quiet or when stderr is not a terminal.
pub(super) fn progress(quiet: bool, msg: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}
