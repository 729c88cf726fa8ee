//! Prompt templates (SG-Nav appendix C: the edge prompt and the four chain-of-thought
//! steps, plus a room-type prompt of the same shape), the JSON schema each reply must
//! match, and the lenient parser that validates replies.
//!
//! Templates are versioned: [`TEMPLATE_VERSION`] is part of every exact-match cache key, so
//! changing a template's text can never serve answers given to the old one.

use super::query::{Query, Reply, SubgraphText};
use serde_json::{Value, json};

/// Bump when any template's text or schema changes.
pub const TEMPLATE_VERSION: &str = "sgnav-prompts-v1";

/// The relations the edge prompt offers (the paper's list, with the inverses the graph
/// needs to state both directions of a vertical relation). "none" is also accepted.
pub use sgnav_core::vocab::RELATIONS;

/// What one request sends: a system and a user message, and the schema of the reply.
#[derive(Debug, Clone, PartialEq)]
pub struct Prompt {
    /// Template id with version, e.g. `edge.v1`; used in metrics and cache keys.
    pub template: &'static str,
    pub system: String,
    pub user: String,
    pub schema: Value,
}

fn relation_choices() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = RELATIONS.to_vec();
    v.push("none");
    v
}

/// The paper's edge prompt for many pairs at once: one request for m·(m+n) pairs instead of
/// one per pair.
pub fn edge_prompt(pairs: &[(String, String)]) -> Prompt {
    let listed: Vec<Value> = pairs
        .iter()
        .map(|(a, b)| json!({"object1": a, "object2": b}))
        .collect();
    let choices = relation_choices();
    let system = format!(
        "You are an AI assistant with commonsense and a strong ability to infer the spatial \
         relationships of objects in an indoor scene. For each pair of objects, give the most \
         likely spatial relationship of object1 to object2. Relationships include {}. \
         Pairs are given in JSON and you answer in JSON, one relationship per pair, in order.\n\
         Example input: [{{\"object1\": \"chair\", \"object2\": \"table\"}}, \
         {{\"object1\": \"monitor\", \"object2\": \"desk\"}}]\n\
         Example response: {{\"relationships\": [\"next to\", \"on\"]}}\n\
         Example input: [{{\"object1\": \"sofa\", \"object2\": \"tv\"}}, \
         {{\"object1\": \"plant\", \"object2\": \"chair\"}}]\n\
         Example response: {{\"relationships\": [\"opposite to\", \"behind\"]}}",
        serde_json::to_string(&choices).unwrap_or_default()
    );
    let user = format!(
        "Now predict the relationships of these {} pairs of objects: {}",
        pairs.len(),
        Value::Array(listed)
    );
    let schema = json!({
        "type": "object",
        "properties": {
            "relationships": {
                "type": "array",
                "items": {"type": "string", "enum": choices},
                "minItems": pairs.len(),
                "maxItems": pairs.len()
            }
        },
        "required": ["relationships"]
    });
    Prompt {
        template: "edge.v1",
        system,
        user,
        schema,
    }
}

fn distance_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "distance": {"type": "number"},
            "reason": {"type": "string"}
        },
        "required": ["distance", "reason"]
    })
}

fn subgraph_json(sg: &SubgraphText) -> Value {
    json!({"nodes": sg.nodes, "edges": sg.edges})
}

