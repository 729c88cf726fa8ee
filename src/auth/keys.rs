//! API keys: 256 random bits, shown once, stored only as SHA-256. A fast hash is enough
//! because the keys are random (nothing to guess from a dictionary), and it keeps
//! authentication to a microsecond per request; every configured hash is compared in
//! constant time, without stopping at the first match.

use super::config::{AuthConfig, KeyConfig, KeysFile, check_name};
use super::quota::{FrameBucket, Quota};
use super::{AuthConfigError, Principal, Role};
use base64::Engine;
use sha2::{Digest, Sha256};
use std::collections::HashSet;
use std::sync::Arc;
use subtle::ConstantTimeEq;

/// Every key starts with this, so a leaked one is easy to recognise in a scan.
pub const KEY_PREFIX: &str = "sgk_";

/// The SHA-256 of a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyHash([u8; 32]);

impl KeyHash {
    pub fn of(key: &str) -> Self {
        Self(Sha256::digest(key.as_bytes()).into())
    }

    /// `sha256:<64 lowercase or uppercase hex digits>`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let hex = s
            .strip_prefix("sha256:")
            .ok_or_else(|| "must start with sha256:".to_string())?;
        if hex.len() != 64 {
            return Err(format!("must have 64 hex digits, got {}", hex.len()));
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            let pair = hex
                .get(2 * i..2 * i + 2)
                .ok_or_else(|| "is not hex".to_string())?;
            *byte = u8::from_str_radix(pair, 16).map_err(|_| "is not hex".to_string())?;
        }
        Ok(Self(out))
    }

    pub fn to_config(self) -> String {
        let hex: String = self.0.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

/// A new random key.
pub fn new_key() -> Result<String, AuthConfigError> {
    let mut bytes = [0u8; 32];
    getrandom::getrandom(&mut bytes).map_err(|e| AuthConfigError::Random(e.to_string()))?;
    Ok(format!(
        "{KEY_PREFIX}{}",
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
    ))
}

struct Entry {
    name: Arc<str>,
    role: Role,
    hash: KeyHash,
    quota: Quota,
    frames: Option<Arc<FrameBucket>>,
}

/// The configured keys; empty means authentication is off.
pub struct KeyRing {
    entries: Vec<Entry>,
}

impl KeyRing {
    /// The inline keys and those of `auth.keys_file`; names and hashes must be unique.
    pub fn from_config(cfg: &AuthConfig) -> Result<Self, AuthConfigError> {
        let mut all: Vec<KeyConfig> = cfg.keys.clone();
        if let Some(path) = &cfg.keys_file {
            let text = std::fs::read_to_string(path).map_err(|e| AuthConfigError::KeysFile {
                path: path.clone(),
                reason: e.to_string(),
            })?;
            let file: KeysFile =
                toml_from_str(&text).map_err(|reason| AuthConfigError::KeysFile {
                    path: path.clone(),
                    reason,
                })?;
            all.extend(file.keys);
        }
        let mut names = HashSet::new();
        let mut hashes = HashSet::new();
        let mut entries = Vec::with_capacity(all.len());
        for k in all {
            check_name(&k.name).map_err(|e| AuthConfigError::Invalid(format!("key name {e}")))?;
            let hash = KeyHash::parse(&k.hash)
                .map_err(|e| AuthConfigError::Invalid(format!("key {:?}: hash {e}", k.name)))?;
            if !names.insert(k.name.clone()) {
                return Err(AuthConfigError::Invalid(format!(
                    "two keys are named {:?}",
                    k.name
                )));
            }
            if !hashes.insert(hash.0) {
                return Err(AuthConfigError::Invalid(format!(
                    "key {:?} has the same hash as another key",
                    k.name
                )));
            }
            let quota = k.quota.unwrap_or(cfg.quota);
            entries.push(Entry {
                name: Arc::from(k.name.as_str()),
                role: k.role,
                hash,
                frames: FrameBucket::new(&quota).map(Arc::new),
                quota,
            });
        }
        Ok(Self { entries })
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// The key's principal, or `None` for a key that is not configured.
    pub fn authenticate(&self, key: &str) -> Option<Principal> {
        let presented = KeyHash::of(key);
        let mut found: Option<&Entry> = None;
        for e in &self.entries {
            if bool::from(e.hash.0.ct_eq(&presented.0)) {
                found = Some(e);
            }
        }
        found.map(|e| Principal {
            name: e.name.clone(),
            role: e.role,
            keyed: true,
            quota: e.quota,
            frames: e.frames.clone(),
        })
    }
}

fn toml_from_str(text: &str) -> Result<KeysFile, String> {
    use figment::Figment;
    use figment::providers::{Format, Toml};
    Figment::from(Toml::string(text))
        .extract::<KeysFile>()
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(keys: &[(&str, Role, &str)]) -> KeyRing {
        let cfg = AuthConfig {
            keys: keys
                .iter()
                .map(|(name, role, key)| KeyConfig {
                    name: name.to_string(),
                    role: *role,
                    hash: KeyHash::of(key).to_config(),
                    quota: None,
                })
                .collect(),
            ..AuthConfig::default()
        };
        KeyRing::from_config(&cfg).unwrap()
    }

    #[test]
    fn a_configured_key_authenticates_and_others_do_not() {
        let r = ring(&[("r2", Role::Robot, "sgk_a"), ("ops", Role::Admin, "sgk_b")]);
        let p = r.authenticate("sgk_a").unwrap();
        assert_eq!(
            (p.name.as_ref(), p.role, p.keyed),
            ("r2", Role::Robot, true)
        );
        assert_eq!(r.authenticate("sgk_b").unwrap().role, Role::Admin);
        assert!(r.authenticate("sgk_c").is_none());
        assert!(r.authenticate("").is_none());
    }

    #[test]
    fn hashes_round_trip_and_bad_ones_are_refused() {
        let h = KeyHash::of("sgk_x");
        assert_eq!(KeyHash::parse(&h.to_config()).unwrap(), h);
        assert_eq!(
            KeyHash::parse(&h.to_config().to_uppercase().replace("SHA256", "sha256")).unwrap(),
            h
        );
        assert!(KeyHash::parse("md5:00").is_err());
        assert!(KeyHash::parse("sha256:zz").is_err());
        assert!(KeyHash::parse(&format!("sha256:{}", "g".repeat(64))).is_err());
    }

    #[test]
    fn new_keys_are_random_and_prefixed() {
        let a = new_key().unwrap();
        let b = new_key().unwrap();
        assert!(a.starts_with(KEY_PREFIX) && a.len() == KEY_PREFIX.len() + 43);
        assert_ne!(a, b);
    }

    #[test]
    fn duplicate_names_or_keys_are_refused() {
        let dup = |a: (&str, &str), b: (&str, &str)| {
            let cfg = AuthConfig {
                keys: [a, b]
                    .iter()
                    .map(|(n, k)| KeyConfig {
                        name: n.to_string(),
                        role: Role::Viewer,
                        hash: KeyHash::of(k).to_config(),
                        quota: None,
                    })
                    .collect(),
                ..AuthConfig::default()
            };
            KeyRing::from_config(&cfg).is_err()
        };
        assert!(dup(("a", "k1"), ("a", "k2")));
        assert!(dup(("a", "k1"), ("b", "k1")));
        assert!(!dup(("a", "k1"), ("b", "k2")));
    }

    #[test]
    fn keys_file_adds_keys() {
        let dir = std::env::temp_dir().join(format!("sgnav-keys-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("keys.toml");
        std::fs::write(
            &path,
            format!(
                "[[keys]]\nname = \"dash\"\nrole = \"viewer\"\nhash = \"{}\"\n",
                KeyHash::of("sgk_v").to_config()
            ),
        )
        .unwrap();
        let cfg = AuthConfig {
            keys_file: Some(path.display().to_string()),
            ..AuthConfig::default()
        };
        let r = KeyRing::from_config(&cfg).unwrap();
        assert_eq!(r.authenticate("sgk_v").unwrap().role, Role::Viewer);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
