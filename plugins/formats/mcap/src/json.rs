//! JSON payloads (`json` message encoding, with or without a `jsonschema` schema).
//!
//! Objects nest as `key.sub`, arrays as `key[i]`. Keys are used raw: a key `a.b` or `xyz[0]`
//! is one path segment and is never split again, so a flat object written from channel names
//! gives those names back. Numbers are channels, bools 0/1, and the strings `"NaN"`,
//! `"Infinity"` and `"-Infinity"` are numbers (the proto3 JSON mapping for doubles, which is
//! how the writer stores non-finite values). Other strings and nulls are not channels.

use serde_json::Value;

use crate::sink::{ARRAY_CAP, PathTree, Scratch};

/// Decodes one payload; the error is serde_json's, which names line and column.
pub fn decode(payload: &[u8], tree: &mut PathTree, out: &mut Scratch) -> Result<(), String> {
    let v: Value = serde_json::from_slice(payload).map_err(|e| format!("invalid JSON: {e}"))?;
    walk(&v, tree, PathTree::ROOT, out);
    Ok(())
}

/// The number a JSON string stands for, where it stands for one.
pub fn special_number(s: &str) -> Option<f64> {
    match s {
        "NaN" => Some(f64::NAN),
        "Infinity" => Some(f64::INFINITY),
        "-Infinity" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

fn walk(v: &Value, tree: &mut PathTree, node: u32, out: &mut Scratch) {
    match v {
        Value::Null => {}
        Value::Bool(b) => out.number(node, f64::from(u8::from(*b))),
        Value::Number(n) => {
            if let Some(x) = n.as_f64() {
                out.number(node, x);
            }
        }
        Value::String(s) => {
            if let Some(x) = special_number(s) {
                out.number(node, x);
            } else if out.want_text {
                out.texts.push((node, s.clone()));
            }
        }
        Value::Array(items) => {
            if items.len() > ARRAY_CAP {
                out.cap(node, items.len());
            }
            for (i, item) in items.iter().take(ARRAY_CAP).enumerate() {
                let child = tree.index(node, i);
                walk(item, tree, child, out);
            }
        }
        Value::Object(map) => {
            for (k, item) in map {
                let child = tree.named(node, k);
                walk(item, tree, child, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn raw_keys_survive_and_special_strings_are_numbers() {
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let p = br#"{"a.b": 1.5, "xyz[0]": "NaN", "v": [1, true, null, "x"], "o": {"k": -2}}"#;
        decode(p, &mut tree, &mut out).unwrap();
        let got: std::collections::BTreeMap<String, f64> = out
            .numbers
            .iter()
            .map(|(n, v)| (tree.node(*n).path.clone(), *v))
            .collect();
        assert_eq!(got["a.b"], 1.5);
        assert!(got["xyz[0]"].is_nan());
        assert_eq!(got["v[0]"], 1.0);
        assert_eq!(got["v[1]"], 1.0);
        assert_eq!(got["o.k"], -2.0);
        assert_eq!(got.len(), 5);
    }

    #[test]
    fn shortest_float_text_parses_back_exactly() {
        let mut tree = PathTree::new(false);
        let mut out = Scratch::default();
        let x = 0.1f64 + 0.2;
        let p = format!("{{\"x\": {}}}", serde_json::to_string(&x).unwrap());
        decode(p.as_bytes(), &mut tree, &mut out).unwrap();
        assert_eq!(out.numbers[0].1.to_bits(), x.to_bits());
    }
}
