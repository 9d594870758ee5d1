//! HTML building blocks: escaping, the page frame with its inline style sheet, number and size
//! formatting, and the responses every page shares (error pages, redirects).
//!
//! Every string that did not come from this file goes through [`esc`] (text and attribute
//! values alike, since it escapes both quote kinds) or [`seg`] (URL path segments) before it is
//! written into a page.

use std::fmt::Write as _;

use axum::http::header::{CACHE_CONTROL, CONTENT_TYPE, LOCATION, SET_COOKIE};
use axum::http::{HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

use crate::error::{ApiError, Code};

/// `s` with `& < > " '` replaced by entities: safe in element text and quoted attributes.
pub(crate) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            other => out.push(other),
        }
    }
    out
}

/// `s` percent-encoded as one URL path segment or query value (everything but the unreserved
/// characters of RFC 3986 is encoded, so `/`, `?`, `#` and `&` cannot change the URL's shape).
pub(crate) fn seg(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// A number for a table: 4 significant digits, scientific outside `1e-3 ..= 1e5`, `–` for a
/// value that is not finite.
pub(crate) fn num(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&a) {
        let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.3e}")
    }
}

/// `value ± std`, or the value alone when the estimator states no standard error.
pub(crate) fn pm(value: f64, std: Option<f64>) -> String {
    match std {
        Some(s) => format!("{} ± {}", num(value), num(s)),
        None => num(value),
    }
}

/// A byte count for people (`2.84 MiB`).
pub(crate) fn size(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.2} {}", UNITS[unit])
    }
}

/// An RFC 3339 instant shortened for a table (`2026-12-13 08:39:12 UTC`); other text as is.
pub(crate) fn when(rfc3339: &str) -> String {
    match rfc3339.split_once('T') {
        Some((date, rest)) => {
            let clock: String = rest.chars().take(8).collect();
            format!("{date} {clock} UTC")
        }
        None => rfc3339.to_string(),
    }
}

/// The inline style sheet: no fonts, images or scripts are fetched from anywhere.
const STYLE: &str = "\
:root{--fg:#1d232b;--muted:#5b6675;--line:#d8dee6;--bg:#f6f8fa;--accent:#0b5cad;--bad:#b3261e}\
*{box-sizing:border-box}\
body{margin:0;font:15px/1.45 system-ui,-apple-system,'Segoe UI',Roboto,sans-serif;color:var(--fg);background:#fff}\
header{display:flex;flex-wrap:wrap;gap:.5em 1.5em;align-items:center;padding:.6em 1.5em;background:var(--bg);border-bottom:1px solid var(--line)}\
header .brand{font-weight:700;font-size:1.15em;color:var(--fg);text-decoration:none}\
header nav{display:flex;gap:1em;align-items:center;margin-left:auto}\
header form{margin:0}\
main{padding:1em 1.5em 3em;max-width:1200px;overflow-wrap:anywhere}\
a{color:var(--accent)}\
h1{font-size:1.5em;margin:.4em 0}\
h2{font-size:1.2em;margin:1.4em 0 .4em;border-bottom:1px solid var(--line);padding-bottom:.2em}\
h3{font-size:1.05em;margin:1em 0 .3em}\
table{border-collapse:collapse;margin:.4em 0 1em;font-variant-numeric:tabular-nums;display:block;max-width:100%;overflow-x:auto}\
th,td{border:1px solid var(--line);padding:.25em .6em;text-align:left;vertical-align:top}\
th{background:var(--bg);font-weight:600}\
td.n{text-align:right;white-space:nowrap}\
.muted{color:var(--muted)}\
.flag{display:inline-block;padding:0 .45em;border-radius:.7em;font-size:.85em;font-weight:600;color:#fff;background:var(--bad)}\
.ok{color:#1a7f37}\
.verdict{display:inline-block;padding:0 .5em;border-radius:.7em;font-size:.85em;font-weight:600;color:#fff}\
.verdict.good{background:#1a7f37}.verdict.usable{background:#0b5cad}.verdict.poor{background:#9a6700}.verdict.useless{background:var(--bad)}\
.error{border:1px solid var(--bad);background:#fdf1f0;color:var(--bad);padding:.6em .9em;border-radius:4px;max-width:60em;white-space:pre-wrap}\
.notice{border:1px solid var(--line);background:var(--bg);padding:.6em .9em;border-radius:4px;max-width:60em}\
figure{margin:.6em 0 1.2em}\
figure svg{max-width:100%;height:auto;border:1px solid var(--line)}\
figcaption{color:var(--muted);font-size:.9em}\
.plots{display:flex;flex-wrap:wrap;gap:1em}\
.plots figure{flex:0 1 auto}\
form.box{display:grid;gap:.6em;max-width:34em;padding:1em;border:1px solid var(--line);border-radius:4px;background:var(--bg)}\
label{font-weight:600}\
input[type=text],input[type=password],select,textarea{font:inherit;padding:.3em .4em;width:100%}\
button{font:inherit;padding:.25em .9em;cursor:pointer}\
code{font-size:.92em}";

/// A whole HTML document: `title`, the header (fleet name and navigation when `fleet` is
/// known, i.e. someone is logged in) and `body`, which the caller built escaped.
pub(crate) fn document(title: &str, fleet: Option<&str>, body: &str) -> String {
    let mut out = String::with_capacity(body.len() + STYLE.len() + 1024);
    let _ = write!(
        out,
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width,initial-scale=1\">\
         <title>{} · sysid</title><style>{STYLE}</style></head><body><header>\
         <a class=\"brand\" href=\"/\">sysid</a>",
        esc(title)
    );
    if let Some(fleet) = fleet {
        let _ = write!(
            out,
            "<span>fleet <b id=\"fleet-name\">{}</b></span><nav><a href=\"/\">Fleet</a>\
             <a href=\"/jobs\">Jobs</a><a href=\"/upload\">Upload a log</a><form method=\"post\" action=\"/logout\">\
             <button type=\"submit\">Log out</button></form></nav>",
            esc(fleet)
        );
    }
    let _ = write!(out, "</header><main>{body}</main></body></html>");
    out
}

