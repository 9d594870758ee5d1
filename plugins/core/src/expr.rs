//! Channel expressions: linear combinations of channels with constants, such as
//! `0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4` or `2*u - 1.5`.
//!
//! Grammar: `expr := ['+'|'-'] term (('+'|'-') term)*`, `term := factor ('*' factor)*`, where a
//! factor is a number or a channel name and a term holds at most one channel. A string that is
//! itself the name of a channel is always that channel, so names containing `-` or `*` still work.

use std::fmt;

use crate::error::{Error, Result};
use crate::log::FlightLog;

/// A parsed expression: `constant + sum(coef_i * channel_i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelExpr {
    /// `(coefficient, channel name)` pairs.
    pub terms: Vec<(f64, String)>,
    /// Constant added to the combination.
    pub constant: f64,
}

/// The unit of the expression `expr` in `log`: its channels' unit when every channel it
/// names has the same stated unit (coefficients are taken as dimensionless), else `None`.
pub fn unit_of(expr: &str, log: &crate::FlightLog) -> Option<String> {
    let e = ChannelExpr::parse(expr, log).ok()?;
    let mut unit: Option<&str> = None;
    for (_, name) in &e.terms {
        let u = log
            .channel(name)?
            .unit
            .as_deref()
            .filter(|u| !u.is_empty())?;
        match unit {
            None => unit = Some(u),
            Some(prev) if prev == u => {}
            Some(_) => return None,
        }
    }
    unit.map(str::to_string)
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Plus,
    Minus,
    Star,
    Num(f64),
    Name(String),
}

const MAX_EXPR_LEN: usize = 4096;

impl ChannelExpr {
    /// Parses `text`, resolving names against `log` (a whole-string channel name wins).
    pub fn parse(text: &str, log: &FlightLog) -> Result<Self> {
        let trimmed = text.trim();
        if trimmed.is_empty() {
            return Err(Error::arg("channel", "empty channel name or expression"));
        }
        if trimmed.len() > MAX_EXPR_LEN {
            return Err(Error::arg(
                "channel",
                format!("expression longer than {MAX_EXPR_LEN} characters"),
            ));
        }
        if let Some(c) = log.channel(trimmed) {
            return Ok(ChannelExpr {
                terms: vec![(1.0, c.name.clone())],
                constant: 0.0,
            });
        }
        let expr = Self::parse_syntax(trimmed)?;
        let mut resolved = Vec::with_capacity(expr.terms.len());
        for (coef, name) in expr.terms {
            let c = log.require(&name)?;
            resolved.push((coef, c.name.clone()));
        }
        Ok(ChannelExpr {
            terms: resolved,
            constant: expr.constant,
        })
    }

    /// Parses the syntax alone, without checking that the names exist.
    pub fn parse_syntax(text: &str) -> Result<Self> {
        let toks = tokenize(text)?;
        let bad = |why: &str| Error::arg("channel", format!("`{text}`: {why}"));
        let mut terms: Vec<(f64, String)> = Vec::new();
        let mut constant = 0.0;
        let mut i = 0;
        let mut sign = 1.0;
        let mut expect_term = true;
        while i < toks.len() {
            match &toks[i] {
                Tok::Plus | Tok::Minus if expect_term => {
                    if toks[i] == Tok::Minus {
                        sign = -sign;
                    }
                    i += 1;
                }
                Tok::Plus | Tok::Minus => {
                    sign = if toks[i] == Tok::Minus { -1.0 } else { 1.0 };
                    expect_term = true;
                    i += 1;
                }
                Tok::Star => return Err(bad("`*` without a left-hand factor")),
                Tok::Num(_) | Tok::Name(_) if !expect_term => {
                    return Err(bad("two terms without `+` or `-` between them"));
                }
                _ => {
                    let mut coef = sign;
                    let mut name: Option<String> = None;
                    loop {
                        match toks.get(i) {
                            Some(Tok::Num(v)) => coef *= v,
                            Some(Tok::Name(n)) => {
                                if name.is_some() {
                                    return Err(bad(
                                        "a product of two channels is not linear; use `+` or `-`",
                                    ));
                                }
                                name = Some(n.clone());
                            }
                            _ => return Err(bad("`*` must be followed by a number or a channel")),
                        }
                        i += 1;
                        if toks.get(i) == Some(&Tok::Star) {
                            i += 1;
                        } else {
                            break;
                        }
                    }
                    match name {
                        Some(n) => terms.push((coef, n)),
                        None => constant += coef,
                    }
                    sign = 1.0;
                    expect_term = false;
                }
            }
        }
        if expect_term {
            return Err(bad("ends with an operator"));
        }
        if terms.is_empty() {
            return Err(bad("names no channel"));
        }
        if !constant.is_finite() || terms.iter().any(|(c, _)| !c.is_finite()) {
            return Err(bad("a coefficient is not finite"));
        }
        Ok(ChannelExpr { terms, constant })
    }

