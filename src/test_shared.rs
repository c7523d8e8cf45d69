//! Test helpers shared by the unit tests (`src/test_util.rs`) and the integration tests
//! (`tests/util.rs` includes this file with `#[path]`): the repository's folders, the seeded
//! random generator, an XML well-formedness checker. Standard library only, so the file
//! compiles in both crates.
// Each crate uses a different subset of these helpers, and `pub` is what the integration
// tests re-export (in the library it is crate-visible only).
#![allow(dead_code, unreachable_pub)]

use std::path::PathBuf;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `problems/`.
pub fn problems_dir() -> PathBuf {
    root().join("problems")
}

/// Every `problems/*.toml`, sorted.
pub fn shipped_problem_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(problems_dir())
        .expect("problems/")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// The tests' deterministic random generator: Marsaglia's xorshift64 (13, 7, 17). The seed
/// must not be 0. One generator for every module, so a failing case is reproduced from its
/// seed alone.
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    /// The next state (uniform on the nonzero `u64`s).
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1): the top 53 bits of the next state.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }

    /// A vector uniform in the cube [-s, s]^3.
    pub fn vec3(&mut self, s: f64) -> [f64; 3] {
        [self.range(-s, s), self.range(-s, s), self.range(-s, s)]
    }
}

/// A minimal XML well-formedness checker: tags nest and close, attributes are quoted,
/// entities are known, one root element. Returns the element names in document order.
pub fn check_xml(s: &str) -> Result<Vec<String>, String> {
    let b = s.as_bytes();
    let mut i = 0;
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut roots = 0;
    let check_text = |t: &str| -> Result<(), String> {
        let mut rest = t;
        while let Some(p) = rest.find('&') {
            let e = rest[p..].find(';').ok_or("unterminated entity")?;
            let ent = &rest[p + 1..p + e];
            let ok = matches!(ent, "lt" | "gt" | "amp" | "quot" | "apos")
                || (ent.starts_with('#') && ent.len() > 1);
            if !ok {
                return Err(format!("unknown entity &{ent};"));
            }
            rest = &rest[p + e + 1..];
        }
        if t.contains('<') {
            return Err("'<' in text".into());
        }
        Ok(())
    };
    while i < b.len() {
        if b[i] != b'<' {
            let j = s[i..].find('<').map(|j| i + j).unwrap_or(b.len());
            let text = &s[i..j];
            if stack.is_empty() && !text.trim().is_empty() {
                return Err(format!("text outside the root: {text:?}"));
            }
            check_text(text)?;
            i = j;
            continue;
        }
        if s[i..].starts_with("<?") {
            i += s[i..].find("?>").ok_or("unterminated <?")? + 2;
            continue;
        }
        if s[i..].starts_with("<!--") {
            i += s[i..].find("-->").ok_or("unterminated comment")? + 3;
            continue;
        }
        if s[i..].starts_with("<!") {
            i += s[i..].find('>').ok_or("unterminated <!")? + 1;
            continue;
        }
        // A tag: find its end outside quotes.
        let mut j = i + 1;
        let mut quote: Option<u8> = None;
        while j < b.len() {
            match (quote, b[j]) {
                (None, b'"') | (None, b'\'') => quote = Some(b[j]),
                (Some(q), c) if c == q => quote = None,
                (None, b'>') => break,
                (None, b'<') => return Err(format!("'<' inside a tag at {j}")),
                _ => {}
            }
            j += 1;
        }
        if j >= b.len() {
            return Err("unterminated tag".into());
        }
        let tag = &s[i + 1..j];
        i = j + 1;
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack
                .pop()
                .ok_or_else(|| format!("</{name}> without opening tag"))?;
            if open != name.trim() {
                return Err(format!("<{open}> closed by </{name}>"));
            }
            continue;
        }
        let self_closing = tag.ends_with('/');
        let body = tag.trim_end_matches('/');
        let name_end = body.find(|c: char| c.is_whitespace()).unwrap_or(body.len());
        let name = &body[..name_end];
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_alphanumeric() || c == '-' || c == ':' || c == '_')
        {
            return Err(format!("bad element name {name:?}"));
        }
        // Attributes: name="value" pairs.
        let mut rest = body[name_end..].trim();
        let mut seen = Vec::new();
        while !rest.is_empty() {
            let eq = rest
                .find('=')
                .ok_or_else(|| format!("attribute without value in <{name}>: {rest:?}"))?;
            let an = rest[..eq].trim();
            if an.is_empty() || seen.contains(&an) {
                return Err(format!("bad or duplicate attribute {an:?} in <{name}>"));
            }
            seen.push(an);
            let after = rest[eq + 1..].trim_start();
            let q = after.chars().next().ok_or("missing attribute value")?;
            if q != '"' && q != '\'' {
                return Err(format!("unquoted attribute {an} in <{name}>"));
            }
            let close = after[1..].find(q).ok_or("unterminated attribute value")?;
            check_text(&after[1..1 + close])?;
            rest = after[close + 2..].trim_start();
        }
        if stack.is_empty() {
            roots += 1;
        }
        names.push(name.to_string());
        if !self_closing {
            stack.push(name.to_string());
        }
    }
    if !stack.is_empty() {
        return Err(format!("unclosed elements {stack:?}"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(names)
}