/// The prompt of a single (non-edge) question.
pub fn prompt_for(q: &Query) -> Prompt {
    match q {
        Query::Relation { object1, object2 } => edge_prompt(&[(object1.clone(), object2.clone())]),
        Query::ObjectDistance { object, goal } => Prompt {
            template: "cot1-object-distance.v1",
            system: "You are an AI assistant with commonsense and a strong ability to infer \
                     the distance between two objects in an indoor scene. Predict the most \
                     likely distance between the two objects in a home, in meters, and give \
                     your reason, in JSON.\n\
                     Example input: {\"object1\": \"table\", \"object2\": \"chair\"}\n\
                     Example response: {\"distance\": 0.5, \"reason\": \"A chair usually \
                     stands next to a table.\"}"
                .to_string(),
            user: format!(
                "Now predict the distance and give your reason: {}",
                json!({"object1": object, "object2": goal})
            ),
            schema: distance_schema(),
        },
        Query::Question { object, goal } => Prompt {
            template: "cot2-question.v1",
            system: "You are an AI assistant with commonsense and a strong ability to infer \
                     the spatial relationships in an indoor scene, but you have insufficient \
                     information. Ask one question about the spatial relationship between the \
                     object and the goal that would help predict their distance, in JSON.\n\
                     Example input: {\"object\": \"sofa\", \"goal\": \"tv\"}\n\
                     Example response: {\"question\": \"Is there a table in front of the \
                     sofa?\"}"
                .to_string(),
            user: format!(
                "Now ask your question: {}",
                json!({"object": object, "goal": goal})
            ),
            schema: json!({
                "type": "object",
                "properties": {"question": {"type": "string"}},
                "required": ["question"]
            }),
        },
        Query::Answer { subgraph, question } => Prompt {
            template: "cot3-answer.v1",
            system: "You are an AI assistant with commonsense and a strong ability to answer \
                     questions about the objects in an indoor scene. Given a subgraph of the \
                     scene (its nodes and edges), answer the question in JSON.\n\
                     Example input: {\"subgraph\": {\"nodes\": [\"sofa\", \"table\"], \
                     \"edges\": [\"sofa next to table\"]}, \"question\": \"Is there a table \
                     next to the sofa?\"}\n\
                     Example response: {\"answer\": \"Yes\"}"
                .to_string(),
            user: format!(
                "Now answer the question: {}",
                json!({"subgraph": subgraph_json(subgraph), "question": question})
            ),
            schema: json!({
                "type": "object",
                "properties": {"answer": {"type": "string"}},
                "required": ["answer"]
            }),
        },
        Query::SubgraphDistance {
            subgraph,
            goal,
            object,
            object_distance,
            question,
            answer,
        } => Prompt {
            template: "cot4-subgraph-distance.v1",
            system: "You are an AI assistant with commonsense and a strong ability to infer \
                     the distance between a subgraph and a goal in an indoor scene. Based on \
                     the conversation so far, predict the most likely distance between the \
                     subgraph and the goal, in meters, and give your reason, in JSON.\n\
                     Example input: {\"subgraph\": {\"nodes\": [\"sofa\", \"table\"], \
                     \"edges\": [\"sofa next to table\"]}, \"goal\": \"tv\"}\n\
                     Example response: {\"distance\": 2, \"reason\": \"The tv and the sofa \
                     are on both sides of the table.\"}"
                .to_string(),
            user: format!(
                "Conversation so far: the most likely distance between a {object} and a \
                 {goal} is {object_distance} m. Question: {question} Answer from the \
                 subgraph: {answer}\nNow predict the distance and give your reason: {}",
                json!({"subgraph": subgraph_json(subgraph), "goal": goal})
            ),
            schema: distance_schema(),
        },
        Query::RoomType { objects, choices } => Prompt {
            template: "room-type.v1",
            system: format!(
                "You are an AI assistant with commonsense about indoor scenes. Given the \
                 objects seen in one room of a home, predict the room's type, one of {}, and \
                 your confidence between 0 and 1, in JSON.\n\
                 Example input: {{\"objects\": [\"bed\", \"nightstand\", \"lamp\"]}}\n\
                 Example response: {{\"room\": \"bedroom\", \"confidence\": 0.9}}",
                serde_json::to_string(choices).unwrap_or_default()
            ),
            user: format!("Now predict the room type: {}", json!({"objects": objects})),
            schema: json!({
                "type": "object",
                "properties": {
                    "room": {"type": "string", "enum": choices},
                    "confidence": {"type": "number"}
                },
                "required": ["room", "confidence"]
            }),
        },
    }
}

/// Why a reply was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplyError {
    #[error("no JSON value in the reply")]
    NoJson,
    #[error("reply does not match the schema: {0}")]
    Schema(String),
}

/// The first JSON value in `text`, tolerating what small models and chat servers add: code
/// fences, prose before or after, trailing commas.
pub fn extract_json(text: &str) -> Result<Value, ReplyError> {
    let trimmed = text.trim();
    if let Ok(v) = serde_json::from_str::<Value>(trimmed) {
        return Ok(v);
    }
    let mut search_from = 0;
    while let Some(rel) = trimmed[search_from..].find(['{', '[']) {
        let start = search_from + rel;
        if let Some(end) = balanced_end(&trimmed[start..]) {
            let candidate = &trimmed[start..start + end];
            if let Ok(v) = serde_json::from_str::<Value>(candidate) {
                return Ok(v);
            }
            if let Ok(v) = serde_json::from_str::<Value>(&strip_trailing_commas(candidate)) {
                return Ok(v);
            }
        }
        search_from = start + 1;
    }
    Err(ReplyError::NoJson)
}