/// Headers every page carries. The content security policy forbids scripts and any request to
/// another origin, so even a string that escaped escaping could not run or phone home.
fn page_headers() -> [(HeaderName, HeaderValue); 5] {
    [
        (
            CONTENT_TYPE,
            HeaderValue::from_static("text/html; charset=utf-8"),
        ),
        (CACHE_CONTROL, HeaderValue::from_static("no-store")),
        (
            HeaderName::from_static("content-security-policy"),
            HeaderValue::from_static(
                "default-src 'none'; style-src 'unsafe-inline'; img-src 'self' data:; \
                 form-action 'self'; frame-ancestors 'none'; base-uri 'none'",
            ),
        ),
        (
            HeaderName::from_static("x-content-type-options"),
            HeaderValue::from_static("nosniff"),
        ),
        (
            HeaderName::from_static("referrer-policy"),
            HeaderValue::from_static("no-referrer"),
        ),
    ]
}

/// An HTML response with `status`.
pub(crate) fn respond(status: StatusCode, html: String) -> Response {
    (status, page_headers(), html).into_response()
}

/// A `200 OK` page.
pub(crate) fn ok(title: &str, fleet: Option<&str>, body: &str) -> Response {
    respond(StatusCode::OK, document(title, fleet, body))
}

/// The HTTP status of an API error code.
pub(crate) fn status_of(code: Code) -> StatusCode {
    StatusCode::from_u16(code.http()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
}

/// A short heading for an error page.
fn heading_of(code: Code) -> &'static str {
    match code {
        Code::NotFound => "Not found",
        Code::InvalidArgument => "Not accepted",
        Code::FailedPrecondition => "Cannot do that now",
        Code::AlreadyExists => "Already exists",
        Code::Unauthenticated => "Not logged in",
        Code::PermissionDenied => "Not allowed",
        Code::ResourceExhausted => "Too large",
        Code::Cancelled => "Cancelled",
        Code::Unavailable => "Unavailable",
        Code::Internal => "Server error",
    }
}

/// A message of the API (plain text that quotes names in backticks) as HTML: escaped, and
/// every `quoted` span as `<code>`, so no literal backtick reaches the page.
pub(crate) fn message(s: &str) -> String {
    let parts: Vec<&str> = s.split('`').collect();
    if parts.len().is_multiple_of(2) {
        // An unpaired backtick: show the text as it is.
        return esc(s);
    }
    parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i % 2 == 1 {
                format!("<code>{}</code>", esc(p))
            } else {
                esc(p)
            }
        })
        .collect()
}

/// An API error as HTML for a page: its message (see [`message`]), after the request field it
/// names when that is one a user typed.
pub(crate) fn error_html(e: &ApiError) -> String {
    match e.field.as_deref() {
        Some(f) if !f.is_empty() && f != "file" && f != "chunk" => {
            format!("<code>{}</code>: {}", esc(f), message(&e.message))
        }
        _ => message(&e.message),
    }
}

/// The page of a failed call: the error table's status, the message (which says what to do)
/// and a way back.
pub(crate) fn error_page(fleet: Option<&str>, e: &ApiError) -> Response {
    let heading = heading_of(e.code);
    let body = format!(
        "<h1>{heading}</h1><p class=\"error\" id=\"error\">{}</p>\
         <p><a href=\"/\">Back to the fleet</a></p>",
        error_html(e)
    );
    respond(status_of(e.code), document(heading, fleet, &body))
}

/// A `303 See Other` to `location` (a path this module built), optionally setting a cookie.
pub(crate) fn redirect(location: &str, cookie: Option<String>) -> Response {
    let mut resp = (
        StatusCode::SEE_OTHER,
        [(CACHE_CONTROL, HeaderValue::from_static("no-store"))],
    )
        .into_response();
    if let Ok(v) = HeaderValue::from_str(location) {
        resp.headers_mut().insert(LOCATION, v);
    }
    if let Some(c) = cookie
        && let Ok(v) = HeaderValue::from_str(&c)
    {
        resp.headers_mut().insert(SET_COOKIE, v);
    }
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_covers_markup_and_both_quotes() {
        assert_eq!(
            esc("<script>alert('x')</script> & \"q\""),
            "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt; &amp; &quot;q&quot;"
        );
        assert_eq!(seg("a b/c?d#e&f"), "a%20b%2Fc%3Fd%23e%26f");
        assert_eq!(seg("copter-171_x.y~"), "copter-171_x.y~");
    }

    #[test]
    fn numbers_keep_four_significant_digits() {
        assert_eq!(num(1.23456), "1.235");
        assert_eq!(num(-0.0123456), "-0.01235");
        assert_eq!(num(12345.6), "12346");
        assert_eq!(num(1.5e-7), "1.500e-7");
        assert_eq!(num(f64::NAN), "–");
        assert_eq!(pm(2.0, Some(0.25)), "2.000 ± 0.2500");
        assert_eq!(size(2_981_888), "2.84 MiB");
        assert_eq!(size(12), "12 B");
        assert_eq!(when("2026-12-13T08:39:12.345Z"), "2026-12-13 08:39:12 UTC");
    }
}
