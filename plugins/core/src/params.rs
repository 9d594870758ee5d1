//! Estimator parameters: the specs an estimator publishes and the raw `KEY=VALUE` pairs a user
//! gives, checked against those specs before any fit runs.
//!
//! Raw values stay strings until an estimator asks for them typed, so the CLI (`--param`), the
//! HTTP API and gRPC all hand the same thing to the same checks, and every error names the key.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The type and range of a parameter, as published in [`ParamSpec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ParamKind {
    /// An integer in `[min, max]`.
    Int {
        /// Smallest accepted value.
        min: i64,
        /// Largest accepted value.
        max: i64,
    },
    /// A comma list of integers in `[min, max]`, one per input (or one for all inputs).
    IntList {
        /// Smallest accepted element.
        min: i64,
        /// Largest accepted element.
        max: i64,
    },
    /// A finite real number in `[min, max]`.
    Float {
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
    /// One of a fixed set of words.
    Choice {
        /// The accepted words.
        options: Vec<String>,
    },
    /// `true` or `false`.
    Bool,
    /// A comma list of finite reals.
    FloatList,
}

/// One parameter an estimator takes: the row of its parameter table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// The key, e.g. `na`.
    pub name: String,
    /// Default as the user would type it; `None` when there is none (the estimator decides).
    pub default: Option<String>,
    /// Type and range.
    pub kind: ParamKind,
    /// One sentence: what it is for.
    pub doc: String,
}

impl ParamSpec {
    /// A spec row.
    pub fn new(name: &str, default: Option<&str>, kind: ParamKind, doc: &str) -> Self {
        ParamSpec {
            name: name.to_string(),
            default: default.map(str::to_string),
            kind,
            doc: doc.to_string(),
        }
    }

    /// Checks a raw value against the kind and range, without knowing what it will be used for.
    pub fn check_value(&self, raw: &str) -> Result<()> {
        let name = &self.name;
        match &self.kind {
            ParamKind::Int { min, max } => {
                parse_int(name, raw, *min, *max)?;
            }
            ParamKind::IntList { min, max } => {
                parse_int_list(name, raw, *min, *max)?;
            }
            ParamKind::Float { min, max } => {
                parse_float(name, raw, *min, *max)?;
            }
            ParamKind::FloatList => {
                parse_float_list(name, raw)?;
            }
            ParamKind::Choice { options } => {
                if !options.iter().any(|o| o == raw.trim()) {
                    return Err(Error::param(
                        name,
                        format!("`{raw}` is not one of {}", options.join("|")),
                    ));
                }
            }
            ParamKind::Bool => {
                parse_bool(name, raw)?;
            }
        }
        Ok(())
    }
}

fn parse_int(name: &str, raw: &str, min: i64, max: i64) -> Result<i64> {
    let v: i64 = raw
        .trim()
        .parse()
        .map_err(|_| Error::param(name, format!("`{raw}` is not a whole number")))?;
    if v < min || v > max {
        return Err(Error::param(
            name,
            format!("{v} is outside the accepted range {min}..={max}"),
        ));
    }
    Ok(v)
}

fn parse_int_list(name: &str, raw: &str, min: i64, max: i64) -> Result<Vec<i64>> {
    let parts: Vec<&str> = raw.split(',').collect();
    if parts.len() > 64 {
        return Err(Error::param(name, "more than 64 list elements"));
    }
    parts.iter().map(|p| parse_int(name, p, min, max)).collect()
}

fn parse_float(name: &str, raw: &str, min: f64, max: f64) -> Result<f64> {
    let v: f64 = raw
        .trim()
        .parse()
        .map_err(|_| Error::param(name, format!("`{raw}` is not a number")))?;
    if !v.is_finite() {
        return Err(Error::param(name, "must be a finite number"));
    }
    if v < min || v > max {
        return Err(Error::param(
            name,
            format!("{v} is outside the accepted range [{min}, {max}]"),
        ));
    }
    Ok(v)
}

fn parse_float_list(name: &str, raw: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = raw.split(',').collect();
    if parts.len() > 64 {
        return Err(Error::param(name, "more than 64 list elements"));
    }
    parts
        .iter()
        .map(|p| parse_float(name, p, f64::NEG_INFINITY, f64::INFINITY))
        .collect()
}

fn parse_bool(name: &str, raw: &str) -> Result<bool> {
    match raw.trim() {
        "true" | "1" | "yes" | "on" => Ok(true),
        "false" | "0" | "no" | "off" => Ok(false),
        other => Err(Error::param(
            name,
            format!("`{other}` is not true or false"),
        )),
    }
}

/// The `KEY=VALUE` pairs a user gave, in no particular order.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RawParams(pub BTreeMap<String, String>);

impl RawParams {
    /// No parameters: every default applies.
    pub fn new() -> Self {
        RawParams(BTreeMap::new())
    }

