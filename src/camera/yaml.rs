//! A small reader for the subset of YAML that calibration files use: block
//! mappings and sequences by indentation, flow sequences and mappings (which
//! may span lines), plain and quoted scalars, comments, `%YAML` directives,
//! document markers and tags such as OpenCV's `!!opencv-matrix` (ignored).
//! Anchors, aliases and multi-line scalars are not supported and are
//! reported as errors rather than misread.

#[derive(Clone, Debug, PartialEq)]
pub enum Yaml {
    Map(Vec<(String, Yaml)>),
    Seq(Vec<Yaml>),
    Scalar(String),
    Null,
}

/// A syntax error at a 1-based line.
#[derive(Debug)]
pub struct YamlError {
    pub line: usize,
    pub reason: String,
}

impl Yaml {
    pub fn get(&self, key: &str) -> Option<&Yaml> {
        match self {
            Yaml::Map(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Yaml::Scalar(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        let s = self.as_str()?;
        let v: f64 = s.parse().ok()?;
        v.is_finite().then_some(v)
    }

    pub fn as_seq(&self) -> Option<&[Yaml]> {
        match self {
            Yaml::Seq(items) => Some(items),
            _ => None,
        }
    }
}

struct Line {
    number: usize,
    indent: usize,
    text: String,
}

fn err(line: usize, reason: impl Into<String>) -> YamlError {
    YamlError {
        line,
        reason: reason.into(),
    }
}

/// Removes a `#` comment that is not inside quotes.
fn strip_comment(s: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev_space = true;
    for (i, c) in s.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None if c == '\'' || c == '"' => quote = Some(c),
            None if c == '#' && prev_space => return &s[..i],
            None => {}
        }
        prev_space = c.is_whitespace();
    }
    s
}

fn bracket_depth(s: &str) -> i64 {
    let mut depth = 0;
    let mut quote: Option<char> = None;
    for c in s.chars() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                '\'' | '"' => quote = Some(c),
                '[' | '{' => depth += 1,
                ']' | '}' => depth -= 1,
                _ => {}
            },
        }
    }
    depth
}

/// Splits the text into logical lines: comments and blank lines dropped,
/// flow collections that span lines joined into one.
fn logical_lines(text: &str) -> Result<Vec<Line>, YamlError> {
    let mut out: Vec<Line> = Vec::new();
    let mut open: Option<(Line, i64)> = None;
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        if raw.starts_with('\t') {
            return Err(err(number, "tab characters may not indent YAML"));
        }
        let content = strip_comment(raw).trim_end();
        if let Some((mut line, depth)) = open.take() {
            line.text.push(' ');
            line.text.push_str(content.trim());
            let depth = depth + bracket_depth(content);
            if depth > 0 {
                open = Some((line, depth));
            } else {
                out.push(line);
            }
            continue;
        }
        let trimmed = content.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('%') || trimmed == "---" || trimmed == "..." {
            continue;
        }
        let line = Line {
            number,
            indent: content.len() - trimmed.len(),
            text: trimmed.to_string(),
        };
        let depth = bracket_depth(trimmed);
        if depth > 0 {
            open = Some((line, depth));
        } else {
            out.push(line);
        }
    }
    if let Some((line, _)) = open {
        return Err(err(line.number, "unclosed '[' or '{'"));
    }
    Ok(out)
}

/// Parses a YAML document.
pub fn parse(text: &str) -> Result<Yaml, YamlError> {
    let mut lines = logical_lines(text)?;
    if lines.is_empty() {
        return Ok(Yaml::Null);
    }
    let mut idx = 0;
    let indent = lines[0].indent;
    let value = parse_block(&mut lines, &mut idx, indent)?;
    if idx < lines.len() {
        return Err(err(lines[idx].number, "unexpected indentation"));
    }
    Ok(value)
}

fn is_seq_item(text: &str) -> bool {
    text == "-" || text.starts_with("- ")
}

fn parse_block(lines: &mut [Line], idx: &mut usize, indent: usize) -> Result<Yaml, YamlError> {
    if is_seq_item(&lines[*idx].text) {
        parse_seq(lines, idx, indent)
    } else {
        parse_map(lines, idx, indent)
    }
}

