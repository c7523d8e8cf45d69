//! The mutations: text-level (byte flips, truncation, duplicate keys, extreme number literals)
//! and structured on the parsed TOML document (type swaps, huge arrays, array-for-table,
//! deleted and duplicated tables). All randomness comes from one seeded [`TestRng`].

use proptest::prelude::Rng;
use proptest::test_runner::TestRng;
use toml::{Table, Value};

/// The mutation kinds, as the first word of their descriptions.
pub const KINDS: &[&str] = &[
    "flip",
    "truncate",
    "duplicate_key",
    "extreme",
    "swap_type",
    "huge_array",
    "array_for_table",
    "delete",
    "duplicate_table",
];

/// Number literals that break things: overflow, underflow, signed zero, not-a-number, 64-bit
/// limits and beyond, huge and tiny magnitudes, non-decimal forms.
const EXTREMES: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "5e-324",
    "1e-320",
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "99999999999999999999999",
    "4294967296",
    "1.8e19",
    "1e300",
    "9007199254740993",
    "0x7fffffffffffffff",
    "0b1",
    "1e400",
];

/// A uniform index in `0..n` (`n > 0`).
pub fn below(rng: &mut TestRng, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// Largest mutant, bytes (a mutation that would make it larger is dropped).
pub const MAX_MUTANT: usize = 8 << 20;

/// A mutant of `text`: one to three mutations, and their description.
pub fn mutant(rng: &mut TestRng, text: &str) -> (Vec<u8>, String) {
    let mut bytes = text.as_bytes().to_vec();
    let mut how = Vec::new();
    for _ in 0..1 + below(rng, 3) {
        let kind = KINDS[below(rng, KINDS.len())];
        let (next, what) = apply(rng, kind, bytes.clone());
        if next.len() <= MAX_MUTANT {
            bytes = next;
            how.push(what);
        }
    }
    if how.is_empty() {
        let (next, what) = flip(rng, bytes);
        bytes = next;
        how.push(what);
    }
    (bytes, how.join(" + "))
}

fn apply(rng: &mut TestRng, kind: &str, bytes: Vec<u8>) -> (Vec<u8>, String) {
    match kind {
        "flip" => flip(rng, bytes),
        "truncate" => {
            let at = below(rng, bytes.len() + 1);
            (bytes[..at].to_vec(), format!("truncate at {at}"))
        }
        "duplicate_key" => duplicate_key(rng, bytes),
        "extreme" => extreme(rng, bytes),
        _ => {
            // structured: needs a document; a text that is no longer TOML gets a flip instead
            let parsed = std::str::from_utf8(&bytes)
                .ok()
                .and_then(|t| t.parse::<Table>().ok());
            match parsed {
                Some(doc) => structured(rng, kind, doc, &bytes),
                None => flip(rng, bytes),
            }
        }
    }
}

fn flip(rng: &mut TestRng, mut bytes: Vec<u8>) -> (Vec<u8>, String) {
    if bytes.is_empty() {
        return (b"\xff".to_vec(), "flip (empty -> 0xff)".into());
    }
    let at = below(rng, bytes.len());
    let old = bytes[at];
    bytes[at] = if below(rng, 2) == 0 {
        old ^ (1 << below(rng, 8))
    } else {
        (rng.next_u64() & 0xff) as u8
    };
    let what = format!("flip byte {at}: 0x{old:02x} -> 0x{:02x}", bytes[at]);
    (bytes, what)
}

/// Lines as byte ranges (without the newline).
fn lines(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, b) in bytes.iter().enumerate() {
        if *b == b'\n' {
            out.push((start, i));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        out.push((start, bytes.len()));
    }
    out
}

fn duplicate_key(rng: &mut TestRng, bytes: Vec<u8>) -> (Vec<u8>, String) {
    let keyed: Vec<(usize, usize)> = lines(&bytes)
        .into_iter()
        .filter(|(a, b)| bytes[*a..*b].contains(&b'=') && !bytes[*a..*b].starts_with(b"#"))
        .collect();
    if keyed.is_empty() {
        return flip(rng, bytes);
    }
    let (a, b) = keyed[below(rng, keyed.len())];
    let mut out = bytes[..b].to_vec();
    out.push(b'\n');
    out.extend_from_slice(&bytes[a..]);
    (out, format!("duplicate_key line at byte {a}"))
}

/// Replaces one number literal of the text with an extreme one.
fn extreme(rng: &mut TestRng, bytes: Vec<u8>) -> (Vec<u8>, String) {
    let starts: Vec<usize> = (0..bytes.len())
        .filter(|&i| {
            let first = bytes[i].is_ascii_digit() || bytes[i] == b'-';
            let after = i == 0 || matches!(bytes[i - 1], b' ' | b'[' | b',' | b'=');
            first && after
        })
        .collect();
    if starts.is_empty() {
        return flip(rng, bytes);
    }
    let at = starts[below(rng, starts.len())];
    let end = (at..bytes.len())
        .find(|&j| matches!(bytes[j], b',' | b']' | b' ' | b'\n' | b'\r' | b'#'))
        .unwrap_or(bytes.len());
    let lit = EXTREMES[below(rng, EXTREMES.len())];
    let mut out = bytes[..at].to_vec();
    out.extend_from_slice(lit.as_bytes());
    out.extend_from_slice(&bytes[end..]);
    (out, format!("extreme {lit} at byte {at}"))
}

/// One step of a path into the document.
#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Index(usize),
}