    /// True when the expression is one channel with coefficient 1 and no constant.
    pub fn is_plain(&self) -> bool {
        self.terms.len() == 1 && self.terms[0].0 == 1.0 && self.constant == 0.0
    }
}

impl fmt::Display for ChannelExpr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_plain() {
            return write!(f, "{}", self.terms[0].1);
        }
        for (i, (c, n)) in self.terms.iter().enumerate() {
            let (sign, mag) = if *c < 0.0 { ("-", -c) } else { ("+", *c) };
            if i == 0 {
                if sign == "-" {
                    write!(f, "-")?;
                }
            } else {
                write!(f, " {sign} ")?;
            }
            if mag == 1.0 {
                write!(f, "{n}")?;
            } else {
                write!(f, "{mag}*{n}")?;
            }
        }
        if self.constant != 0.0 {
            let (sign, mag) = if self.constant < 0.0 {
                ("-", -self.constant)
            } else {
                ("+", self.constant)
            };
            write!(f, " {sign} {mag}")?;
        }
        Ok(())
    }
}

fn tokenize(text: &str) -> Result<Vec<Tok>> {
    let mut toks = Vec::new();
    let chars: Vec<char> = text.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        match c {
            '+' => toks.push(Tok::Plus),
            '-' => toks.push(Tok::Minus),
            '*' => toks.push(Tok::Star),
            _ => {
                let mut word = String::new();
                while i < chars.len() {
                    let c = chars[i];
                    if c.is_whitespace() || c == '*' {
                        break;
                    }
                    if (c == '+' || c == '-') && !is_exponent_prefix(&word) {
                        break;
                    }
                    word.push(c);
                    i += 1;
                }
                toks.push(match word.parse::<f64>() {
                    Ok(v) if starts_numeric(&word) => Tok::Num(v),
                    _ => Tok::Name(word),
                });
                continue;
            }
        }
        i += 1;
    }
    Ok(toks)
}

fn starts_numeric(w: &str) -> bool {
    w.starts_with(|c: char| c.is_ascii_digit() || c == '.')
}

/// `1e`, `2.5E`: the sign that follows belongs to the number.
fn is_exponent_prefix(word: &str) -> bool {
    let Some(stem) = word.strip_suffix(['e', 'E']) else {
        return false;
    };
    !stem.is_empty() && starts_numeric(stem) && stem.parse::<f64>().is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motor_mix_parses_into_four_terms() {
        let e = ChannelExpr::parse_syntax(
            "0.25*RCOU/Ch2 + 0.25*RCOU/Ch3 - 0.25*RCOU/Ch1 - 0.25*RCOU/Ch4",
        )
        .unwrap();
        assert_eq!(
            e.terms,
            vec![
                (0.25, "RCOU/Ch2".into()),
                (0.25, "RCOU/Ch3".into()),
                (-0.25, "RCOU/Ch1".into()),
                (-0.25, "RCOU/Ch4".into())
            ]
        );
        assert_eq!(e.constant, 0.0);
    }

    #[test]
    fn constants_exponents_and_indexed_names_parse() {
        let e = ChannelExpr::parse_syntax("-2e-1 * vehicle[0]/xyz[1] + 1.5 - u*3").unwrap();
        assert_eq!(
            e.terms,
            vec![(-0.2, "vehicle[0]/xyz[1]".into()), (-3.0, "u".into())]
        );
        assert_eq!(e.constant, 1.5);
    }

    #[test]
    fn malformed_expressions_are_refused_with_a_reason() {
        for bad in ["u +", "* u", "u v", "u * v", "3 + 4", "u * *"] {
            let err = ChannelExpr::parse_syntax(bad);
            assert!(err.is_err(), "{bad} parsed");
        }
    }
}
