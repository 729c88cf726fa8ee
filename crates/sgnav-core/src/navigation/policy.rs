//! Which decision policy and reasoner a session runs.

use serde::{Deserialize, Serialize};

/// How the next frontier is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// Nearest frontier (classical frontier-based exploration).
    Fbe,
    /// A seeded random frontier, kept until reached: the paper's "w/o SG & RP" baseline.
    RandomFrontier,
    /// Scene-graph reasoning without re-perception.
    SgnavNoRp,
    /// Full SG-Nav: scene-graph reasoning and re-perception.
    Sgnav,
}

/// Who answers commonsense questions for the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reasoner {
    Embedded,
    Llm,
}

/// Why an option value cannot be used.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum OptionError {
    #[error("unknown {what} {value:?}; expected one of: {expected}")]
    Unknown {
        what: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{what} {value} is not available on this server; available now: {available}")]
    NotAvailable {
        what: &'static str,
        value: String,
        available: &'static str,
    },
}

impl Policy {
    pub const ALL: &'static str = "sgnav, sgnav-no-rp, random-frontier, fbe";
    pub const AVAILABLE: &'static str = "sgnav, sgnav-no-rp, random-frontier, fbe";

    /// Parses a known policy name (whether or not this build can run it yet).
    pub fn parse(s: &str) -> Result<Self, OptionError> {
        match s.trim() {
            "fbe" => Ok(Self::Fbe),
            "random-frontier" => Ok(Self::RandomFrontier),
            "sgnav-no-rp" => Ok(Self::SgnavNoRp),
            "sgnav" => Ok(Self::Sgnav),
            other => Err(OptionError::Unknown {
                what: "policy",
                value: other.to_string(),
                expected: Self::ALL,
            }),
        }
    }

    /// Every policy runs in this build (the scene-graph ones with the embedded reasoner);
    /// kept so a build without one refuses it instead of measuring something else.
    pub fn ensure_available(self) -> Result<Self, OptionError> {
        Ok(self)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fbe => "fbe",
            Self::RandomFrontier => "random-frontier",
            Self::SgnavNoRp => "sgnav-no-rp",
            Self::Sgnav => "sgnav",
        }
    }
}

impl Reasoner {
    pub fn parse(s: &str) -> Result<Self, OptionError> {
        match s.trim() {
            "embedded" => Ok(Self::Embedded),
            "llm" => Ok(Self::Llm),
            other => Err(OptionError::Unknown {
                what: "reasoner",
                value: other.to_string(),
                expected: "embedded, llm",
            }),
        }
    }

    /// `llm` needs at least one configured endpoint (`llm.endpoints`).
    pub fn ensure_available(self, llm_configured: bool) -> Result<Self, OptionError> {
        match self {
            Self::Llm if !llm_configured => Err(OptionError::NotAvailable {
                what: "reasoner",
                value: "\"llm\" (no llm.endpoints configured)".to_string(),
                available: "embedded",
            }),
            _ => Ok(self),
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Embedded => "embedded",
            Self::Llm => "llm",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_availability() {
        assert_eq!(Policy::parse("fbe"), Ok(Policy::Fbe));
        assert_eq!(
            Policy::parse(" random-frontier "),
            Ok(Policy::RandomFrontier)
        );
        assert!(matches!(
            Policy::parse("astar"),
            Err(OptionError::Unknown { .. })
        ));
        assert!(Policy::Sgnav.ensure_available().is_ok());
        assert!(Policy::SgnavNoRp.ensure_available().is_ok());
        let msg = Reasoner::Llm
            .ensure_available(false)
            .err()
            .map(|e| e.to_string());
        assert!(msg.is_some_and(|m| m.contains("no llm.endpoints configured")));
        assert_eq!(Reasoner::Llm.ensure_available(true), Ok(Reasoner::Llm));
    }
}