fn paths(v: &Value, prefix: &[Seg], out: &mut Vec<Vec<Seg>>) {
    let push = |s: Seg, child: &Value, out: &mut Vec<Vec<Seg>>| {
        let mut p = prefix.to_vec();
        p.push(s);
        out.push(p.clone());
        paths(child, &p, out);
    };
    match v {
        Value::Table(t) => {
            for (k, c) in t {
                push(Seg::Key(k.clone()), c, out);
            }
        }
        Value::Array(a) => {
            for (i, c) in a.iter().enumerate() {
                push(Seg::Index(i), c, out);
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Seg]) -> Option<&'a mut Value> {
    match path.split_first() {
        None => Some(v),
        Some((Seg::Key(k), rest)) => at(v.as_table_mut()?.get_mut(k)?, rest),
        Some((Seg::Index(i), rest)) => at(v.as_array_mut()?.get_mut(*i)?, rest),
    }
}

fn show(path: &[Seg]) -> String {
    path.iter()
        .map(|s| match s {
            Seg::Key(k) => format!(".{k}"),
            Seg::Index(i) => format!("[{i}]"),
        })
        .collect()
}

fn structured(rng: &mut TestRng, kind: &str, doc: Table, bytes: &[u8]) -> (Vec<u8>, String) {
    let mut root = Value::Table(doc);
    let mut all = Vec::new();
    paths(&root, &[], &mut all);
    let pick = |rng: &mut TestRng, keep: &dyn Fn(&Value) -> bool, root: &mut Value| {
        let fits: Vec<&Vec<Seg>> = all
            .iter()
            .filter(|p| at(root, p).is_some_and(|v| keep(v)))
            .collect();
        (!fits.is_empty()).then(|| fits[below(rng, fits.len())].clone())
    };
    let what = match kind {
        "swap_type" => pick(rng, &|_| true, &mut root).map(|p| {
            let v = random_value(rng);
            let what = format!("swap_type {} -> {}", show(&p), v.type_str());
            *at(&mut root, &p).unwrap() = v;
            what
        }),
        "huge_array" => huge_array(rng, &mut root, &all),
        "array_for_table" => pick(rng, &|v| v.is_table(), &mut root).map(|p| {
            let v = at(&mut root, &p).unwrap();
            let values: Vec<Value> = v.as_table().unwrap().values().cloned().collect();
            *v = Value::Array(values);
            format!("array_for_table {}", show(&p))
        }),
        "delete" => pick(rng, &|_| true, &mut root).map(|p| {
            let (last, parent) = p.split_last().unwrap();
            match (last, at(&mut root, parent).unwrap()) {
                (Seg::Key(k), Value::Table(t)) => drop(t.remove(k)),
                (Seg::Index(i), Value::Array(a)) => drop(a.remove(*i)),
                _ => {}
            }
            format!("delete {}", show(&p))
        }),
        _ => return duplicate_table(rng, root, bytes),
    };
    match (what, toml::to_string(&root)) {
        (Some(what), Ok(text)) => (text.into_bytes(), what),
        _ => flip(rng, bytes.to_vec()),
    }
}

fn random_value(rng: &mut TestRng) -> Value {
    match below(rng, 8) {
        0 => Value::String("x".into()),
        1 => Value::Integer(7),
        2 => Value::Float(0.5),
        3 => Value::Boolean(true),
        4 => Value::Array(vec![]),
        5 => Value::Array(vec![
            Value::Float(1.0),
            Value::Float(2.0),
            Value::Float(3.0),
        ]),
        6 => Value::Table(Table::new()),
        _ => Value::Datetime("1979-05-27T07:32:00Z".parse().unwrap()),
    }
}

/// An array grown to 41..200,000 entries: copies of an entry (waypoints are shifted so that
/// the copies stay apart), or numbers.
fn huge_array(rng: &mut TestRng, root: &mut Value, all: &[Vec<Seg>]) -> Option<String> {
    let arrays: Vec<&Vec<Seg>> = all
        .iter()
        .filter(|p| at(root, p).is_some_and(|v| v.is_array()))
        .collect();
    let p = arrays.get(below(rng, arrays.len().max(1)))?;
    let a = at(root, p)?.as_array_mut()?;
    let proto = a.first().cloned().unwrap_or(Value::Float(0.0));
    // at most MAX_MUTANT bytes: a huge array of huge arrays would exhaust the harness itself
    let unit = proto.to_string().len().max(1) + 2;
    let n = [41, 500, 5_000, 200_000][below(rng, 4)].min(MAX_MUTANT / unit);
    a.clear();
    for i in 0..n {
        let mut item = proto.clone();
        if let Some(pos) = item.get_mut("position").and_then(|v| v.as_array_mut())
            && let Some(x) = pos.first_mut()
        {
            *x = Value::Float(i as f64);
        }
        a.push(item);
    }
    Some(format!("huge_array {} x{n}", show(p)))
}

/// Duplicates an entry of an array of tables, or (text level) a `[table]` section, which TOML
/// refuses as a duplicate key.
fn duplicate_table(rng: &mut TestRng, mut root: Value, bytes: &[u8]) -> (Vec<u8>, String) {
    let doc = root.as_table_mut().unwrap();
    let names: Vec<String> = doc.keys().cloned().collect();
    let Some(name) = names.get(below(rng, names.len().max(1))) else {
        return flip(rng, bytes.to_vec());
    };
    if let Some(Value::Array(a)) = doc.get_mut(name)
        && let Some(first) = a.first().cloned()
    {
        a.push(first);
        if let Ok(text) = toml::to_string(&root) {
            return (text.into_bytes(), format!("duplicate_table [[{name}]]"));
        }
    }
    let header = format!("[{name}]");
    let all = lines(bytes);
    let Some(start) = all
        .iter()
        .position(|(a, b)| bytes[*a..*b].starts_with(header.as_bytes()))
    else {
        return flip(rng, bytes.to_vec());
    };
    let end = all[start + 1..]
        .iter()
        .position(|(a, b)| bytes[*a..*b].starts_with(b"["))
        .map_or(all.len(), |e| start + 1 + e);
    let (from, to) = (all[start].0, all[end - 1].1);
    let mut out = bytes.to_vec();
    out.extend_from_slice(b"\n");
    out.extend_from_slice(&bytes[from..to]);
    out.push(b'\n');
    (out, format!("duplicate_table {header}"))
}