fn parse_seq(lines: &mut [Line], idx: &mut usize, indent: usize) -> Result<Yaml, YamlError> {
    let mut items = Vec::new();
    while *idx < lines.len() && lines[*idx].indent == indent && is_seq_item(&lines[*idx].text) {
        let rest = lines[*idx].text[1..].trim_start().to_string();
        let number = lines[*idx].number;
        if rest.is_empty() {
            *idx += 1;
            if *idx < lines.len() && lines[*idx].indent > indent {
                let inner = lines[*idx].indent;
                items.push(parse_block(lines, idx, inner)?);
            } else {
                items.push(Yaml::Null);
            }
        } else if split_key(&rest).is_some() && !rest.starts_with('[') && !rest.starts_with('{') {
            // "- key: value" opens a mapping whose column is after "- ".
            let column = indent + (lines[*idx].text.len() - rest.len());
            lines[*idx].indent = column;
            lines[*idx].text = rest;
            items.push(parse_map(lines, idx, column)?);
        } else {
            items.push(parse_inline(&rest, number)?);
            *idx += 1;
        }
    }
    Ok(Yaml::Seq(items))
}

/// Splits "key: value" (or "key:" at the end) into key and value.
fn split_key(text: &str) -> Option<(String, String)> {
    let bytes = text.as_bytes();
    let (key_end, value_start) = if bytes.first() == Some(&b'"') || bytes.first() == Some(&b'\'') {
        let q = bytes[0] as char;
        let close = text[1..].find(q)? + 1;
        let after = &text[close + 1..];
        let after_trim = after.trim_start();
        if !after_trim.starts_with(':') {
            return None;
        }
        let colon = close + 1 + (after.len() - after_trim.len());
        (colon, colon + 1)
    } else {
        let mut found = None;
        for (i, c) in text.char_indices() {
            if c == ':' && (i + 1 == text.len() || text[i + 1..].starts_with(' ')) {
                found = Some(i);
                break;
            }
        }
        let i = found?;
        (i, i + 1)
    };
    let key = unquote(text[..key_end].trim());
    let value = text[value_start..].trim().to_string();
    Some((key, value))
}

fn unquote(s: &str) -> String {
    let s = s.trim();
    if s.len() >= 2
        && ((s.starts_with('"') && s.ends_with('"')) || (s.starts_with('\'') && s.ends_with('\'')))
    {
        s[1..s.len() - 1].to_string()
    } else {
        s.to_string()
    }
}

/// Drops a leading tag (`!!opencv-matrix`, `!foo`) from a value.
fn strip_tag(value: &str) -> &str {
    if value.starts_with('!') {
        match value.find(' ') {
            Some(i) => value[i..].trim_start(),
            None => "",
        }
    } else {
        value
    }
}

fn parse_map(lines: &mut [Line], idx: &mut usize, indent: usize) -> Result<Yaml, YamlError> {
    let mut entries: Vec<(String, Yaml)> = Vec::new();
    while *idx < lines.len() && lines[*idx].indent == indent && !is_seq_item(&lines[*idx].text) {
        let number = lines[*idx].number;
        let (key, value) = split_key(&lines[*idx].text).ok_or_else(|| {
            err(
                number,
                format!("expected `key: value`, found `{}`", lines[*idx].text),
            )
        })?;
        if entries.iter().any(|(k, _)| *k == key) {
            return Err(err(number, format!("duplicate key `{key}`")));
        }
        let value = strip_tag(&value).to_string();
        *idx += 1;
        let parsed = if value.is_empty() {
            if *idx < lines.len() && lines[*idx].indent > indent {
                let inner = lines[*idx].indent;
                parse_block(lines, idx, inner)?
            } else if *idx < lines.len()
                && lines[*idx].indent == indent
                && is_seq_item(&lines[*idx].text)
            {
                // "key:" followed by "- item" at the same indentation.
                parse_seq(lines, idx, indent)?
            } else {
                Yaml::Null
            }
        } else {
            parse_inline(&value, number)?
        };
        entries.push((key, parsed));
    }
    if *idx < lines.len() && lines[*idx].indent > indent {
        return Err(err(lines[*idx].number, "unexpected indentation"));
    }
    Ok(Yaml::Map(entries))
}

