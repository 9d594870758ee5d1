//! Authentication and token calls.
//!
//! A bearer token is looked up by the SHA-256 of its secret (see [`crate::auth`]); the row
//! names the fleet and role. The principal is remembered for a second
//! ([`super::memo`]); revoking forgets every remembered token, so a revoked token fails the
//! very next call in this process, and within a second in another process sharing the
//! database.

use super::{App, new_id, now_rfc3339, pb};
use crate::auth::{Principal, Role, hash_token, new_secret};
use crate::error::{ApiError, ApiResult, Code};

/// Longest token label, in bytes.
const MAX_LABEL_BYTES: usize = 200;

#[derive(sqlx::FromRow)]
struct TokenRow {
    id: String,
    fleet_id: i64,
    fleet: String,
    role: String,
    label: String,
    created_at: String,
    revoked_at: Option<String>,
}

impl TokenRow {
    fn info(self) -> pb::TokenInfo {
        pb::TokenInfo {
            token_id: self.id,
            fleet: self.fleet,
            role: self.role,
            label: self.label,
            created_at: self.created_at,
            revoked_at: self.revoked_at.unwrap_or_default(),
        }
    }
}

/// The token columns with the fleet name, as a literal so queries stay static strings.
macro_rules! select_tokens {
    () => {
        "SELECT t.id, t.fleet_id, f.name AS fleet, t.role, t.label, t.created_at, \
         t.revoked_at FROM tokens t JOIN fleets f ON f.id = t.fleet_id"
    };
}

impl App {
    /// The principal of a bearer token: `Unauthenticated` when missing, unknown or revoked.
    /// A leading `Bearer ` (as in an HTTP `Authorization` header) is accepted and ignored.
    pub async fn authenticate(&self, token: Option<&str>) -> ApiResult<Principal> {
        let secret = token
            .map(str::trim)
            .map(|t| t.strip_prefix("Bearer ").unwrap_or(t).trim())
            .unwrap_or_default();
        if secret.is_empty() {
            return Err(ApiError::new(
                Code::Unauthenticated,
                "no API token: send `authorization: Bearer <token>` (gRPC metadata or HTTP \
                 header, or --token / SYSID_TOKEN in the CLI); the first token of a fleet comes \
                 from `sysid-server token create --fleet NAME --role admin`",
            ));
        }
        let hash = hash_token(secret);
        if let Some(p) = self.inner.memo.token(&hash) {
            return Ok(p);
        }
        let row = sqlx::query_as::<_, TokenRow>(concat!(select_tokens!(), " WHERE t.hash = ?"))
            .bind(&hash)
            .fetch_optional(&self.inner.db)
            .await?;
        let Some(row) = row else {
            return Err(ApiError::new(
                Code::Unauthenticated,
                "the API token is not known to this server: check that it was copied whole \
                 (it starts with `sysid_`) and that it belongs to this server, or ask a fleet \
                 admin for a new one",
            ));
        };
        if let Some(at) = &row.revoked_at {
            return Err(ApiError::new(
                Code::Unauthenticated,
                format!(
                    "the API token `{}` of fleet `{}` was revoked at {at}; ask a fleet admin for \
                     a new one",
                    row.id, row.fleet
                ),
            ));
        }
        let role = Role::parse(&row.role).map_err(|_| {
            ApiError::internal(format!("token `{}` has role `{}`", row.id, row.role))
        })?;
        let p = Principal {
            fleet_id: row.fleet_id,
            fleet: row.fleet,
            role,
            token_id: row.id,
        };
        self.inner.memo.put_token(hash, p.clone());
        Ok(p)
    }

