//! The relation vocabulary shared by the edge prompt, the embedded reasoner and the graph's
//! geometric verification.
//!
//! LLM answers are free text from an untrusted source, so every relation is normalised here
//! before anything compares, stores or prints it: "on the top of", "On top of." and "resting
//! on" must all mean the same edge, and a rambling answer must not end up as an edge label.

/// The relations the edge prompt offers, the embedded reasoner answers with, and the
/// graph's geometric checks verify.
pub const RELATIONS: [&str; 11] = [
    "on",
    "under",
    "above",
    "below",
    "inside",
    "contains",
    "next to",
    "near",
    "behind",
    "in front of",
    "opposite to",
];

/// Longest free-text relation kept when it is not in [`RELATIONS`]; longer text is an
/// explanation, not a relation.
const MAX_FREE_RELATION_CHARS: usize = 24;

/// Phrasings seen from LLMs for the fixed vocabulary. Checked after lowercasing, trimming
/// punctuation and collapsing whitespace.
const ALIASES: &[(&str, &str)] = &[
    ("on top of", "on"),
    ("on the top of", "on"),
    ("atop", "on"),
    ("resting on", "on"),
    ("sitting on", "on"),
    ("placed on", "on"),
    ("lying on", "on"),
    ("standing on", "on"),
    ("is on", "on"),
    ("underneath", "under"),
    ("beneath", "under"),
    ("supports", "under"),
    ("over", "above"),
    ("higher than", "above"),
    ("lower than", "below"),
    ("in", "inside"),
    ("within", "inside"),
    ("inside of", "inside"),
    ("in the", "inside"),
    ("containing", "contains"),
    ("holds", "contains"),
    ("beside", "next to"),
    ("next", "next to"),
    ("adjacent to", "next to"),
    ("alongside", "next to"),
    ("by", "next to"),
    ("side by side", "next to"),
    ("close to", "near"),
    ("nearby", "near"),
    ("around", "near"),
    ("near to", "near"),
    ("facing", "opposite to"),
    ("faces", "opposite to"),
    ("across from", "opposite to"),
    ("opposite", "opposite to"),
    ("opposite of", "opposite to"),
    ("in front", "in front of"),
    ("at the back of", "behind"),
];

/// Answers that mean "no relationship".
const NONE_WORDS: &[&str] = &[
    "",
    "none",
    "no relation",
    "no relationship",
    "unknown",
    "n/a",
    "null",
    "unrelated",
];

/// The canonical form of a relation answer; `None` when it says there is no relation or is
/// not a plausible relation phrase (too long, digits, symbols).
pub fn canonical_relation(text: &str) -> Option<String> {
    let cleaned = text
        .trim()
        .trim_matches(|c: char| c == '"' || c == '\'' || c == '.' || c == ',' || c == '!')
        .to_lowercase();
    let collapsed = cleaned.split_whitespace().collect::<Vec<_>>().join(" ");
    if NONE_WORDS.contains(&collapsed.as_str()) {
        return None;
    }
    if let Some(r) = RELATIONS.iter().find(|r| **r == collapsed) {
        return Some((*r).to_string());
    }
    if let Some((_, r)) = ALIASES.iter().find(|(alias, _)| *alias == collapsed) {
        return Some((*r).to_string());
    }
    let plausible = collapsed.chars().count() <= MAX_FREE_RELATION_CHARS
        && collapsed.chars().all(|c| c.is_alphabetic() || c == ' ');
    plausible.then_some(collapsed)
}

/// The relation read from the other object: "a on b" is "b under a". `None` for free-text
/// relations whose inverse we cannot know.
pub fn inverse_relation(relation: &str) -> Option<&'static str> {
    Some(match relation {
        "on" => "under",
        "under" => "on",
        "above" => "below",
        "below" => "above",
        "inside" => "contains",
        "contains" => "inside",
        "behind" => "in front of",
        "in front of" => "behind",
        "next to" => "next to",
        "near" => "near",
        "opposite to" => "opposite to",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phrasings_normalise() {
        assert_eq!(
            canonical_relation(" On the top of. ").as_deref(),
            Some("on")
        );
        assert_eq!(
            canonical_relation("\"next to\"").as_deref(),
            Some("next to")
        );
        assert_eq!(canonical_relation("Beside").as_deref(), Some("next to"));
        assert_eq!(
            canonical_relation("across   from").as_deref(),
            Some("opposite to")
        );
        assert_eq!(canonical_relation("none"), None);
        assert_eq!(canonical_relation("  "), None);
        assert_eq!(
            canonical_relation("used with").as_deref(),
            Some("used with")
        );
        assert_eq!(
            canonical_relation("the chair is usually placed next to the table because"),
            None
        );
        assert_eq!(canonical_relation("r2d2"), None);
    }

    #[test]
    fn inverses_are_involutions() {
        for r in RELATIONS {
            let inv = inverse_relation(r).unwrap();
            assert_eq!(inverse_relation(inv), Some(r));
        }
        assert_eq!(inverse_relation("used with"), None);
    }
}