fn parse_inline(text: &str, line: usize) -> Result<Yaml, YamlError> {
    let text = strip_tag(text.trim());
    if text.starts_with('&') || text.starts_with('*') {
        return Err(err(line, "anchors and aliases are not supported"));
    }
    if text == "|" || text == ">" || text.starts_with("|-") || text.starts_with(">-") {
        return Err(err(line, "block scalars are not supported"));
    }
    if text.starts_with('[') || text.starts_with('{') {
        let chars: Vec<char> = text.chars().collect();
        let mut pos = 0;
        let value = parse_flow(&chars, &mut pos, line)?;
        skip_ws(&chars, &mut pos);
        if pos != chars.len() {
            return Err(err(line, "unexpected text after a flow collection"));
        }
        return Ok(value);
    }
    Ok(scalar(text))
}

fn scalar(text: &str) -> Yaml {
    let t = text.trim();
    if t.is_empty() || t == "~" || t == "null" {
        Yaml::Null
    } else {
        Yaml::Scalar(unquote(t))
    }
}

fn skip_ws(chars: &[char], pos: &mut usize) {
    while *pos < chars.len() && chars[*pos].is_whitespace() {
        *pos += 1;
    }
}

fn parse_flow(chars: &[char], pos: &mut usize, line: usize) -> Result<Yaml, YamlError> {
    skip_ws(chars, pos);
    let open = chars[*pos];
    let close = if open == '[' { ']' } else { '}' };
    *pos += 1;
    let mut items = Vec::new();
    let mut entries = Vec::new();
    loop {
        skip_ws(chars, pos);
        if *pos >= chars.len() {
            return Err(err(line, format!("missing '{close}'")));
        }
        if chars[*pos] == close {
            *pos += 1;
            break;
        }
        let item = if chars[*pos] == '[' || chars[*pos] == '{' {
            parse_flow(chars, pos, line)?
        } else {
            let start = *pos;
            let mut quote: Option<char> = None;
            let mut depth = 0;
            while *pos < chars.len() {
                let c = chars[*pos];
                match quote {
                    Some(q) if c == q => quote = None,
                    Some(_) => {}
                    None if c == '\'' || c == '"' => quote = Some(c),
                    None if c == '[' || c == '{' => depth += 1,
                    None if depth > 0 && (c == ']' || c == '}') => depth -= 1,
                    None if depth == 0 && (c == ',' || c == close) => break,
                    None => {}
                }
                *pos += 1;
            }
            let text: String = chars[start..*pos].iter().collect();
            if open == '{' {
                let (k, v) = split_key(text.trim()).ok_or_else(|| {
                    err(
                        line,
                        format!(
                            "expected `key: value` in a flow mapping, found `{}`",
                            text.trim()
                        ),
                    )
                })?;
                entries.push((k, parse_inline(&v, line)?));
                Yaml::Null
            } else {
                scalar(&text)
            }
        };
        if open == '[' {
            items.push(item);
        }
        skip_ws(chars, pos);
        if *pos < chars.len() && chars[*pos] == ',' {
            *pos += 1;
        }
    }
    Ok(if open == '[' {
        Yaml::Seq(items)
    } else {
        Yaml::Map(entries)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_blocks_and_flows() {
        let doc = "%YAML:1.0\n---\na: 1 # comment\nb: !!opencv-matrix\n   rows: 3\n   data: [ 1., 2.,\n      3. ]\nc:\n- [1, 2]\n- x: 'q'\n  y: \"r\"\nd: {p: 1, q: [2, 3]}\n";
        let y = parse(doc).unwrap();
        assert_eq!(y.get("a").unwrap().as_f64(), Some(1.0));
        let b = y.get("b").unwrap();
        assert_eq!(b.get("rows").unwrap().as_f64(), Some(3.0));
        let data: Vec<f64> = b
            .get("data")
            .unwrap()
            .as_seq()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(data, vec![1.0, 2.0, 3.0]);
        let c = y.get("c").unwrap().as_seq().unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].get("y").unwrap().as_str(), Some("r"));
        assert_eq!(
            y.get("d")
                .unwrap()
                .get("q")
                .unwrap()
                .as_seq()
                .unwrap()
                .len(),
            2
        );
    }

    #[test]
    fn errors_carry_lines() {
        let e = parse("a: 1\nb: [1, 2\n").unwrap_err();
        assert_eq!(e.line, 2);
        let e = parse("a: 1\na: 2\n").unwrap_err();
        assert_eq!(e.line, 2);
        let e = parse("a: 1\njunk\n").unwrap_err();
        assert_eq!(e.line, 2);
    }
}
