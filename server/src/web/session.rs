//! Logging in with an API token: the login form, the session cookie and the extractor that
//! turns the cookie back into a [`Principal`] on every page.
//!
//! The cookie holds the token itself (`HttpOnly`, `SameSite=Strict`, `Secure` behind TLS), so
//! the page is exactly as powerful as the token and a revoked token logs the browser out on its
//! next request: every request authenticates afresh through [`App::authenticate`]. Strict
//! same-site cookies are not sent on requests started by other sites, which is what keeps the
//! page's forms (upload, log out) from being submitted by them.

use axum::Form;
use axum::extract::{FromRequestParts, Query, State};
use axum::http::header::COOKIE;
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use serde::Deserialize;

use super::html::{document, error_page, esc, redirect, respond, seg};
use crate::app::App;
use crate::auth::Principal;
use crate::error::{ApiError, Code};

/// Name of the session cookie.
pub(crate) const COOKIE_NAME: &str = "sysid_token";
/// Longest token accepted from the form (real tokens are 70 characters).
const MAX_TOKEN: usize = 512;

/// The logged-in caller of a page.
pub(crate) struct Session {
    /// Who the token belongs to.
    pub(crate) p: Principal,
}

impl Session {
    /// The fleet name for the page header.
    pub(crate) fn fleet(&self) -> Option<&str> {
        Some(self.p.fleet.as_str())
    }

    /// The error page of a failed call, with this session's header.
    pub(crate) fn error(&self, e: &ApiError) -> Response {
        error_page(self.fleet(), e)
    }
}

/// The session token from the request's `Cookie` headers.
pub(crate) fn cookie_token(headers: &HeaderMap) -> Option<&str> {
    headers
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == COOKIE_NAME)
        .map(|(_, v)| v.trim())
        .filter(|v| !v.is_empty())
}

/// Where to go after logging in: a local path only (never `//host` or another scheme), else `/`.
fn local_path(next: Option<&str>) -> String {
    match next {
        Some(n)
            if n.starts_with('/')
                && !n.starts_with("//")
                && !n.contains('\\')
                && n.len() <= 2048
                && !n.chars().any(char::is_control) =>
        {
            n.to_string()
        }
        _ => "/".to_string(),
    }
}

/// The redirect to the login page, remembering the page asked for.
fn to_login(parts: &Parts, clear: bool) -> Response {
    let asked = parts
        .uri
        .path_and_query()
        .map_or("/", |pq| pq.as_str())
        .to_string();
    let location = if asked == "/" {
        "/login".to_string()
    } else {
        format!("/login?next={}", seg(&asked))
    };
    redirect(&location, clear.then(clear_cookie))
}

/// A `Set-Cookie` value that removes the session cookie.
fn clear_cookie() -> String {
    format!("{COOKIE_NAME}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0")
}

impl FromRequestParts<App> for Session {
    type Rejection = Response;

    async fn from_request_parts(parts: &mut Parts, app: &App) -> Result<Self, Self::Rejection> {
        let Some(token) = cookie_token(&parts.headers) else {
            return Err(to_login(parts, false));
        };
        match app.authenticate(Some(token)).await {
            Ok(p) => Ok(Session { p }),
            // A revoked or unknown token: forget it and ask for another.
            Err(e) if e.code == Code::Unauthenticated => Err(to_login(parts, true)),
            Err(e) => Err(error_page(None, &e)),
        }
    }
}

/// Query of `GET /login`.
#[derive(Deserialize)]
pub(crate) struct LoginQuery {
    next: Option<String>,
}

/// Body of `POST /login`.
#[derive(Deserialize)]
pub(crate) struct LoginForm {
    #[serde(default)]
    token: String,
    #[serde(default)]
    next: Option<String>,
}

/// The login page, with `message` (already escaped HTML) above the form when given.
fn login_page(status: StatusCode, next: &str, message: Option<&str>) -> Response {
    let mut body = String::from(
        "<h1>Log in</h1><p>Paste an API token of your fleet. An admin creates one with \
         <code>sysid-server token create --fleet NAME --role read</code> (or <code>write</code> \
         to upload logs from this page).</p>",
    );
    if let Some(m) = message {
        body.push_str(&format!("<p class=\"error\" id=\"error\">{m}</p>"));
    }
    body.push_str(&format!(
        "<form class=\"box\" method=\"post\" action=\"/login\">\
         <label for=\"token\">API token</label>\
         <input type=\"password\" id=\"token\" name=\"token\" autocomplete=\"off\" \
          placeholder=\"sysid_…\" required autofocus>\
         <input type=\"hidden\" name=\"next\" value=\"{}\">\
         <button type=\"submit\" id=\"login\">Log in</button></form>",
        esc(next)
    ));
    respond(status, document("Log in", None, &body))
}

/// `GET /login`.
pub(crate) async fn login_form(Query(q): Query<LoginQuery>) -> Response {
    login_page(StatusCode::OK, &local_path(q.next.as_deref()), None)
}

/// `POST /login`: a good token sets the cookie and goes on to the page asked for; anything else
/// shows the form again with what was wrong (401).
pub(crate) async fn login(State(app): State<App>, Form(form): Form<LoginForm>) -> Response {
    let next = local_path(form.next.as_deref());
    let token = form.token.trim();
    let token = token.strip_prefix("Bearer ").unwrap_or(token).trim();
    let refuse = |why: &str| {
        login_page(
            StatusCode::UNAUTHORIZED,
            &next,
            Some(&format!(
                "That token was not accepted: {}",
                esc(why.trim_end_matches('.'))
            )),
        )
    };
    if token.is_empty() {
        return refuse("the token field is empty; paste the whole token (it starts with sysid_)");
    }
    if token.len() > MAX_TOKEN
        || !token
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return refuse(
            "a token is `sysid_` followed by hex digits, with no spaces or other characters; \
             paste it again",
        );
    }
    match app.authenticate(Some(token)).await {
        Ok(_) => {
            let secure = if app.config().tls_cert.is_some() {
                "; Secure"
            } else {
                ""
            };
            let cookie =
                format!("{COOKIE_NAME}={token}; HttpOnly; SameSite=Strict; Path=/{secure}");
            redirect(&next, Some(cookie))
        }
        Err(e) if e.code == Code::Unauthenticated => refuse(&e.message),
        Err(e) => error_page(None, &e),
    }
}

/// `GET` or `POST /logout`: forgets the cookie.
pub(crate) async fn logout() -> Response {
    redirect("/login", Some(clear_cookie()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn the_token_is_read_from_any_cookie_header_and_position() {
        let mut h = HeaderMap::new();
        h.append(COOKIE, HeaderValue::from_static("a=1"));
        h.append(
            COOKIE,
            HeaderValue::from_static("theme=dark; sysid_token=sysid_ab12 ; x=y"),
        );
        assert_eq!(cookie_token(&h), Some("sysid_ab12"));
        let mut empty = HeaderMap::new();
        empty.append(COOKIE, HeaderValue::from_static("sysid_token="));
        assert_eq!(cookie_token(&empty), None);
    }

    #[test]
    fn only_local_paths_are_followed_after_login() {
        assert_eq!(local_path(Some("/models/abc")), "/models/abc");
        for bad in ["//evil.example/x", "https://evil.example", "/\\evil", "x"] {
            assert_eq!(local_path(Some(bad)), "/", "{bad}");
        }
        assert_eq!(local_path(None), "/");
    }
}