/// Byte length of the bracketed value at the start of `s`, respecting strings.
fn balanced_end(s: &str) -> Option<usize> {
    let mut depth = 0usize;
    let mut in_string = false;
    let mut escaped = false;
    for (i, c) in s.char_indices() {
        if in_string {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_string = true,
            '{' | '[' => depth += 1,
            '}' | ']' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i + c.len_utf8());
                }
            }
            _ => {}
        }
    }
    None
}

fn strip_trailing_commas(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let chars: Vec<char> = s.chars().collect();
    let mut in_string = false;
    let mut escaped = false;
    for (i, &c) in chars.iter().enumerate() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            out.push(c);
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if c == ',' {
            let next = chars[i + 1..].iter().find(|c| !c.is_whitespace());
            if matches!(next, Some('}') | Some(']')) {
                continue;
            }
        }
        out.push(c);
    }
    out
}

/// Longest free text kept from a reply (reasons, questions, answers).
const MAX_TEXT_CHARS: usize = 400;

fn clean_text(s: &str) -> String {
    let t: String = s.trim().chars().take(MAX_TEXT_CHARS).collect();
    t.chars().filter(|c| !c.is_control()).collect()
}

/// A number, or a string starting with one ("1.5 m").
fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => {
            let t = s.trim();
            let end = t
                .char_indices()
                .find(|(_, c)| !(c.is_ascii_digit() || *c == '.' || *c == '-'))
                .map(|(i, _)| i)
                .unwrap_or(t.len());
            t[..end].parse().ok()
        }
        _ => None,
    }
}

fn field<'a>(v: &'a Value, names: &[&str]) -> Option<&'a Value> {
    let obj = v.as_object()?;
    names.iter().find_map(|n| obj.get(*n))
}

fn text_field(v: &Value, names: &[&str]) -> Result<String, ReplyError> {
    let s = field(v, names)
        .and_then(Value::as_str)
        .map(clean_text)
        .ok_or_else(|| ReplyError::Schema(format!("missing string field {:?}", names[0])))?;
    if s.is_empty() {
        return Err(ReplyError::Schema(format!("empty field {:?}", names[0])));
    }
    Ok(s)
}

/// Distances a home can hold; anything else is a broken reply, not a prediction.
const MAX_DISTANCE_M: f64 = 100.0;

fn distance_reply(v: &Value) -> Result<Reply, ReplyError> {
    let d = field(v, &["distance", "distance_m"])
        .and_then(number)
        .ok_or_else(|| ReplyError::Schema("missing number field \"distance\"".into()))?;
    if !d.is_finite() || !(0.0..=MAX_DISTANCE_M).contains(&d) {
        return Err(ReplyError::Schema(format!(
            "distance {d} outside [0, {MAX_DISTANCE_M}] m"
        )));
    }
    let reason = field(v, &["reason", "reasoning"])
        .and_then(Value::as_str)
        .map(clean_text)
        .unwrap_or_default();
    Ok(Reply::Distance {
        distance_m: d as f32,
        reason,
    })
}

/// Parses and validates the reply to a single question.
pub fn parse_reply(q: &Query, content: &str) -> Result<Reply, ReplyError> {
    let v = extract_json(content)?;
    match q {
        Query::Relation { .. } => {
            let mut rels = parse_relations(&v, 1)?;
            Ok(Reply::Relation(rels.pop().flatten()))
        }
        Query::ObjectDistance { .. } | Query::SubgraphDistance { .. } => distance_reply(&v),
        Query::Question { .. } => Ok(Reply::Question(text_field(&v, &["question"])?)),
        Query::Answer { .. } => Ok(Reply::Answer(text_field(&v, &["answer"])?)),
        Query::RoomType { choices, .. } => {
            let room = text_field(&v, &["room", "room_type", "type"])?.to_lowercase();
            let Some(room) = choices.iter().find(|c| c.to_lowercase() == room) else {
                return Err(ReplyError::Schema(format!("room {room:?} is not a choice")));
            };
            let confidence = field(&v, &["confidence"])
                .and_then(number)
                .filter(|c| c.is_finite())
                .unwrap_or(0.5)
                .clamp(0.0, 1.0) as f32;
            Ok(Reply::RoomType {
                room: room.clone(),
                confidence,
            })
        }
    }
}

