//! How long runs (fits, Monte Carlo) tell their caller what they do: one-line notes and
//! progress counts. The CLI draws progress bars; a Rust caller may pass [`Silent`].

/// Receives a run's notes and progress. Methods may be called from worker threads.
pub trait Monitor: Sync {
    /// One line for the user: what the run does, a note about its inputs, its result.
    fn note(&self, _line: &str) {}
    /// The run's work begins: `total` units (simulations, samples), `done` of them already
    /// done by an earlier, resumed run; `unit` names them ("sims", "samples").
    fn start(&self, _total: u64, _done: u64, _unit: &'static str) {}
    /// `done` units are done now, with a short status (best cost, failures).
    fn progress(&self, _done: u64, _status: &str) {}
    /// One more unit is done (called from any thread).
    fn tick(&self) {}
    /// The work is over (the notes of the result may follow).
    fn finish(&self) {}
}

/// A monitor that shows nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Monitor for Silent {}

/// A monitor that prints the notes to standard output and nothing else.
#[derive(Debug, Clone, Copy, Default)]
pub struct Notes;

impl Monitor for Notes {
    fn note(&self, line: &str) {
        println!("{line}");
    }
}