    /// Creates the fleet `fleet` if needed and a token of `role` for it (the `token create`
    /// command; no principal: whoever can open the data directory is trusted).
    pub async fn bootstrap_token(
        &self,
        fleet: &str,
        role: Role,
        label: &str,
    ) -> ApiResult<pb::CreateTokenResponse> {
        check_fleet_name(fleet)?;
        check_label(label)?;
        sqlx::query(
            "INSERT INTO fleets (name, created_at) VALUES (?, ?) ON CONFLICT (name) DO NOTHING",
        )
        .bind(fleet)
        .bind(now_rfc3339())
        .execute(&self.inner.db)
        .await?;
        let fleet_id: i64 = sqlx::query_scalar("SELECT id FROM fleets WHERE name = ?")
            .bind(fleet)
            .fetch_one(&self.inner.db)
            .await?;
        self.insert_token(fleet_id, fleet, role, label).await
    }

    /// A new token of the caller's fleet (admin).
    pub async fn create_token(
        &self,
        p: &Principal,
        req: pb::CreateTokenRequest,
    ) -> ApiResult<pb::CreateTokenResponse> {
        p.require(Role::Admin)?;
        let role = Role::parse(req.role.trim())?;
        check_label(&req.label)?;
        self.insert_token(p.fleet_id, &p.fleet, role, &req.label)
            .await
    }

    /// Tokens of the caller's fleet, without secrets (admin), oldest first.
    pub async fn list_tokens(
        &self,
        p: &Principal,
        req: pb::ListTokensRequest,
    ) -> ApiResult<pb::ListTokensResponse> {
        let pb::ListTokensRequest {} = req;
        p.require(Role::Admin)?;
        let rows = sqlx::query_as::<_, TokenRow>(concat!(
            select_tokens!(),
            " WHERE t.fleet_id = ? ORDER BY t.created_at, t.id"
        ))
        .bind(p.fleet_id)
        .fetch_all(&self.inner.db)
        .await?;
        Ok(pb::ListTokensResponse {
            tokens: rows.into_iter().map(TokenRow::info).collect(),
        })
    }

    /// Revokes a token of the caller's fleet (admin); it stops working at once. Revoking a
    /// revoked token changes nothing and returns it with its first revocation time.
    pub async fn revoke_token(
        &self,
        p: &Principal,
        req: pb::RevokeTokenRequest,
    ) -> ApiResult<pb::TokenInfo> {
        p.require(Role::Admin)?;
        let id = req.token_id.trim();
        if id.is_empty() {
            return Err(ApiError::invalid(
                "token_id",
                "give the id of the token to revoke (ListTokens shows them)",
            ));
        }
        let revoked = sqlx::query(
            "UPDATE tokens SET revoked_at = ? WHERE id = ? AND fleet_id = ? AND revoked_at IS NULL",
        )
        .bind(now_rfc3339())
        .bind(id)
        .bind(p.fleet_id)
        .execute(&self.inner.db)
        .await;
        // Forget even when the write failed: it may have committed before the error.
        self.inner.memo.forget_tokens();
        revoked?;
        let row = sqlx::query_as::<_, TokenRow>(concat!(
            select_tokens!(),
            " WHERE t.id = ? AND t.fleet_id = ?"
        ))
        .bind(id)
        .bind(p.fleet_id)
        .fetch_optional(&self.inner.db)
        .await?;
        row.map(TokenRow::info)
            .ok_or_else(|| ApiError::not_found("token_id", "token", id))
    }

    async fn insert_token(
        &self,
        fleet_id: i64,
        fleet: &str,
        role: Role,
        label: &str,
    ) -> ApiResult<pb::CreateTokenResponse> {
        let secret = new_secret()?;
        let id = new_id();
        let created_at = now_rfc3339();
        sqlx::query(
            "INSERT INTO tokens (id, fleet_id, role, label, hash, created_at) \
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(&id)
        .bind(fleet_id)
        .bind(role.as_str())
        .bind(label)
        .bind(hash_token(&secret))
        .bind(&created_at)
        .execute(&self.inner.db)
        .await?;
        Ok(pb::CreateTokenResponse {
            info: Some(pb::TokenInfo {
                token_id: id,
                fleet: fleet.to_string(),
                role: role.as_str().to_string(),
                label: label.to_string(),
                created_at,
                revoked_at: String::new(),
            }),
            token: secret,
        })
    }
}

/// Fleet names follow the vehicle-name rule: 1 to 64 letters, digits, `-`, `_` or `.`.
fn check_fleet_name(name: &str) -> ApiResult<()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(ApiError::invalid(
            "fleet",
            format!(
                "fleet name `{}` must be 1 to 64 letters, digits, `-`, `_` or `.`",
                name.chars().take(80).collect::<String>()
            ),
        ))
    }
}

