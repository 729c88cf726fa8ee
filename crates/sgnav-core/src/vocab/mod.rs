//! The category and relation vocabulary every layer shares: how labels are normalised, the
//! one table of synonyms and room types ([`Labels`]), and which relations exist. It is data and pure functions, so the graph's geometry, the
//! embedded reasoner and the LLM prompts cannot drift apart.

mod labels;
mod relation;

pub use labels::Labels;
pub use relation::{RELATIONS, canonical_relation, inverse_relation};

/// Lowercase, `_` and `-` as spaces, single spaces: "Dining_Table " and "dining  table" are
/// one category for every table lookup.
pub fn normalize_label(text: &str) -> String {
    let lowered = text.trim().to_lowercase().replace(['_', '-'], " ");
    lowered.split_whitespace().collect::<Vec<_>>().join(" ")
}
