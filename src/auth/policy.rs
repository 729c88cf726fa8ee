//! The authorization rule, in one place: what each role may do, and the owner check for
//! robots. The README's authorization matrix documents the same table and
//! `tests/authz.rs` checks every route against it.

use super::{Principal, Role};

/// What a request does, as far as authorization cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    CreateSession,
    /// Robots see only their own sessions in the list.
    ListSessions,
    /// Session, graph, map, events, decisions.
    ReadSession,
    /// Frames.
    WriteSession,
    DeleteSession,
    /// `GET /v1/llm`: endpoints, queues and per-session traffic.
    ReadLlm,
    ReadMetrics,
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Denied {
    /// No key, or one that is not configured (401 / UNAUTHENTICATED).
    #[error("{0}")]
    Unauthenticated(String),
    /// A valid key whose role or ownership does not allow this (403 / PERMISSION_DENIED).
    #[error("{0}")]
    Forbidden(String),
}

impl Principal {
    /// Whether this caller may do `access`; `owner` is the session's owner for the
    /// session-scoped accesses (ignored otherwise).
    pub fn check(&self, access: Access, owner: Option<&str>) -> Result<(), Denied> {
        let allowed = match (self.role, access) {
            (Role::Admin, _) => true,
            (Role::Viewer, Access::ListSessions | Access::ReadSession | Access::ReadMetrics) => {
                true
            }
            (Role::Viewer, _) => false,
            (Role::Robot, Access::CreateSession | Access::ListSessions) => true,
            (Role::Robot, Access::ReadSession | Access::WriteSession | Access::DeleteSession) => {
                return if owner == Some(self.name.as_ref()) {
                    Ok(())
                } else {
                    Err(Denied::Forbidden(format!(
                        "key {:?} (robot) may only use the sessions it created",
                        self.name
                    )))
                };
            }
            (Role::Robot, Access::ReadLlm | Access::ReadMetrics) => false,
        };
        if allowed {
            Ok(())
        } else {
            Err(Denied::Forbidden(format!(
                "key {:?} has role {}, which may not {}",
                self.name,
                self.role.as_str(),
                describe(access)
            )))
        }
    }

    /// Whether a listing shows this session to this caller.
    pub fn sees(&self, owner: Option<&str>) -> bool {
        self.role != Role::Robot || owner == Some(self.name.as_ref())
    }
}

fn describe(access: Access) -> &'static str {
    match access {
        Access::CreateSession => "create sessions",
        Access::ListSessions => "list sessions",
        Access::ReadSession => "read this session",
        Access::WriteSession => "send frames",
        Access::DeleteSession => "delete sessions",
        Access::ReadLlm => "read the LLM pool's details",
        Access::ReadMetrics => "read metrics",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn who(name: &str, role: Role) -> Principal {
        Principal::new(name, role, true)
    }

    #[test]
    fn robots_use_only_their_own_sessions() {
        let r = who("r2", Role::Robot);
        for a in [
            Access::ReadSession,
            Access::WriteSession,
            Access::DeleteSession,
        ] {
            assert!(r.check(a, Some("r2")).is_ok());
            assert!(matches!(r.check(a, Some("r3")), Err(Denied::Forbidden(_))));
            assert!(
                r.check(a, None).is_err(),
                "unowned sessions are not a robot's"
            );
        }
        assert!(r.check(Access::CreateSession, None).is_ok());
        assert!(r.check(Access::ReadLlm, None).is_err());
        assert!(r.check(Access::ReadMetrics, None).is_err());
        assert!(r.sees(Some("r2")) && !r.sees(Some("r3")) && !r.sees(None));
    }

    #[test]
    fn viewers_read_everything_and_write_nothing() {
        let v = who("dash", Role::Viewer);
        assert!(v.check(Access::ReadSession, Some("r2")).is_ok());
        assert!(v.check(Access::ListSessions, None).is_ok());
        assert!(v.check(Access::ReadMetrics, None).is_ok());
        for a in [
            Access::CreateSession,
            Access::WriteSession,
            Access::DeleteSession,
            Access::ReadLlm,
        ] {
            assert!(v.check(a, Some("dash")).is_err(), "{a:?}");
        }
        assert!(v.sees(Some("r2")));
    }

    #[test]
    fn admins_do_everything() {
        let a = who("ops", Role::Admin);
        for access in [
            Access::CreateSession,
            Access::ListSessions,
            Access::ReadSession,
            Access::WriteSession,
            Access::DeleteSession,
            Access::ReadLlm,
            Access::ReadMetrics,
        ] {
            assert!(a.check(access, Some("r2")).is_ok());
        }
        assert!(
            Principal::unauthenticated()
                .check(Access::DeleteSession, None)
                .is_ok()
        );
    }
}
