//! Separators, field splitting, and header names with units.

/// How the fields of a line are separated, chosen once per file from its first content line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sep {
    Semicolon,
    Comma,
    Tab,
    /// Runs of spaces and tabs (DaISy `.dat`, MATLAB `save -ascii`).
    Whitespace,
}

impl Sep {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Sep::Semicolon => "semicolon",
            Sep::Comma => "comma",
            Sep::Tab => "tab",
            Sep::Whitespace => "whitespace",
        }
    }

    pub(crate) fn char(self) -> Option<char> {
        match self {
            Sep::Semicolon => Some(';'),
            Sep::Comma => Some(','),
            Sep::Tab => Some('\t'),
            Sep::Whitespace => None,
        }
    }

    /// Picks the separator from the first content line. Semicolon wins over comma because
    /// semicolon files use the comma as decimal mark; a tab only counts as a separator of its
    /// own when splitting on tabs gives other fields than splitting on blanks (a header with
    /// single spaces inside names, or empty cells), so DaISy's "spaces, value, tab" layout and
    /// columns aligned with runs of spaces stay whitespace-separated.
    pub(crate) fn detect(line: &str) -> Sep {
        let outside = outside_quotes(line);
        if outside.contains(';') {
            Sep::Semicolon
        } else if outside.contains(',') {
            Sep::Comma
        } else if outside.contains('\t') {
            let tab = split_quoted(line, Sep::Tab, has_trailing_sep(line, Sep::Tab));
            let ws = split_quoted(line, Sep::Whitespace, false);
            let aligned = tab.iter().any(|f| f.contains("  "));
            if tab == ws || aligned {
                Sep::Whitespace
            } else {
                Sep::Tab
            }
        } else {
            Sep::Whitespace
        }
    }
}

/// The line with quoted parts removed, so separators inside quotes do not count.
fn outside_quotes(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut quoted = false;
    for c in line.chars() {
        if c == '"' {
            quoted = !quoted;
        } else if !quoted {
            out.push(c);
        }
    }
    out
}

/// True when the line ends with the separator (after trailing blanks): such files may end
/// every line with one separator, which is then not an empty last cell.
pub(crate) fn has_trailing_sep(line: &str, sep: Sep) -> bool {
    match sep.char() {
        Some(c) => line.trim_end_matches(' ').ends_with(c),
        None => false,
    }
}

/// Removes one trailing separator (and blanks after it) when the file uses them.
pub(crate) fn strip_trailing_sep(line: &str, sep: Sep) -> &str {
    match sep.char() {
        Some(c) => {
            let t = line.trim_end_matches(' ');
            t.strip_suffix(c).unwrap_or(line)
        }
        None => line,
    }
}

/// Splits a line that may hold quoted fields (RFC 4180: `"a, b"`, `""` for a quote inside).
/// Fields are trimmed; with [`Sep::Whitespace`] runs of blanks separate and never make empty
/// fields. This is the slow path, used for headers and for data lines with a `"`.
pub(crate) fn split_quoted(line: &str, sep: Sep, trailing_sep: bool) -> Vec<String> {
    let line = if trailing_sep {
        strip_trailing_sep(line, sep)
    } else {
        line
    };
    let is_sep = |c: char| match sep.char() {
        Some(s) => c == s,
        None => c == ' ' || c == '\t',
    };
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut had_quotes = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    quoted = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == '"' {
            quoted = true;
            had_quotes = true;
        } else if is_sep(c) {
            if sep != Sep::Whitespace || !cur.is_empty() || had_quotes {
                out.push(cur.trim().to_string());
            }
            cur.clear();
            had_quotes = false;
        } else {
            cur.push(c);
        }
    }
    if sep != Sep::Whitespace || !cur.trim().is_empty() || had_quotes {
        out.push(cur.trim().to_string());
    }
    out
}

