//! The progress of a long experiment, kept apart from its numerics: an
//! experiment tells an observer what it is doing (a stage of so many units
//! begins, so many are done, a short note), and whoever called it decides
//! what to make of that. The `sph` binary draws a progress bar on a
//! terminal; tests and other callers pass [`Silent`] or record the events
//! with [`Recorder`]. Nothing here writes to a terminal.

use std::sync::Mutex;

/// Observer of an experiment's progress. The experiments call it from their
/// worker threads too (rayon), hence `Sync`; every method does nothing
/// unless overridden.
pub trait Progress: Sync {
    /// A stage begins: `total` units of `unit` ("runs", "steps", "s", …);
    /// `total == 0` when the count is not known in advance.
    fn stage(&self, _name: &str, _total: u64, _unit: &str) {}
    /// `n` more units of the current stage are done.
    fn advance(&self, _n: u64) {}
    /// A short status line for the current stage (the case running, a value).
    fn note(&self, _msg: &str) {}
}

/// The observer that ignores everything.
pub struct Silent;

impl Progress for Silent {}

/// One event seen by a [`Recorder`].
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Stage {
        name: String,
        total: u64,
        unit: String,
    },
    Advance(u64),
    Note(String),
}

/// An observer that keeps every event, in the order they arrived.
#[derive(Default)]
pub struct Recorder {
    events: Mutex<Vec<Event>>,
}

impl Recorder {
    pub fn new() -> Self {
        Self::default()
    }

    /// The events so far.
    pub fn events(&self) -> Vec<Event> {
        self.events
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The stages with their declared totals and the units advanced in
    /// each: `(name, total, done)`.
    pub fn stages(&self) -> Vec<(String, u64, u64)> {
        let mut out: Vec<(String, u64, u64)> = Vec::new();
        for e in self.events() {
            match e {
                Event::Stage { name, total, .. } => out.push((name, total, 0)),
                Event::Advance(n) => {
                    if let Some(last) = out.last_mut() {
                        last.2 += n;
                    }
                }
                Event::Note(_) => {}
            }
        }
        out
    }

    fn push(&self, e: Event) {
        self.events
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(e);
    }
}

impl Progress for Recorder {
    fn stage(&self, name: &str, total: u64, unit: &str) {
        self.push(Event::Stage {
            name: name.into(),
            total,
            unit: unit.into(),
        });
    }

    fn advance(&self, n: u64) {
        self.push(Event::Advance(n));
    }

    fn note(&self, msg: &str) {
        self.push(Event::Note(msg.into()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Advances count towards the stage declared last.
    #[test]
    fn recorder_sums_advances_per_stage() {
        let r = Recorder::new();
        r.advance(7); // before any stage: not counted anywhere
        r.stage("a", 3, "runs");
        r.advance(1);
        r.note("half");
        r.advance(2);
        r.stage("b", 0, "probes");
        r.advance(5);
        assert_eq!(r.stages(), vec![("a".into(), 3, 3), ("b".into(), 0, 5)]);
        assert!(r.events().contains(&Event::Note("half".into())));
    }
}
