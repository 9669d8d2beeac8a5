//! Progress of the stages that take seconds, for a bar on a terminal.
//!
//! The library says what a long stage counts and how far it is: beams traversed by the
//! dynamic filter, scans integrated by the incremental method, Hough peaks examined by
//! the offline method, EM rounds. The CLI installs a [`Sink`] that draws it
//! (indicatif); without one every call costs one relaxed atomic load. Calls come at a
//! coarse grain (per epoch of scans, per 64 peaks, per round), from any thread; they
//! never change a result.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, RwLock};

/// Receives progress; implemented by the CLI's bar.
pub trait Sink: Send + Sync {
    /// A stage starts counting `what`, out of `total` when known.
    fn start(&self, what: &'static str, total: Option<u64>);
    /// `n` more of the current count are done.
    fn advance(&self, n: u64);
}

static ACTIVE: AtomicBool = AtomicBool::new(false);
static SINK: RwLock<Option<Arc<dyn Sink>>> = RwLock::new(None);
/// How many [`nested`] calls are running: while any is, the stages inside report
/// nothing (their counts would replace the outer one).
static NESTED: AtomicUsize = AtomicUsize::new(0);

/// Keeps a sink installed; dropping it removes the sink.
#[must_use = "the sink is removed when the guard is dropped"]
pub struct Guard(());

impl Drop for Guard {
    fn drop(&mut self) {
        ACTIVE.store(false, Ordering::Relaxed);
        if let Ok(mut s) = SINK.write() {
            *s = None;
        }
    }
}

/// Installs `sink` for the whole process until the returned guard is dropped (one sink
/// at a time; a second install replaces the first).
pub fn install(sink: Arc<dyn Sink>) -> Guard {
    if let Ok(mut s) = SINK.write() {
        *s = Some(sink);
    }
    ACTIVE.store(true, Ordering::Relaxed);
    Guard(())
}

fn with(f: impl FnOnce(&dyn Sink)) {
    if !ACTIVE.load(Ordering::Relaxed) {
        return;
    }
    if let Ok(s) = SINK.read()
        && let Some(sink) = s.as_ref()
    {
        f(sink.as_ref());
    }
}

/// A stage starts counting `what` (out of `total` when known).
pub(crate) fn start(what: &'static str, total: Option<u64>) {
    if NESTED.load(Ordering::Relaxed) == 0 {
        with(|s| s.start(what, total));
    }
}

/// `n` more are done.
pub(crate) fn advance(n: u64) {
    if NESTED.load(Ordering::Relaxed) == 0 {
        with(|s| s.advance(n));
    }
}

/// Runs `f`, whose stages report nothing: the caller counts the pieces `f` is made of
/// with [`advance_outer`] (the tiles of a map, each a whole pipeline of stages).
pub(crate) fn nested<R>(f: impl FnOnce() -> R) -> R {
    struct Done;
    impl Drop for Done {
        fn drop(&mut self) {
            NESTED.fetch_sub(1, Ordering::Relaxed);
        }
    }
    NESTED.fetch_add(1, Ordering::Relaxed);
    let _done = Done;
    f()
}

/// `n` more of the outer count are done, inside [`nested`] too.
pub(crate) fn advance_outer(n: u64) {
    with(|s| s.advance(n));
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::sync::Mutex;

    /// Records what it is told.
    #[derive(Default)]
    pub(crate) struct Recorder(pub Mutex<Vec<(&'static str, Option<u64>, u64)>>);

    impl Sink for Recorder {
        fn start(&self, what: &'static str, total: Option<u64>) {
            self.0.lock().unwrap().push((what, total, 0));
        }
        fn advance(&self, n: u64) {
            if let Some(last) = self.0.lock().unwrap().last_mut() {
                last.2 += n;
            }
        }
    }

    #[test]
    fn an_installed_sink_hears_and_a_dropped_one_does_not() {
        let rec = Arc::new(Recorder::default());
        {
            let _g = install(rec.clone());
            start("things", Some(3));
            advance(2);
            advance(1);
        }
        start("after", None);
        let got = rec.0.lock().unwrap().clone();
        // Other tests may report into the sink while it is installed (more, never less).
        assert!(
            got.iter()
                .any(|e| e.0 == "things" && e.1 == Some(3) && e.2 >= 3),
            "{got:?}"
        );
        assert!(!got.iter().any(|e| e.0 == "after"), "{got:?}");
    }
}
