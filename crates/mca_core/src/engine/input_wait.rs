//! Bounded wait for a late input: the tick holds its start for a sample that is due.
//!
//! With the phase lock, a simulator sending at the tick rate delivers its sample a steady
//! lead before the tick. A sample delayed past the tick start (transport or scheduling
//! jitter on the sender's side) would otherwise wait a whole period for the next tick, the
//! dominant term of the input→command latency tail. So when the input stream runs at the
//! tick rate — the last [`WINDOW`] ticks took at least `WINDOW − 1` samples between them —
//! and nothing is queued at the deadline, the tick waits (parked, woken by the push) until a
//! sample arrives or `wait_ns` after the deadline passes, whichever is first, then runs as usual.
//!
//! Bounds: the tick starts at most `wait_ns` (< one period) after its deadline, so no tick is
//! skipped and the grid is unchanged (the next deadline is where it was). A stopped sender
//! costs two waits (the window then holds too few samples); a sender at half the tick rate
//! or slower never arms it. A tick already later than `deadline + wait_ns` (catch-up after
//! a stall) never waits.

/// Ticks over which the input rate is judged.
pub const WINDOW: usize = 16;

/// Default wait (ns): the config's `engine.input_wait_us` default (`mca_server/config.py`).
pub const DEFAULT_WAIT_NS: u64 = 300_000;

/// The wait's state, owned by the tick thread.
#[derive(Clone, Copy, Debug)]
pub struct InputWait {
    wait_ns: u64,
    /// Samples taken by each of the last [`WINDOW`] ticks (a ring; saturating at 255).
    taken: [u8; WINDOW],
    next: usize,
    /// Sum of `taken`.
    sum: u32,
}

/// How one tick's wait went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitOutcome {
    /// Not armed, or a sample was already queued at the deadline.
    NoWait,
    /// Waited; a sample arrived in time.
    Arrived,
    /// Waited the whole `wait_ns`; no sample.
    TimedOut,
}

impl InputWait {
    /// `wait_ns = 0` disables the wait.
    pub fn new(wait_ns: u64) -> InputWait {
        InputWait {
            wait_ns,
            taken: [0; WINDOW],
            next: 0,
            sum: 0,
        }
    }

    /// The latest start (ns) the tick of `deadline_ns` may wait until, if it should wait.
    pub fn until_ns(&self, deadline_ns: u64) -> Option<u64> {
        (self.wait_ns > 0 && self.sum + 1 >= WINDOW as u32)
            .then(|| deadline_ns.saturating_add(self.wait_ns))
    }

    /// Wait until `ready()` or `until_ns` (read with `now()`), calling `pause(until_ns)`
    /// between checks (the engine parks the thread there until a push wakes it, so the wait
    /// costs no CPU); returns the outcome and the last clock reading. `start_ns` is the
    /// clock at the deadline.
    pub fn wait(
        &self,
        deadline_ns: u64,
        start_ns: u64,
        ready: impl Fn() -> bool,
        now: impl Fn() -> u64,
        pause: impl Fn(u64),
    ) -> (WaitOutcome, u64) {
        let Some(until_ns) = self.until_ns(deadline_ns) else {
            return (WaitOutcome::NoWait, start_ns);
        };
        if ready() || start_ns >= until_ns {
            return (WaitOutcome::NoWait, start_ns);
        }
        let mut t_ns = start_ns;
        while t_ns < until_ns {
            if ready() {
                return (WaitOutcome::Arrived, now());
            }
            pause(until_ns);
            t_ns = now();
        }
        (WaitOutcome::TimedOut, t_ns)
    }

    /// After the tick: how many samples it took.
    pub fn observe(&mut self, samples: usize) {
        let n = samples.min(u8::MAX as usize) as u8;
        self.sum = self.sum - u32::from(self.taken[self.next]) + u32::from(n);
        self.taken[self.next] = n;
        self.next = (self.next + 1) % WINDOW;
    }

    /// Forget the history (the grid was re-anchored).
    pub fn reset(&mut self) {
        *self = InputWait::new(self.wait_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    fn armed(wait_ns: u64) -> InputWait {
        let mut w = InputWait::new(wait_ns);
        for _ in 0..WINDOW {
            w.observe(1);
        }
        w
    }

    #[test]
    fn arms_at_the_tick_rate_only() {
        let mut w = InputWait::new(300);
        for _ in 0..WINDOW - 2 {
            w.observe(1);
            assert_eq!(w.until_ns(1000), None);
        }
        w.observe(1);
        assert_eq!(w.until_ns(1000), Some(1300), "15 samples in 16 ticks");
        // a late sample taken with the next one keeps the count: still armed
        w.observe(0);
        w.observe(2);
        assert_eq!(w.until_ns(1000), Some(1300));
        // a stopped sender: armed for two more ticks at most
        w.observe(0);
        w.observe(0);
        assert_eq!(w.until_ns(1000), None);
        // half the tick rate never arms
        let mut half = InputWait::new(300);
        for i in 0..10 * WINDOW {
            half.observe(i % 2);
            assert_eq!(half.until_ns(1000), None);
        }
        assert_eq!(armed(0).until_ns(1000), None, "0 disables");
        let mut r = armed(300);
        r.reset();
        assert_eq!(r.until_ns(1000), None);
    }

    #[test]
    fn a_queued_sample_or_a_late_tick_does_not_wait() {
        let w = armed(300);
        assert_eq!(
            w.wait(1000, 1000, || true, || 1000, |_| {}),
            (WaitOutcome::NoWait, 1000)
        );
        assert_eq!(
            w.wait(1000, 1300, || false, || 1300, |_| {}),
            (WaitOutcome::NoWait, 1300)
        );
        let unarmed = InputWait::new(300);
        assert_eq!(
            unarmed.wait(1000, 1000, || false, || 1000, |_| {}),
            (WaitOutcome::NoWait, 1000)
        );
    }

    #[test]
    fn waits_until_the_sample_or_the_bound() {
        let w = armed(300);
        let clock = Cell::new(1000u64);
        let tick = || {
            clock.set(clock.get() + 10);
            clock.get()
        };
        // the sample shows up at t = 1100
        let (outcome, t) = w.wait(1000, 1000, || clock.get() >= 1100, tick, |_| {});
        assert_eq!(outcome, WaitOutcome::Arrived);
        assert!((1100..=1110).contains(&t), "{t}");
        // no sample: the wait ends at the bound, never later than one clock step past it
        clock.set(1000);
        let (outcome, t) = w.wait(1000, 1000, || false, tick, |_| {});
        assert_eq!(outcome, WaitOutcome::TimedOut);
        assert!((1300..1310).contains(&t), "{t}");
    }
}