fn relation_text(v: &Value) -> Option<Option<String>> {
    let s = match v {
        Value::String(s) => s.as_str(),
        Value::Null => return Some(None),
        Value::Object(_) => field(v, &["relationships", "relationship", "relation"])?.as_str()?,
        _ => return None,
    };
    // Lowercase before the length cap: lowercasing can lengthen text ('İ' becomes two
    // characters).
    let t = clean_text(&s.to_lowercase());
    Some((!t.is_empty() && t != "none").then_some(t))
}

/// Relations for `expected` pairs, in order. Accepts `{"relationships": [...]}` (the schema)
/// and the paper's `[{"relationships": "..."}, ...]`; a count that does not match is refused,
/// since answers cannot be matched to pairs then.
pub fn parse_relations(v: &Value, expected: usize) -> Result<Vec<Option<String>>, ReplyError> {
    let items = match v {
        Value::Array(items) => items,
        Value::Object(_) => match field(v, &["relationships", "relations"]) {
            Some(Value::Array(items)) => items,
            Some(single) if expected == 1 => std::slice::from_ref(single),
            _ => return Err(ReplyError::Schema("missing array \"relationships\"".into())),
        },
        _ => return Err(ReplyError::Schema("expected an object or an array".into())),
    };
    if items.len() != expected {
        return Err(ReplyError::Schema(format!(
            "{} relationships for {expected} pairs",
            items.len()
        )));
    }
    items
        .iter()
        .map(|i| {
            relation_text(i)
                .ok_or_else(|| ReplyError::Schema("relationship is not a string".to_string()))
        })
        .collect()
}

/// Parses the reply to an edge prompt for `expected` pairs.
pub fn parse_edge_reply(content: &str, expected: usize) -> Result<Vec<Option<String>>, ReplyError> {
    parse_relations(&extract_json(content)?, expected)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q_dist() -> Query {
        Query::ObjectDistance {
            object: "sofa".into(),
            goal: "tv".into(),
        }
    }

    #[test]
    fn repairs_fences_prose_and_trailing_commas() {
        let r = parse_reply(
            &q_dist(),
            "Sure! ```json\n{\"distance\": \"2.5 m\", \"reason\": \"across the room\",}\n``` hope it helps",
        )
        .unwrap();
        assert_eq!(
            r,
            Reply::Distance {
                distance_m: 2.5,
                reason: "across the room".into()
            }
        );
        assert_eq!(
            extract_json("noise {\"a\": \"}{\"} tail").unwrap(),
            json!({"a": "}{"})
        );
        assert_eq!(
            parse_reply(&q_dist(), "no json here"),
            Err(ReplyError::NoJson)
        );
    }

    #[test]
    fn validates_ranges_and_choices() {
        assert!(parse_reply(&q_dist(), "{\"distance\": -1}").is_err());
        assert!(parse_reply(&q_dist(), "{\"distance\": 1e9}").is_err());
        assert!(parse_reply(&q_dist(), "{\"reason\": \"x\"}").is_err());
        let room = Query::RoomType {
            objects: vec!["bed".into()],
            choices: vec!["bedroom".into(), "kitchen".into()],
        };
        assert_eq!(
            parse_reply(&room, "{\"room\": \"Bedroom\", \"confidence\": 3}").unwrap(),
            Reply::RoomType {
                room: "bedroom".into(),
                confidence: 1.0
            }
        );
        assert!(parse_reply(&room, "{\"room\": \"garage\"}").is_err());
    }

    #[test]
    fn edge_replies_in_both_shapes_and_counts_checked() {
        assert_eq!(
            parse_edge_reply("{\"relationships\": [\"next to\", \"none\"]}", 2).unwrap(),
            vec![Some("next to".to_string()), None]
        );
        assert_eq!(
            parse_edge_reply(
                "[{\"relationships\": \"On\"}, {\"relationships\": \"behind\"}]",
                2
            )
            .unwrap(),
            vec![Some("on".to_string()), Some("behind".to_string())]
        );
        assert!(parse_edge_reply("{\"relationships\": [\"on\"]}", 2).is_err());
        // Found while writing the llm_reply fuzz target's properties: lowercasing after the
        // 400-character cap let 'İ' (two characters lowercased) double a relation's length.
        let long = format!("{{\"relationships\": [\"{}\"]}}", "İ".repeat(300));
        let rel = parse_edge_reply(&long, 1).unwrap().pop().flatten().unwrap();
        assert_eq!(rel.chars().count(), MAX_TEXT_CHARS);
        let p = edge_prompt(&[("chair".into(), "table".into())]);
        assert!(p.user.contains("\"object1\":\"chair\""));
        assert_eq!(p.schema["properties"]["relationships"]["minItems"], 1);
    }
}
