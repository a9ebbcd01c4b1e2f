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
        write_above(bar.as_ref(), &mut std::io::stderr().lock(), &self.0);
    }
}

/// Writes `bytes` (whole log lines) to `out` with `bar` taken off the
/// screen meanwhile and drawn again below them.
fn write_above(bar: Option<&ProgressBar>, out: &mut dyn std::io::Write, bytes: &[u8]) {
    let mut write = || {
        let _ = out.write_all(bytes);
        let _ = out.flush();
    };
    match bar {
        Some(b) => b.suspend(write),
        None => write(),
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
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};
    use std::sync::{Arc, Mutex};

    /// A terminal's screen: lines of characters and a cursor, changed by
    /// indicatif's drawing (through [`TermLike`]) and by plain writes (a
    /// log line written to stderr) as a real terminal would change them.
    #[derive(Debug, Default)]
    struct Screen {
        lines: Vec<Vec<char>>,
        row: usize,
        col: usize,
    }

    impl Screen {
        fn put(&mut self, s: &str) {
            for c in s.chars() {
                if c == '\n' {
                    self.row += 1;
                    self.col = 0;
                    continue;
                }
                while self.lines.len() <= self.row {
                    self.lines.push(Vec::new());
                }
                let line = &mut self.lines[self.row];
                while line.len() <= self.col {
                    line.push(' ');
                }
                line[self.col] = c;
                self.col += 1;
            }
        }

        fn text(&self) -> Vec<String> {
            let mut out: Vec<String> =
                self.lines.iter().map(|l| l.iter().collect::<String>().trim_end().to_string()).collect();
            while out.last().is_some_and(String::is_empty) {
                out.pop();
            }
            out
        }
    }

    #[derive(Clone, Debug, Default)]
    struct Term(Arc<Mutex<Screen>>);

    impl TermLike for Term {
        fn width(&self) -> u16 {
            80
        }
        fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
            let mut s = self.0.lock().unwrap();
            s.row = s.row.saturating_sub(n);
            Ok(())
        }
        fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
            self.0.lock().unwrap().row += n;
            Ok(())
        }
        fn move_cursor_right(&self, n: usize) -> std::io::Result<()> {
            self.0.lock().unwrap().col += n;
            Ok(())
        }
        fn move_cursor_left(&self, n: usize) -> std::io::Result<()> {
            let mut s = self.0.lock().unwrap();
            s.col = s.col.saturating_sub(n);
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().put(&format!("{s}\n"));
            Ok(())
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().put(s);
            Ok(())
        }
        fn clear_line(&self) -> std::io::Result<()> {
            let mut s = self.0.lock().unwrap();
            let row = s.row;
            if let Some(l) = s.lines.get_mut(row) {
                l.clear();
            }
            s.col = 0;
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl std::io::Write for Term {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().put(&String::from_utf8_lossy(buf));
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A bar drawn on `term`, its one line showing `frames 3/10`.
    fn bar_on(term: &Term) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(10), ProgressDrawTarget::term_like(Box::new(term.clone())));
        bar.set_style(ProgressStyle::with_template("{msg} {pos}/{len}").unwrap());
        bar.set_message("frames");
        bar.set_position(3);
        bar.tick();
        bar
    }

    /// Log lines written while a bar is on screen land above it, whole,
    /// and the bar is drawn once, below them; written past the bar (as
    /// without [`super::write_above`]'s suspension) they would run into
    /// its line.
    #[test]
    fn log_lines_go_above_the_bar() {
        let term = Term::default();
        let bar = bar_on(&term);
        assert_eq!(term.0.lock().unwrap().text(), ["frames 3/10"]);
        let mut out = term.clone();
        super::write_above(Some(&bar), &mut out, b"WARN frame 0: 2 non-finite pixels\n");
        super::write_above(Some(&bar), &mut out, b"INFO node shading.f0 done\n");
        assert_eq!(
            term.0.lock().unwrap().text(),
            ["WARN frame 0: 2 non-finite pixels", "INFO node shading.f0 done", "frames 3/10"]
        );
        // The same write with no suspension garbles the bar's line.
        let term = Term::default();
        let _bar = bar_on(&term);
        let mut out = term.clone();
        super::write_above(None, &mut out, b"WARN frame 0\n");
        let garbled = term.0.lock().unwrap().text();
        assert!(
            garbled.len() == 1 && garbled[0].starts_with("frames 3/10") && garbled[0].ends_with("WARN frame 0"),
            "{garbled:?}"
        );
    }

    #[test]
    fn the_eta_follows_the_pace_so_far() {
        // A quarter done in 20 s: 60 s to go.
        assert_eq!(super::eta(25, 100, std::time::Duration::from_secs(20)), "25.0 % of 100, ETA 1m00s");
        assert_eq!(super::eta(100, 100, std::time::Duration::from_secs(9)), "100.0 % of 100, ETA 0m00s");
    }
}
