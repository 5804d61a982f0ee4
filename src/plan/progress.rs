//! Progress lines for runs whose stderr is not a terminal (issue #13.6): a script or a log
//! sees one line every few seconds instead of a silence that looks like a hang.

use std::io::Write;
use std::time::{Duration, Instant};

use super::GenerationRecord;

/// Prints a line at most every `every` (and never for the first one before `every` has passed).
pub struct Progress<W: Write> {
    out: W,
    every: Duration,
    started: Instant,
    last: Instant,
    generations: usize,
    label: String,
}

/// The default period between lines.
pub const EVERY: Duration = Duration::from_secs(3);

/// The environment variable that sets the period in seconds (a tool that wants more lines,
/// or a test that wants one per generation with `0`).
pub const EVERY_ENV: &str = "TERRAPLAN_PROGRESS_EVERY";

/// The period between lines: [`EVERY_ENV`] when it holds a number of seconds >= 0, else
/// [`EVERY`].
pub fn every() -> Duration {
    std::env::var(EVERY_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0 && *s <= 86_400.0)
        .map_or(EVERY, Duration::from_secs_f64)
}

impl<W: Write> Progress<W> {
    /// Lines to `out` about a run of `generations` generations, headed `label`.
    pub fn new(out: W, every: Duration, generations: usize, label: impl Into<String>) -> Self {
        let now = Instant::now();
        Progress {
            out,
            every,
            started: now,
            last: now,
            generations,
            label: label.into(),
        }
    }

    /// See one generation's record; prints when the period has passed since the last line.
    pub fn observe(&mut self, r: &GenerationRecord) {
        let now = Instant::now();
        if now.duration_since(self.last) < self.every {
            return;
        }
        self.last = now;
        let line = format_line(
            &self.label,
            r,
            self.generations,
            now.duration_since(self.started),
        );
        // Progress is best effort: a closed stderr must not stop the plan.
        let _ = writeln!(self.out, "{line}");
        let _ = self.out.flush();
    }
}

/// One progress line: generation, evaluations, best f and fitness, the best path's length
/// (km when the local unit is the metre, as for a DEM) and collided points, elapsed time.
pub fn format_line(
    label: &str,
    r: &GenerationRecord,
    generations: usize,
    elapsed: Duration,
) -> String {
    let f = if r.best_fitness > 0.0 {
        1.0 / r.best_fitness
    } else {
        f64::INFINITY
    };
    format!(
        "{label}: generation {}/{generations}, {} evaluations, best f {f:.1} (fitness {:.4e}), length {:.2} km, {} collided points, {:.0} s",
        r.generation,
        r.evaluations,
        r.best_fitness,
        r.best_length / 1000.0,
        r.best_collided,
        elapsed.as_secs_f64()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prints_only_after_the_period() {
        let rec = GenerationRecord {
            generation: 7,
            evaluations: 140,
            best_fitness: 1e-4,
            best_length: 214_050.0,
            best_collided: 2,
        };
        let mut buf = Vec::new();
        {
            let mut p = Progress::new(&mut buf, Duration::from_secs(3600), 200, "planning ga5");
            p.observe(&rec);
        }
        assert!(buf.is_empty());
        {
            let mut p = Progress::new(&mut buf, Duration::ZERO, 200, "planning ga5");
            p.observe(&rec);
        }
        let s = String::from_utf8(buf).unwrap();
        assert!(
            s.starts_with(
                "planning ga5: generation 7/200, 140 evaluations, best f 10000.0 (fitness \
                 1.0000e-4), length 214.05 km, 2 collided points, "
            ),
            "{s}"
        );
    }
}
