//! Progress display: an indicatif bar over the DAG's nodes (hidden with
//! `--quiet` or when stderr is not a terminal).

use avis_pipeline::executor::Event;
use avis_pipeline::stage::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The bar on screen, if any: log lines are written above it
/// ([`LogWriter`]) instead of through it.
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// A tracing writer for stderr that suspends the bar on screen while a
/// line is written, so that `-v` logs and the bar do not garble each other.
#[derive(Default)]
pub struct LogWriter(Vec<u8>);

impl std::io::Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if self.0.is_empty() {
            return;
        }
        let bar = ACTIVE.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let write = || {
            let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), &self.0);
        };
        match bar {
            Some(b) => b.suspend(write),
            None => write(),
        }
    }
}

/// The node running now: its name, start and progress counter.
type Running = Arc<Mutex<Option<(String, Instant, Arc<Progress>)>>>;

/// A bar that follows executor events; a node that reports its progress
/// (the reference's pixels) shows its share done and an ETA.
pub struct NodeProgress {
    bar: ProgressBar,
    running: Running,
    stop: Arc<std::sync::atomic::AtomicBool>,
}

impl NodeProgress {
    /// A new bar; hidden when `quiet`.
    pub fn new(quiet: bool) -> Self {
        let bar = ProgressBar::with_draw_target(
            None,
            if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() },
        );
        bar.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
                .expect("valid template"),
        );
        bar.enable_steady_tick(Duration::from_millis(120));
        let running: Running = Arc::default();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        if !bar.is_hidden() {
            let (bar, running, stop) = (bar.clone(), running.clone(), stop.clone());
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(250));
                    let now = running.lock().unwrap_or_else(|p| p.into_inner()).clone();
                    if let Some((name, start, p)) = now {
                        let (done, total) = p.get();
                        if total > 0 && done > 0 {
                            bar.set_message(format!("{name}: {}", eta(done, total, start.elapsed())));
                        }
                    }
                }
            });
        }
        if !bar.is_hidden() {
            *ACTIVE.lock().unwrap_or_else(|p| p.into_inner()) = Some(bar.clone());
        }
        NodeProgress { bar, running, stop }
    }

    /// Feeds one executor event.
    pub fn on_event(&self, event: Event<'_>) {
        match event {
            Event::Started { name, index, total, progress } => {
                self.bar.set_length(total as u64);
                self.bar.set_position(index as u64);
                self.bar.set_message(name.to_string());
                *self.running.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some((name.to_string(), Instant::now(), progress.clone()));
            }
            Event::Finished(_) => self.bar.inc(1),
        }
    }

    /// Prints a line above the bar (or plainly where the bar is hidden).
    pub fn println(&self, line: &str) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        *ACTIVE.lock().unwrap_or_else(|p| p.into_inner()) = None;
        self.bar.finish_and_clear();
    }
}

/// "42.0 % of 49152, ETA 1m05s": the share done and the time left at the pace so far.
pub fn eta(done: u64, total: u64, elapsed: Duration) -> String {
    let share = done as f64 / total as f64;
    let left = elapsed.as_secs_f64() * (total.saturating_sub(done)) as f64 / done.max(1) as f64;
    let (m, s) = ((left / 60.0).floor() as u64, (left % 60.0).round() as u64);
    format!("{:.1} % of {total}, ETA {m}m{s:02}s", 100.0 * share)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_eta_follows_the_pace_so_far() {
        // A quarter done in 20 s: 60 s to go.
        assert_eq!(super::eta(25, 100, std::time::Duration::from_secs(20)), "25.0 % of 100, ETA 1m00s");
        assert_eq!(super::eta(100, 100, std::time::Duration::from_secs(9)), "100.0 % of 100, ETA 0m00s");
    }
}
