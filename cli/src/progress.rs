//! Progress display: an indicatif bar over the DAG's nodes (hidden with
//! `--quiet` or when stderr is not a terminal).

use avis_pipeline::executor::Event;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::time::Duration;

/// A bar that follows executor events.
pub struct NodeProgress {
    bar: ProgressBar,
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
        NodeProgress { bar }
    }

    /// Feeds one executor event.
    pub fn on_event(&self, event: Event<'_>) {
        match event {
            Event::Started { name, index, total } => {
                self.bar.set_length(total as u64);
                self.bar.set_position(index as u64);
                self.bar.set_message(name.to_string());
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
        self.bar.finish_and_clear();
    }
}
