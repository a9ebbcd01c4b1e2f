//! Third-party decoders that panic on malformed input (the mutation
//! harness found the `gltf` crate doing so in its own validation and in
//! its readers) are run inside [`contain`]: a panic there becomes an error
//! naming the file, and the panic hook stays quiet for it, so that bad
//! input never shows as a crash.

use std::cell::Cell;
use std::sync::Once;

thread_local! {
    /// Whether this thread is inside [`contain`].
    static CONTAINED: Cell<bool> = const { Cell::new(false) };
}

static HOOK: Once = Once::new();

/// A panic caught by [`contain`]: its message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Panicked(pub String);

/// Runs `f`; a panic inside it is returned as `Err` with its message
/// (and not printed). Panics elsewhere are reported as before.
pub fn contain<T>(f: impl FnOnce() -> T) -> Result<T, Panicked> {
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !CONTAINED.with(Cell::get) {
                previous(info)
            }
        }));
    });
    let outer = CONTAINED.with(|c| c.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    CONTAINED.with(|c| c.set(outer));
    result.map_err(|p| {
        Panicked(
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the decoder failed".into()),
        )
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_contained_panic_is_an_error_and_values_pass_through() {
        assert_eq!(super::contain(|| 7), Ok(7));
        let e = super::contain(|| -> u32 { panic!("bad index {}", 4) }).unwrap_err();
        assert_eq!(e.to_string(), "bad index 4");
    }
}
