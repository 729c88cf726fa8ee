//! FNV-1a, 64 bit: a content hash that is the same on every run and every machine, unlike
//! std's randomly seeded hasher, so that reasoning caches keyed by it survive restarts, asset
//! ETags are stable across builds of the same text, and the simulator's seeded choices
//! repeat. The one FNV of the workspace.

const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;
/// Written between fields so that ("ab", "c") and ("a", "bc") hash differently; it never
/// occurs in UTF-8 text.
const SEPARATOR: u8 = 0xff;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(OFFSET_BASIS)
    }
}

impl Fnv1a {
    pub fn write(&mut self, bytes: &[u8]) {
        self.0 = fold(self.0, bytes);
    }

    /// One text field, terminated by the separator.
    pub fn field(&mut self, text: &str) {
        self.write(text.as_bytes());
        self.write(&[SEPARATOR]);
    }

    pub fn finish(self) -> u64 {
        self.0
    }
}

const fn fold(mut hash: u64, mut bytes: &[u8]) -> u64 {
    while let [first, rest @ ..] = bytes {
        hash ^= *first as u64;
        hash = hash.wrapping_mul(PRIME);
        bytes = rest;
    }
    hash
}

/// FNV-1a of `bytes`; `const` so that compile-time constants (asset ETags) can use it.
pub const fn fnv1a64(bytes: &[u8]) -> u64 {
    fold(OFFSET_BASIS, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_vectors() {
        // Reference values of the FNV-1a 64-bit specification.
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn fields_are_delimited() {
        let hash = |parts: &[&str]| {
            let mut h = Fnv1a::default();
            parts.iter().for_each(|p| h.field(p));
            h.finish()
        };
        assert_ne!(hash(&["ab", "c"]), hash(&["a", "bc"]));
    }
}
