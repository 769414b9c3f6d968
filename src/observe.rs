//! What a long computation reports while it runs, to whoever watches (argmin's `Observe` is
//! the model): the library never prints; the CLI turns events into progress bars and log
//! lines, a test ignores them.
//!
//! One trait, [`Observer<E>`], generic over the computation's event type `E`: [`Event`] for
//! bed preparation, `SearchEvent` for the design search, `Progress` and `JointProgress` for
//! the calibrations, `PassEvent` for the tool pass, and so on. A computation that contains
//! another forwards the inner events as a variant of its own; one that works in parallel
//! serialises its events itself, so an observer is always an ordinary `FnMut`.

/// One report of bed preparation (and of anything as simple: progress, notes, warnings).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// How far the current stage has come: `done` of `total`, in the stage's own unit (the
    /// simulated seconds of a settling bed, say), with a short status line.
    Progress {
        /// Amount done.
        done: f64,
        /// Amount the stage runs to at most.
        total: f64,
        /// What the numbers are, and a statistic worth showing beside them.
        status: String,
    },
    /// Worth telling the user; the work goes on (a bed resumed from its checkpoint).
    Note(String),
    /// Something failed that the work recovered from (an unreadable checkpoint, prepared
    /// again).
    Warning(String),
}

/// Receives a computation's events `E`, one at a time. Any `FnMut(E)` closure is one.
pub trait Observer<E> {
    /// Takes one event.
    fn observe(&mut self, event: E);
}

impl<E, F: FnMut(E)> Observer<E> for F {
    fn observe(&mut self, event: E) {
        self(event)
    }
}
