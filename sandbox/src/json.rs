//! The JSON in a model's answer. Servers asked for JSON usually answer with JSON alone; some
//! ignore `response_format` and wrap it in a fenced block or in prose.

use serde_json::Value;

/// Why an answer holds no JSON.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum JsonError {
    /// Nothing but white space.
    #[error("the answer is empty")]
    Empty,
    /// Neither the whole answer, nor its first fenced block, nor its first `{…}` parses.
    #[error("the answer is not JSON ({reason})")]
    NotJson {
        /// Why the whole answer does not parse (serde_json's message).
        reason: String,
    },
}

/// The JSON value in `answer`: the whole (trimmed) text, else the body of its first fenced
/// block, else its first balanced `{…}` ([`first_object`]).
pub fn extract(answer: &str) -> Result<Value, JsonError> {
    let trimmed = answer.trim();
    if trimmed.is_empty() {
        return Err(JsonError::Empty);
    }
    let whole = serde_json::from_str::<Value>(trimmed);
    if let Ok(value) = whole {
        return Ok(value);
    }
    let candidates = [first_fence(trimmed).map(|f| f.body), first_object(trimmed)];
    for candidate in candidates.into_iter().flatten() {
        if let Ok(value) = serde_json::from_str::<Value>(candidate) {
            return Ok(value);
        }
    }
    let reason = whole.err().map(|e| e.to_string()).unwrap_or_default();
    Err(JsonError::NotJson { reason })
}

/// A fenced block: ```` ```info ```` … ```` ``` ````.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fence<'a> {
    /// The info string after the opening fence (`json`, `rhai`), trimmed; may be empty.
    pub info: &'a str,
    /// Between the fence lines, trimmed.
    pub body: &'a str,
}

/// The first fenced block of `text`, if it is closed.
pub fn first_fence(text: &str) -> Option<Fence<'_>> {
    let start = text.find("```")?;
    let after = &text[start + 3..];
    let line_end = after.find('\n')?;
    let body = &after[line_end + 1..];
    let end = body.find("```")?;
    Some(Fence {
        info: after[..line_end].trim(),
        body: body[..end].trim(),
    })
}

/// From the first `{` of `text` to the `}` that balances it, braces inside JSON strings
/// (escapes included) not counted; `None` if it never balances.
pub fn first_object(text: &str) -> Option<&str> {
    let start = text.find('{')?;
    let (mut depth, mut in_string, mut escaped) = (0usize, false, false);
    for (i, c) in text[start..].char_indices() {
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
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(&text[start..start + i + 1]);
                }
            }
            _ => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn json_is_found_whole_in_fences_and_in_prose() {
        assert_eq!(extract(" {\"a\": 1} "), Ok(json!({"a": 1})));
        assert_eq!(extract("[1, 2]"), Ok(json!([1, 2])));
        assert_eq!(
            extract("Here it is:\n```json\n{\"a\": [1, 2]}\n```\nDone."),
            Ok(json!({"a": [1, 2]}))
        );
        assert_eq!(
            extract("Sure:\n```json\n{\"a\": [1]}\n```"),
            Ok(json!({"a": [1]}))
        );
        assert_eq!(
            extract("Sure! {\"a\": \"}{\"} hope that helps"),
            Ok(json!({"a": "}{"}))
        );
        assert_eq!(extract("Here {\"a\": \"}\"} done"), Ok(json!({"a": "}"})));
        // A fence that is not JSON falls through to the first object.
        assert_eq!(
            extract("```\nnot json\n```\nthen {\"b\": 2}"),
            Ok(json!({"b": 2}))
        );
    }

    #[test]
    fn no_json_says_why() {
        assert_eq!(extract("  \n "), Err(JsonError::Empty));
        assert_eq!(JsonError::Empty.to_string(), "the answer is empty");
        let err = extract("I cannot do that.").unwrap_err();
        assert!(matches!(err, JsonError::NotJson { .. }), "{err:?}");
        let text = err.to_string();
        assert!(
            text.starts_with("the answer is not JSON (expected value"),
            "{text}"
        );
        assert!(extract("{\"a\": ").is_err());
    }

    #[test]
    fn the_first_object_balances_braces_outside_strings() {
        assert_eq!(
            first_object("x {\"a\": {\"b\": 1}} y {}"),
            Some("{\"a\": {\"b\": 1}}")
        );
        assert_eq!(
            first_object(r#"{"s": "a \" } still in the string"} tail"#),
            Some(r#"{"s": "a \" } still in the string"}"#)
        );
        assert_eq!(first_object(r#"{"s": "\\"} tail"#), Some(r#"{"s": "\\"}"#));
        assert_eq!(first_object("{ unbalanced"), None);
        assert_eq!(first_object("no braces"), None);
    }

    #[test]
    fn fences_give_their_info_and_body() {
        assert_eq!(
            first_fence("I would do:\n```rhai\nlet x = 1;\nx\n```"),
            Some(Fence {
                info: "rhai",
                body: "let x = 1;\nx"
            })
        );
        assert_eq!(
            first_fence("```\n  {}  \n```"),
            Some(Fence {
                info: "",
                body: "{}"
            })
        );
        assert_eq!(first_fence("```json\nnever closed"), None);
        assert_eq!(first_fence("```json"), None);
    }
}