fn check_label(label: &str) -> ApiResult<()> {
    if label.len() > MAX_LABEL_BYTES || label.chars().any(char::is_control) {
        return Err(ApiError::invalid(
            "label",
            format!(
                "a label is at most {MAX_LABEL_BYTES} bytes of text without control characters"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::config::Config;

    async fn app(dir: &tempfile::TempDir) -> App {
        App::open(Config {
            data_dir: dir.path().into(),
            workers: 1,
            ..Config::default()
        })
        .await
        .unwrap()
    }

    fn message_of<T: std::fmt::Debug>(r: ApiResult<T>, code: Code) -> String {
        let e = r.unwrap_err();
        assert_eq!(e.code, code, "{e}");
        e.message
    }

    #[tokio::test]
    async fn bootstrap_token_authenticates_as_its_fleet_and_role() {
        let dir = tempfile::tempdir().unwrap();
        let app = app(&dir).await;
        let created = app
            .bootstrap_token("alpha", Role::Admin, "first")
            .await
            .unwrap();
        let p = app.authenticate(Some(&created.token)).await.unwrap();
        assert_eq!(p.fleet, "alpha");
        assert_eq!(p.role, Role::Admin);
        let info = created.info.unwrap();
        assert_eq!(p.token_id, info.token_id);
        assert_eq!(info.label, "first");
        // The same fleet is reused, and an HTTP-style header value works too.
        let again = app.bootstrap_token("alpha", Role::Read, "").await.unwrap();
        let q = app
            .authenticate(Some(&format!("Bearer {}", again.token)))
            .await
            .unwrap();
        assert_eq!((q.fleet_id, q.role), (p.fleet_id, Role::Read));
        // Only the hash is stored.
        let stored: Vec<u8> = sqlx::query_scalar("SELECT hash FROM tokens WHERE id = ?")
            .bind(&info.token_id)
            .fetch_one(app.db())
            .await
            .unwrap();
        assert_eq!(stored, hash_token(&created.token));
        assert_ne!(stored, created.token.as_bytes());
    }

    #[tokio::test]
    async fn missing_and_unknown_tokens_say_what_to_do() {
        let dir = tempfile::tempdir().unwrap();
        let app = app(&dir).await;
        let m = message_of(app.authenticate(None).await, Code::Unauthenticated);
        assert!(m.contains("token create"), "{m}");
        let m = message_of(app.authenticate(Some("  ")).await, Code::Unauthenticated);
        assert!(m.contains("Bearer"), "{m}");
        let m = message_of(
            app.authenticate(Some("sysid_00")).await,
            Code::Unauthenticated,
        );
        assert!(m.contains("not known"), "{m}");
    }

    #[tokio::test]
    async fn a_revoked_token_fails_at_once_and_stays_listed_with_its_time() {
        let dir = tempfile::tempdir().unwrap();
        let app = app(&dir).await;
        let admin = app.bootstrap_token("alpha", Role::Admin, "").await.unwrap();
        let admin_p = app.authenticate(Some(&admin.token)).await.unwrap();
        let writer = app
            .create_token(
                &admin_p,
                pb::CreateTokenRequest {
                    role: "write".into(),
                    label: "ci".into(),
                },
            )
            .await
            .unwrap();
        let writer_p = app.authenticate(Some(&writer.token)).await.unwrap();
        assert_eq!(writer_p.role, Role::Write);
        let id = writer.info.unwrap().token_id;

        let revoked = app
            .revoke_token(
                &admin_p,
                pb::RevokeTokenRequest {
                    token_id: id.clone(),
                },
            )
            .await
            .unwrap();
        assert!(!revoked.revoked_at.is_empty());
        let m = message_of(
            app.authenticate(Some(&writer.token)).await,
            Code::Unauthenticated,
        );
        assert!(m.contains("revoked") && m.contains(&id), "{m}");

        // Revoking again keeps the first time.
        let again = app
            .revoke_token(
                &admin_p,
                pb::RevokeTokenRequest {
                    token_id: id.clone(),
                },
            )
            .await
            .unwrap();
        assert_eq!(again.revoked_at, revoked.revoked_at);

        let list = app
            .list_tokens(&admin_p, pb::ListTokensRequest {})
            .await
            .unwrap()
            .tokens;
        assert_eq!(list.len(), 2);
        let listed = list.iter().find(|t| t.token_id == id).unwrap();
        assert_eq!(listed.revoked_at, revoked.revoked_at);
        assert_eq!(
            (listed.role.as_str(), listed.label.as_str()),
            ("write", "ci")
        );
        assert!(list.iter().all(|t| t.fleet == "alpha"));
    }

    #[tokio::test]
    async fn tokens_of_another_fleet_are_invisible_and_unrevocable() {
        let dir = tempfile::tempdir().unwrap();
        let app = app(&dir).await;
        let a = app.bootstrap_token("alpha", Role::Admin, "").await.unwrap();
        let b = app.bootstrap_token("bravo", Role::Admin, "").await.unwrap();
        let a_p = app.authenticate(Some(&a.token)).await.unwrap();
        let b_id = b.info.unwrap().token_id;

        let e = app
            .revoke_token(
                &a_p,
                pb::RevokeTokenRequest {
                    token_id: b_id.clone(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!(
            (e.code, e.field.as_deref()),
            (Code::NotFound, Some("token_id"))
        );
        // Still valid.
        assert_eq!(
            app.authenticate(Some(&b.token)).await.unwrap().fleet,
            "bravo"
        );
        let listed = app
            .list_tokens(&a_p, pb::ListTokensRequest {})
            .await
            .unwrap()
            .tokens;
        assert!(listed.iter().all(|t| t.token_id != b_id));
        assert_eq!(listed.len(), 1);
    }

    #[tokio::test]
    async fn only_admins_manage_tokens_and_bad_input_names_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let app = app(&dir).await;
        let w = app.bootstrap_token("alpha", Role::Write, "").await.unwrap();
        let w_p = app.authenticate(Some(&w.token)).await.unwrap();
        let req = pb::CreateTokenRequest {
            role: "read".into(),
            label: String::new(),
        };
        message_of(app.create_token(&w_p, req).await, Code::PermissionDenied);
        message_of(
            app.list_tokens(&w_p, pb::ListTokensRequest {}).await,
            Code::PermissionDenied,
        );
        message_of(
            app.revoke_token(
                &w_p,
                pb::RevokeTokenRequest {
                    token_id: w_p.token_id.clone(),
                },
            )
            .await,
            Code::PermissionDenied,
        );

        let a = app.bootstrap_token("alpha", Role::Admin, "").await.unwrap();
        let a_p = app.authenticate(Some(&a.token)).await.unwrap();
        let e = app
            .create_token(
                &a_p,
                pb::CreateTokenRequest {
                    role: "root".into(),
                    label: String::new(),
                },
            )
            .await
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("role"));
        let e = app
            .bootstrap_token("bad fleet/name", Role::Admin, "")
            .await
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("fleet"));
        let e = app
            .bootstrap_token("alpha", Role::Admin, &"x".repeat(500))
            .await
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("label"));
    }
}
