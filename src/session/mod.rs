//! Session actors and the registry that routes to them.

mod actor;
pub mod bag;
mod error;
mod graph_log;
pub mod history;
mod reads;
mod registry;
pub mod spec;
pub mod tape;

#[cfg(feature = "fault-injection")]
pub use actor::fault::{
    FAULT_INJECTION_PANIC_LABEL, FAULT_INJECTION_STALL_LABEL, FAULT_INJECTION_STALL_MS,
};
pub use actor::unix_now_s;
pub use actor::{ReasoningStats, SessionEvent, SessionInfo, SessionState};
pub use error::SessionError;
pub use history::{HistoryConfig, HistoryStore, MemoryHistory};
pub use registry::{
    Admission, CreateError, Creator, FrameError, Registry, SessionHandle, SubmitError,
};
pub use spec::{CreateSessionRequest, SessionSpec, SpecError};
