//! JSON mutations: values of the wrong type or range, missing and unknown fields,
//! duplicated and emptied arrays, deep nesting; then sometimes raw text damage.

use rand::Rng;
use rand::rngs::StdRng;
use serde_json::{Value, json};

/// A replacement value: other types, out-of-range numbers, odd strings.
fn nasty(rng: &mut StdRng) -> Value {
    // In range but at the edges: poles, the antimeridian, a full turn, 2000-01-01, t = 0.
    const EDGES: [f64; 10] = [90.0, -90.0, 180.0, -180.0, 360.0, -360.0, 946_684_800.0, 8.99e9, 1e-300, 2000.0];
    if rng.random_bool(0.3) {
        return json!(EDGES[rng.random_range(0..EDGES.len())]);
    }
    match rng.random_range(0..16) {
        0 => Value::Null,
        1 => json!(true),
        2 => json!(""),
        3 => json!("NaN"),
        4 => json!(1e308),
        5 => json!(-1e308),
        6 => json!(-1),
        7 => json!(0),
        8 => json!(u64::MAX),
        9 => json!(i64::MIN),
        10 => json!(8.99e12),
        11 => json!(9.0e9),
        12 => json!([]),
        13 => json!({}),
        14 => json!("x".repeat(rng.random_range(1..5000))),
        _ => json!(1.5),
    }
}

/// Nodes reachable by a random walk down from the root, as a path of steps.
fn random_path(rng: &mut StdRng, v: &Value) -> Vec<PathStep> {
    let mut path = Vec::new();
    let mut cur = v;
    loop {
        let next = match cur {
            Value::Array(a) if !a.is_empty() => {
                let i = rng.random_range(0..a.len());
                Some((PathStep::Index(i), &a[i]))
            }
            Value::Object(o) if !o.is_empty() => {
                let k = o.keys().nth(rng.random_range(0..o.len())).cloned().unwrap_or_default();
                o.get(&k).map(|c| (PathStep::Key(k), c))
            }
            _ => None,
        };
        match next {
            Some((s, c)) if rng.random_bool(0.75) => {
                path.push(s);
                cur = c;
            }
            _ => return path,
        }
    }
}

enum PathStep {
    Index(usize),
    Key(String),
}

fn at<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match s {
            PathStep::Index(i) => cur.get_mut(*i)?,
            PathStep::Key(k) => cur.get_mut(k.as_str())?,
        };
    }
    Some(cur)
}

/// Most bytes one repetition adds to a document.
const MAX_GROWTH: usize = 1 << 20;

/// One to five structural mutations of a JSON document (raw bytes if it does not parse).
pub fn mutate(rng: &mut StdRng, src: &[u8]) -> Vec<u8> {
    let Ok(mut v) = serde_json::from_slice::<Value>(src) else { return crate::mutate::bytes(rng, src) };
    for _ in 0..rng.random_range(1..6) {
        let path = random_path(rng, &v);
        let Some(node) = at(&mut v, &path) else { continue };
        match rng.random_range(0..10) {
            0..=2 => *node = nasty(rng),
            3 => {
                // A number as a string, or the other way round.
                *node = match node.take() {
                    Value::Number(n) => Value::String(n.to_string()),
                    Value::String(s) => s.parse::<f64>().ok().map_or(Value::Null, |f| json!(f)),
                    other => other,
                };
            }
            4 => {
                if let Value::Object(o) = node
                    && let Some(k) = o.keys().nth(rng.random_range(0..o.len().max(1))).cloned()
                {
                    o.remove(&k);
                }
            }
            5 => {
                if let Value::Object(o) = node {
                    o.insert(["unknown", "t", "seq", "values", ""][rng.random_range(0..5)].into(), nasty(rng));
                }
            }
            6 => {
                if let Value::Array(a) = node
                    && let Some(x) = a.first().cloned()
                {
                    // Bounded: repeats of repeats grew bodies to hundreds of MB.
                    let size = serde_json::to_vec(&x).map_or(usize::MAX, |v| v.len().max(1));
                    let n = rng.random_range(1..3000).min(MAX_GROWTH / size);
                    a.extend(std::iter::repeat_n(x, n));
                }
            }
            7 => {
                if let Value::Array(a) = node {
                    a.clear();
                } else if let Value::Object(o) = node {
                    o.clear();
                }
            }
            8 => {
                // Deep nesting (past serde_json's recursion limit sometimes).
                let mut x = node.take();
                for _ in 0..rng.random_range(1..200) {
                    x = if rng.random_bool(0.5) { json!([x]) } else { json!({ "a": x }) };
                }
                *node = x;
            }
            _ => {
                if let Value::Array(a) = node
                    && a.len() > 1
                {
                    let (i, j) = (rng.random_range(0..a.len()), rng.random_range(0..a.len()));
                    a.swap(i, j);
                }
            }
        }
    }
    let mut out = serde_json::to_vec(&v).unwrap_or_default();
    if rng.random_bool(0.15) {
        out = raw(rng, &out);
    }
    out
}

/// Text damage JSON values cannot express: `NaN`, `1e999`, truncation, byte flips.
fn raw(rng: &mut StdRng, b: &[u8]) -> Vec<u8> {
    let s = String::from_utf8_lossy(b);
    match rng.random_range(0..4) {
        0 => s.replacen(|c: char| c.is_ascii_digit(), "1e999", 1).into_bytes(),
        1 => s.replacen(|c: char| c.is_ascii_digit(), "NaN", 1).into_bytes(),
        2 => {
            let mut v = b.to_vec();
            v.truncate(rng.random_range(0..=b.len()));
            v
        }
        _ => crate::mutate::bytes(rng, b),
    }
}
