//! Event-stream tickets. A browser's `EventSource` cannot send an `Authorization` header,
//! so the dashboard first asks `POST /v1/sessions/{id}/events/ticket` (with its key in the
//! header) and opens `GET /v1/sessions/{id}/events?ticket=...`. A ticket is an HMAC-SHA256
//! over (session id, key name, role, expiry) under a random key of this process: it names
//! one session's stream, expires after `auth.ticket_ttl_s`, is checked when the stream is
//! opened, and is never the API key itself, so URLs in logs and history leak no key. A
//! ticket is valid only on the node that issued it (the proxy routes a session's requests
//! to one node); after a restart the dashboard asks for a new one.

use super::{AuthConfigError, Principal, Role};
use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use hmac::{Hmac, Mac};
use sha2::Sha256;

type HmacSha256 = Hmac<Sha256>;

pub struct Tickets {
    key: [u8; 32],
    ttl_s: f64,
}

impl Tickets {
    pub fn new(ttl_s: f64) -> Result<Self, AuthConfigError> {
        let mut key = [0u8; 32];
        getrandom::getrandom(&mut key).map_err(|e| AuthConfigError::Random(e.to_string()))?;
        Ok(Self { key, ttl_s })
    }

    pub fn ttl_s(&self) -> f64 {
        self.ttl_s
    }

    fn mac(&self, payload: &str) -> Option<HmacSha256> {
        let mut mac = HmacSha256::new_from_slice(&self.key).ok()?;
        mac.update(payload.as_bytes());
        Some(mac)
    }

    /// A ticket for `who` to open session `session_id`'s event stream until
    /// `now_s + ttl`; `None` only if the HMAC cannot be keyed (it always can: the key is
    /// 32 bytes).
    pub fn issue(&self, who: &Principal, session_id: &str, now_s: f64) -> Option<(String, f64)> {
        let expires_ms = ((now_s + self.ttl_s) * 1000.0).floor() as u64;
        let payload = format!(
            "{session_id}\n{}\n{}\n{expires_ms}",
            who.role.as_str(),
            who.name
        );
        let tag = self.mac(&payload)?.finalize().into_bytes();
        Some((
            format!(
                "{}.{}",
                URL_SAFE_NO_PAD.encode(payload.as_bytes()),
                URL_SAFE_NO_PAD.encode(tag)
            ),
            expires_ms as f64 / 1000.0,
        ))
    }

    /// The principal a valid, unexpired ticket for `session_id` was issued to.
    pub fn redeem(&self, ticket: &str, session_id: &str, now_s: f64) -> Option<Principal> {
        let (payload_b64, tag_b64) = ticket.split_once('.')?;
        let payload = URL_SAFE_NO_PAD.decode(payload_b64).ok()?;
        let tag = URL_SAFE_NO_PAD.decode(tag_b64).ok()?;
        self.mac(std::str::from_utf8(&payload).ok()?)?
            .verify_slice(&tag)
            .ok()?;
        let payload = String::from_utf8(payload).ok()?;
        let mut parts = payload.splitn(4, '\n');
        let (sid, role, name, expires_ms) =
            (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
        let expires_ms: u64 = expires_ms.parse().ok()?;
        if sid != session_id || now_s * 1000.0 > expires_ms as f64 {
            return None;
        }
        Some(Principal::new(name, Role::parse(role)?, true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn viewer() -> Principal {
        Principal::new("dash", Role::Viewer, true)
    }

    #[test]
    fn a_ticket_opens_its_session_until_it_expires() {
        let t = Tickets::new(60.0).unwrap();
        let (ticket, expires_s) = t.issue(&viewer(), "s1", 1000.0).unwrap();
        assert_eq!(expires_s, 1060.0);
        assert_eq!(t.redeem(&ticket, "s1", 1059.0), Some(viewer()));
        assert_eq!(t.redeem(&ticket, "s2", 1059.0), None, "other session");
        assert_eq!(t.redeem(&ticket, "s1", 1060.5), None, "expired");
    }

    #[test]
    fn forged_or_foreign_tickets_are_refused() {
        let t = Tickets::new(60.0).unwrap();
        let other = Tickets::new(60.0).unwrap();
        let (ticket, _) = t.issue(&viewer(), "s1", 0.0).unwrap();
        assert_eq!(
            other.redeem(&ticket, "s1", 1.0),
            None,
            "another process's key"
        );
        let (payload, tag) = ticket.split_once('.').unwrap();
        let forged_payload = URL_SAFE_NO_PAD.encode("s1\nadmin\ndash\n60000");
        assert_eq!(
            t.redeem(&format!("{forged_payload}.{tag}"), "s1", 1.0),
            None
        );
        assert_eq!(t.redeem(payload, "s1", 1.0), None);
        assert_eq!(t.redeem("", "s1", 1.0), None);
        assert_eq!(t.redeem("..", "s1", 1.0), None);
    }
}
