//! The outcome of a property check, shared by the fuzz bodies of every crate.
//!
//! The bodies the fuzz targets (`fuzz/`) and the corpus-replay tests run live in library code,
//! where panicking is not allowed; they report a broken property as an error instead, and
//! the fuzz target or test turns that error into the panic libFuzzer or the test harness
//! reports.

/// `Err` names the property that did not hold, with the values that broke it.
pub type PropertyResult = Result<(), String>;

/// `Ok` when `holds`, else the message `what` builds (only built on failure).
#[inline]
pub fn ensure(holds: bool, what: impl FnOnce() -> String) -> PropertyResult {
    if holds { Ok(()) } else { Err(what()) }
}
