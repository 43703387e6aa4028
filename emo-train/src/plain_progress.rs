//! Progress as plain lines, for a run whose stderr is not a terminal (`nohup`, a Slurm job, a
//! CI log): a progress bar draws nothing there, so without these a two-hour run says nothing
//! until it ends. One line when a phase starts, then at most one a minute, and one when it is
//! done. The clock is passed in, so that the lines are tested without waiting.

use std::time::{Duration, Instant};

/// How often a phase's line is repeated at most.
pub const EVERY: Duration = Duration::from_secs(60);

/// One phase's plain progress: where it is, and since when it has been timed.
#[derive(Debug)]
pub struct PlainProgress {
    name: String,
    total: u64,
    pos: u64,
    started: Instant,
    /// The position and time the rate is measured from: the phase's start, or where a resumed
    /// run took over (its earlier work took no time in this process, so it must not count).
    base: (u64, Instant),
    last_line: Instant,
}

impl PlainProgress {
    /// A phase of `total` units starts at `now`; returns its first line.
    pub fn start(name: &str, total: u64, now: Instant) -> (PlainProgress, String) {
        let p = PlainProgress {
            name: name.to_string(),
            total,
            pos: 0,
            started: now,
            base: (0, now),
            last_line: now,
        };
        let line = format!("{}: started, {} to do", p.name, grouped(total));
        (p, line)
    }

    /// A resumed run's `done` units, finished before this process started: they move the
    /// position and the rate's base. No line: each stage already says where it resumed
    /// ([`crate::model::train::Observer::message`]).
    pub fn resumed_at(&mut self, done: u64, now: Instant) {
        self.pos = (self.pos + done).min(self.total);
        self.base = (self.pos, now);
    }

    /// `n` more units are done at `now`; returns a line when a minute has passed since the last.
    pub fn advance(&mut self, n: u64, now: Instant) -> Option<String> {
        self.pos = (self.pos + n).min(self.total);
        if now.saturating_duration_since(self.last_line) < EVERY || self.pos >= self.total {
            return None;
        }
        self.last_line = now;
        let pct = 100 * self.pos / self.total.max(1);
        let mut line = format!(
            "{}: {} of {} ({pct}%), {} elapsed",
            self.name,
            grouped(self.pos),
            grouped(self.total),
            clock(now.saturating_duration_since(self.started))
        );
        if let Some(left) = self.left(now) {
            line.push_str(&format!(", about {} left", clock(left)));
        }
        Some(line)
    }

    /// The phase's last line, if it got to its end (a phase cut short by an error says
    /// nothing here: the error does).
    pub fn finish(&self, now: Instant) -> Option<String> {
        (self.pos >= self.total).then(|| {
            format!(
                "{}: done, {} in {}",
                self.name,
                grouped(self.total),
                clock(now.saturating_duration_since(self.started))
            )
        })
    }

    /// The time left at the rate measured since the base, if any work was timed.
    fn left(&self, now: Instant) -> Option<Duration> {
        let (pos0, t0) = self.base;
        let done = self.pos.checked_sub(pos0).filter(|&d| d > 0)?;
        let secs = now.saturating_duration_since(t0).as_secs_f64();
        let rest = (self.total - self.pos) as f64;
        Some(Duration::from_secs_f64(secs / done as f64 * rest))
    }
}

/// `d` as h:mm:ss.
fn clock(d: Duration) -> String {
    let s = d.as_secs();
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// `n` with thousands separated by commas (200,000 updates reads at a glance).
fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phase_says_when_it_starts_then_at_most_once_a_minute_then_when_it_is_done() {
        let t0 = Instant::now();
        let (mut p, first) = PlainProgress::start("policy (SAC updates)", 200_000, t0);
        assert_eq!(first, "policy (SAC updates): started, 200,000 to do");
        // Within the minute: nothing.
        assert_eq!(p.advance(1_000, t0 + Duration::from_secs(30)), None);
        // A minute on, 50,000 done in 60 s: 150,000 left at the same rate is 180 s.
        let line = p.advance(49_000, t0 + Duration::from_secs(60)).unwrap();
        assert_eq!(
            line,
            "policy (SAC updates): 50,000 of 200,000 (25%), 0:01:00 elapsed, about 0:03:00 left"
        );
        // The minute counts from the last line, not the start.
        assert_eq!(p.advance(1, t0 + Duration::from_secs(90)), None);
        assert!(p.advance(1, t0 + Duration::from_secs(121)).is_some());
        assert_eq!(p.finish(t0 + Duration::from_secs(200)), None, "not at its end yet");
        // The last unit: no progress line, the phase's end instead.
        assert_eq!(p.advance(150_000, t0 + Duration::from_secs(3_700)), None);
        assert_eq!(
            p.finish(t0 + Duration::from_secs(3_725)).unwrap(),
            "policy (SAC updates): done, 200,000 in 1:02:05"
        );
    }

    #[test]
    fn a_resumed_phase_times_only_what_this_process_did() {
        let t0 = Instant::now();
        let (mut p, _) = PlainProgress::start("warm-up (epochs)", 200, t0);
        p.resumed_at(150, t0);
        // 10 epochs in 60 s here: 40 left is 240 s, not the 150 resumed epochs' pace.
        let line = p.advance(10, t0 + Duration::from_secs(60)).unwrap();
        assert!(line.ends_with("(80%), 0:01:00 elapsed, about 0:04:00 left"), "{line}");
    }

    #[test]
    fn a_line_before_any_timed_work_gives_no_time_left_and_counts_never_pass_the_total() {
        let t0 = Instant::now();
        let (mut p, _) = PlainProgress::start("generating rows", 10, t0);
        p.resumed_at(4, t0 + Duration::from_secs(120));
        let line = p.advance(0, t0 + Duration::from_secs(121)).unwrap();
        assert_eq!(line, "generating rows: 4 of 10 (40%), 0:02:01 elapsed");
        p.advance(100, t0 + Duration::from_secs(122));
        assert!(p.finish(t0 + Duration::from_secs(122)).unwrap().contains("done, 10 in"));
        assert_eq!(grouped(0), "0");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(1_000), "1,000");
        assert_eq!(grouped(1_234_567), "1,234,567");
    }
}
