//! Fault injection for tests, compiled only with `--features fault-injection` (the test
//! command enables it; a build without the feature does not have it, which
//! `scripts/check_release_build.sh` checks), and then active only with
//! `session.fault_injection = true`: a frame carrying one of these labels makes its step
//! (on a compute thread) panic or stall, the only way tests can prove a panicking session leaves the others
//! alone, fill a mailbox, or race a shutdown.

use sgnav_core::perception::Frame;
use std::time::Duration;

/// Label that makes an actor panic.
pub const FAULT_INJECTION_PANIC_LABEL: &str = "__sgnav_fault_injection_panic__";
/// Label that makes an actor hold its frame for [`FAULT_INJECTION_STALL_MS`].
pub const FAULT_INJECTION_STALL_LABEL: &str = "__sgnav_fault_injection_stall__";
pub const FAULT_INJECTION_STALL_MS: u64 = 400;

/// Stalls the calling (compute) thread when `frame` carries the stall label; true when it
/// carries the panic label.
pub(super) fn apply(frame: &Frame) -> bool {
    let has = |label: &str| frame.detections.iter().any(|d| d.label == label);
    if has(FAULT_INJECTION_STALL_LABEL) {
        std::thread::sleep(Duration::from_millis(FAULT_INJECTION_STALL_MS));
    }
    has(FAULT_INJECTION_PANIC_LABEL)
}

/// The injected panic.
pub(super) fn panic_now() -> ! {
    #[allow(clippy::panic)]
    std::panic::panic_any("fault injection: actor panic requested by the frame")
}
