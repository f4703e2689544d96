//! A JSON value that keeps object keys in file order, duplicates included,
//! so that the map parser can say "segment 'a' is given twice" where a plain
//! map would silently keep the last. Parsed by serde_json, whose nesting
//! limit (128 levels) turns a deeply nested file into an error, not a stack
//! overflow.

use serde::de::{Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;

#[derive(Clone, Debug, PartialEq)]
pub enum Json {
    Null,
    Bool(bool),
    /// The number as Python would print it (`3`, `1.5`).
    Num(String),
    Str(String),
    List(Vec<Json>),
    /// Key, value pairs in file order (a key may repeat).
    Obj(Vec<(String, Json)>),
}

impl Json {
    /// The value of `key` in an object (the first, if it repeats).
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(items) => items.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Json::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The value as Python's `repr` shows it (messages keep the wording of
    /// the former Python parser); long containers are cut short.
    pub fn repr(&self) -> String {
        let mut out = match self {
            Json::Null => "None".to_string(),
            Json::Bool(b) => if *b { "True" } else { "False" }.to_string(),
            Json::Num(n) => n.clone(),
            Json::Str(s) => py_repr(s),
            Json::List(v) => {
                let inner: Vec<String> = v.iter().take(5).map(Json::repr).collect();
                let more = if v.len() > 5 { ", ..." } else { "" };
                format!("[{}{more}]", inner.join(", "))
            }
            Json::Obj(v) => {
                let inner: Vec<String> = v
                    .iter()
                    .take(5)
                    .map(|(k, x)| format!("{}: {}", py_repr(k), x.repr()))
                    .collect();
                let more = if v.len() > 5 { ", ..." } else { "" };
                format!("{{{}{more}}}", inner.join(", "))
            }
        };
        if out.chars().count() > 80 {
            out = out.chars().take(77).collect::<String>() + "...";
        }
        out
    }
}

/// A string as Python's `repr` writes it: single quotes unless the text has
/// a single quote and no double one; backslashes and control characters
/// escaped.
pub fn py_repr(s: &str) -> String {
    let q = if s.contains('\'') && !s.contains('"') {
        '"'
    } else {
        '\''
    };
    let mut out = String::with_capacity(s.len() + 2);
    out.push(q);
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c == q => {
                out.push('\\');
                out.push(c);
            }
            c if (c as u32) < 0x20 || c as u32 == 0x7f => {
                out.push_str(&format!("\\x{:02x}", c as u32));
            }
            c => out.push(c),
        }
    }
    out.push(q);
    out
}

struct JsonVisitor;

impl<'de> Visitor<'de> for JsonVisitor {
    type Value = Json;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_unit<E>(self) -> Result<Json, E> {
        Ok(Json::Null)
    }
    fn visit_bool<E>(self, b: bool) -> Result<Json, E> {
        Ok(Json::Bool(b))
    }
    fn visit_i64<E>(self, n: i64) -> Result<Json, E> {
        Ok(Json::Num(n.to_string()))
    }
    fn visit_u64<E>(self, n: u64) -> Result<Json, E> {
        Ok(Json::Num(n.to_string()))
    }
    fn visit_f64<E>(self, n: f64) -> Result<Json, E> {
        Ok(Json::Num(format!("{n:?}")))
    }
    fn visit_str<E>(self, s: &str) -> Result<Json, E> {
        Ok(Json::Str(s.to_string()))
    }
    fn visit_string<E>(self, s: String) -> Result<Json, E> {
        Ok(Json::Str(s))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Json, A::Error> {
        let mut v = Vec::new();
        while let Some(x) = seq.next_element()? {
            v.push(x);
        }
        Ok(Json::List(v))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Json, A::Error> {
        let mut v = Vec::new();
        while let Some((k, x)) = map.next_entry::<String, Json>()? {
            v.push((k, x));
        }
        Ok(Json::Obj(v))
    }
}

impl<'de> Deserialize<'de> for Json {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Json, D::Error> {
        d.deserialize_any(JsonVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_order_and_repeated_keys() {
        let j: Json = serde_json::from_str(r#"{"b": 1, "a": [true, null], "b": 2.5}"#).unwrap();
        let Json::Obj(items) = &j else { panic!() };
        let keys: Vec<&str> = items.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(keys, ["b", "a", "b"]);
        assert_eq!(j.get("a").unwrap().repr(), "[True, None]");
        assert_eq!(items[2].1.repr(), "2.5");
    }

    #[test]
    fn python_repr_of_strings() {
        assert_eq!(py_repr("LASI"), "'LASI'");
        assert_eq!(py_repr("it's"), "\"it's\"");
        assert_eq!(py_repr("a\nb\\"), "'a\\nb\\\\'");
    }
}