    /// Parses `KEY=VALUE` strings as the CLI's `--param` gives them.
    pub fn parse_pairs<S: AsRef<str>>(pairs: &[S]) -> Result<Self> {
        let mut map = BTreeMap::new();
        for pair in pairs {
            let pair = pair.as_ref();
            let Some((k, v)) = pair.split_once('=') else {
                return Err(Error::arg(
                    "--param",
                    format!("`{pair}` is not KEY=VALUE (e.g. --param na=2)"),
                ));
            };
            let k = k.trim();
            if k.is_empty() {
                return Err(Error::arg("--param", format!("`{pair}` has an empty key")));
            }
            if map.insert(k.to_string(), v.trim().to_string()).is_some() {
                return Err(Error::param(k, "given twice"));
            }
        }
        Ok(RawParams(map))
    }

    /// Sets one key (builder style, for tests and programmatic callers).
    pub fn with(mut self, key: &str, value: impl ToString) -> Self {
        self.0.insert(key.to_string(), value.to_string());
        self
    }

    /// The raw string for `key`, if given.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.0.get(key).map(String::as_str)
    }

    /// Refuses keys not in `specs` and values outside their spec's kind and range.
    pub fn check_against(&self, estimator: &str, specs: &[ParamSpec]) -> Result<()> {
        for (k, v) in &self.0 {
            match specs.iter().find(|s| &s.name == k) {
                Some(spec) => spec.check_value(v)?,
                None => {
                    return Err(Error::UnknownParam {
                        name: k.clone(),
                        estimator: estimator.to_string(),
                        known: specs
                            .iter()
                            .map(|s| s.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
            }
        }
        Ok(())
    }

    /// An integer, or `None` when not given. The range is the caller's.
    pub fn int(&self, key: &str, min: i64, max: i64) -> Result<Option<i64>> {
        self.get(key)
            .map(|v| parse_int(key, v, min, max))
            .transpose()
    }

    /// A non-negative integer as `usize`, or `None` when not given.
    pub fn usize(&self, key: &str, max: usize) -> Result<Option<usize>> {
        let max = i64::try_from(max).unwrap_or(i64::MAX);
        Ok(self
            .int(key, 0, max)?
            .map(|v| usize::try_from(v).unwrap_or(usize::MAX)))
    }

    /// A comma list of non-negative integers, or `None` when not given.
    pub fn usize_list(&self, key: &str, max: usize) -> Result<Option<Vec<usize>>> {
        let max = i64::try_from(max).unwrap_or(i64::MAX);
        self.get(key)
            .map(|v| {
                parse_int_list(key, v, 0, max).map(|l| {
                    l.into_iter()
                        .map(|x| usize::try_from(x).unwrap_or(usize::MAX))
                        .collect()
                })
            })
            .transpose()
    }

    /// A finite real in `[min, max]`, or `None` when not given.
    pub fn float(&self, key: &str, min: f64, max: f64) -> Result<Option<f64>> {
        self.get(key)
            .map(|v| parse_float(key, v, min, max))
            .transpose()
    }

    /// A comma list of finite reals, or `None` when not given.
    pub fn float_list(&self, key: &str) -> Result<Option<Vec<f64>>> {
        self.get(key).map(|v| parse_float_list(key, v)).transpose()
    }

    /// A boolean, or `None` when not given.
    pub fn bool(&self, key: &str) -> Result<Option<bool>> {
        self.get(key).map(|v| parse_bool(key, v)).transpose()
    }

    /// One of `options`, or `None` when not given.
    pub fn choice(&self, key: &str, options: &[&str]) -> Result<Option<String>> {
        self.get(key)
            .map(|v| {
                let v = v.trim();
                if options.contains(&v) {
                    Ok(v.to_string())
                } else {
                    Err(Error::param(
                        key,
                        format!("`{v}` is not one of {}", options.join("|")),
                    ))
                }
            })
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::new(
                "na",
                Some("2"),
                ParamKind::Int { min: 0, max: 50 },
                "A order",
            ),
            ParamSpec::new(
                "criterion",
                Some("aic"),
                ParamKind::Choice {
                    options: vec!["aic".into(), "bic".into()],
                },
                "order criterion",
            ),
        ]
    }

    #[test]
    fn unknown_key_is_refused_and_the_known_keys_are_listed() {
        let p = RawParams::new().with("nx", 3);
        let err = p.check_against("arx", &specs()).unwrap_err().to_string();
        assert!(
            err.contains("`nx`") && err.contains("na, criterion"),
            "{err}"
        );
    }

    #[test]
    fn negative_order_names_the_key_and_the_range() {
        let p = RawParams::new().with("na", -1);
        let err = p.check_against("arx", &specs()).unwrap_err();
        assert_eq!(err.field(), Some("na"));
        assert!(err.to_string().contains("0..=50"), "{err}");
    }

    #[test]
    fn pairs_without_equals_sign_are_refused() {
        let err = RawParams::parse_pairs(&["na2"]).unwrap_err().to_string();
        assert!(err.contains("KEY=VALUE"), "{err}");
    }

    #[test]
    fn non_finite_floats_are_refused() {
        let p = RawParams::new().with("lambda", "NaN");
        assert!(p.float("lambda", 0.0, 1e6).is_err());
        let p = RawParams::new().with("lambda", "inf");
        assert!(p.float("lambda", 0.0, f64::INFINITY).is_err());
    }
}
