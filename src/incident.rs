//! Incident ids: what a client is shown instead of an internal error's text (a panic
//! message, a database error), and what the log records beside the full text, so an
//! operator finds the one from the other.

/// A new id: 16 hex digits from a random UUID, short enough to read out over the phone.
pub fn new_id() -> String {
    let mut id = uuid::Uuid::new_v4().simple().to_string();
    id.truncate(16);
    id
}

#[cfg(test)]
mod tests {
    #[test]
    fn ids_are_short_hex_and_differ() {
        let a = super::new_id();
        assert_eq!(a.len(), 16);
        assert!(a.bytes().all(|b| b.is_ascii_hexdigit()));
        assert_ne!(a, super::new_id());
    }
}