/// Header fields of a whitespace-separated file: a lone bracketed token such as `[rad/s]`
/// after a name belongs to that name, so `gyr_x [rad/s] gyr_y [rad/s]` gives two columns.
pub(crate) fn merge_unit_tokens(fields: Vec<String>) -> Vec<String> {
    let mut out: Vec<String> = Vec::with_capacity(fields.len());
    let mut open: Option<char> = None;
    for f in fields {
        let closer = match f.chars().next() {
            Some('[') => Some(']'),
            Some('(') => Some(')'),
            _ => None,
        };
        match (open, out.last_mut()) {
            (Some(close), Some(prev)) => {
                prev.push(' ');
                prev.push_str(&f);
                if f.ends_with(close) {
                    open = None;
                }
            }
            (None, Some(prev)) if closer.is_some() => {
                prev.push(' ');
                prev.push_str(&f);
                if let Some(close) = closer
                    && !f.ends_with(close)
                {
                    open = Some(close);
                }
            }
            _ => out.push(f),
        }
    }
    out
}

/// Splits a header into channel name and unit. The convention: a unit is a bracketed group
/// `[unit]` or `(unit)` at the end of the header, separated from the name by at least one
/// blank. `gyr_x [rad/s]` and `gyr_x (rad/s)` give name `gyr_x`, unit `rad/s`; `xyz[0]` and
/// `f(x)` have no blank before the bracket and stay whole names without unit.
pub(crate) fn name_and_unit(header: &str) -> (String, Option<String>) {
    let h = header.trim();
    for (open, close) in [('[', ']'), ('(', ')')] {
        if let Some(body) = h.strip_suffix(close)
            && let Some(i) = body.rfind(open)
        {
            let name = &body[..i];
            let unit = body[i + 1..].trim();
            if name.ends_with([' ', '\t']) && !name.trim().is_empty() && !unit.is_empty() {
                return (name.trim().to_string(), Some(unit.to_string()));
            }
        }
    }
    (h.to_string(), None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separators_are_detected_from_the_first_line() {
        assert_eq!(Sep::detect("t,u,y"), Sep::Comma);
        assert_eq!(Sep::detect("t;u;y"), Sep::Semicolon);
        assert_eq!(Sep::detect("0,5;1,5"), Sep::Semicolon);
        assert_eq!(Sep::detect("t u  y"), Sep::Whitespace);
        assert_eq!(Sep::detect("   6.41e+00\t   4.76e+00\t"), Sep::Whitespace);
        assert_eq!(Sep::detect("gyr x [rad/s]\tu"), Sep::Tab);
        assert_eq!(Sep::detect("a\t\tb"), Sep::Tab);
        assert_eq!(Sep::detect("  time   u\t y"), Sep::Whitespace);
        assert_eq!(Sep::detect("\"a;b\",c"), Sep::Comma);
    }

    #[test]
    fn quoted_fields_keep_separators_and_doubled_quotes() {
        assert_eq!(
            split_quoted("\"a, b\" , \"say \"\"hi\"\"\",c", Sep::Comma, false),
            vec!["a, b", "say \"hi\"", "c"]
        );
        assert_eq!(
            split_quoted("  \"a b\"   c\t d ", Sep::Whitespace, false),
            vec!["a b", "c", "d"]
        );
        assert_eq!(split_quoted("a,b,", Sep::Comma, true), vec!["a", "b"]);
        assert_eq!(split_quoted("a,,b", Sep::Comma, false), vec!["a", "", "b"]);
    }

    #[test]
    fn units_need_a_blank_before_the_bracket() {
        let u = |h: &str| name_and_unit(h);
        assert_eq!(u("gyr_x [rad/s]"), ("gyr_x".into(), Some("rad/s".into())));
        assert_eq!(u("gyr_x (rad/s)"), ("gyr_x".into(), Some("rad/s".into())));
        assert_eq!(u("xyz[0]"), ("xyz[0]".into(), None));
        assert_eq!(u("f(x)"), ("f(x)".into(), None));
        assert_eq!(u("a []"), ("a []".into(), None));
        assert_eq!(u(" [s]"), ("[s]".into(), None));
    }

    #[test]
    fn lone_unit_tokens_join_the_name_before_them() {
        let f = |v: &[&str]| merge_unit_tokens(v.iter().map(|s| s.to_string()).collect());
        assert_eq!(
            f(&["t", "[s]", "u", "(m", "/", "s)", "y"]),
            vec!["t [s]", "u (m / s)", "y"]
        );
        assert_eq!(f(&["[x]", "y"]), vec!["[x]", "y"]);
    }
}
