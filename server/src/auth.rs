//! Who is calling: API tokens, their roles and the fleet they are scoped to.
//!
//! A token is `sysid_` followed by 32 random bytes in hex. Only its SHA-256 is stored, so a
//! stolen database does not hand out working tokens; SHA-256 (not a slow password hash) is
//! right here because the secret has 256 bits of entropy and is checked on every call.

use sha2::{Digest, Sha256};

use crate::error::{ApiError, ApiResult, Code};

/// What a token may do. Ordered: each role may do everything the roles below it may.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Read logs, jobs, models and fleet statistics.
    Read,
    /// Also upload and delete logs, create vehicles, submit and cancel jobs.
    Write,
    /// Also create, list and revoke tokens of the fleet.
    Admin,
}

impl Role {
    /// Parses `read`, `write` or `admin`.
    pub fn parse(s: &str) -> ApiResult<Role> {
        match s {
            "read" => Ok(Role::Read),
            "write" => Ok(Role::Write),
            "admin" => Ok(Role::Admin),
            other => Err(ApiError::invalid(
                "role",
                format!("unknown role `{other}`; use read, write or admin"),
            )),
        }
    }

    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Read => "read",
            Role::Write => "write",
            Role::Admin => "admin",
        }
    }
}

/// An authenticated caller: one token of one fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// Database id of the fleet; every query is filtered by it.
    pub fleet_id: i64,
    /// Fleet name.
    pub fleet: String,
    /// The token's role.
    pub role: Role,
    /// The token's id (not its secret).
    pub token_id: String,
}

impl Principal {
    /// Refuses with `PermissionDenied` unless the token's role is at least `role`.
    pub fn require(&self, role: Role) -> ApiResult<()> {
        if self.role >= role {
            Ok(())
        } else {
            Err(ApiError::new(
                Code::PermissionDenied,
                format!(
                    "this call needs a {} token; the token given is {} for fleet `{}`",
                    role.as_str(),
                    self.role.as_str(),
                    self.fleet
                ),
            ))
        }
    }
}

/// The SHA-256 of a token secret, as stored.
pub fn hash_token(secret: &str) -> Vec<u8> {
    Sha256::digest(secret.as_bytes()).to_vec()
}

/// A new random token secret.
pub fn new_secret() -> ApiResult<String> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)
        .map_err(|e| ApiError::internal(format!("no system randomness for a token: {e}")))?;
    Ok(format!("sysid_{}", hex::encode(bytes)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_ordered_read_write_admin() {
        assert!(Role::Read < Role::Write && Role::Write < Role::Admin);
        let p = Principal {
            fleet_id: 1,
            fleet: "f".into(),
            role: Role::Write,
            token_id: "t".into(),
        };
        assert!(p.require(Role::Read).is_ok());
        assert_eq!(
            p.require(Role::Admin).map_err(|e| e.code),
            Err(Code::PermissionDenied)
        );
    }

    #[test]
    fn secrets_are_distinct_and_hash_to_32_bytes() {
        let a = new_secret().unwrap();
        let b = new_secret().unwrap();
        assert_ne!(a, b);
        assert_eq!(hash_token(&a).len(), 32);
        assert!(a.starts_with("sysid_") && a.len() == 6 + 64);
    }
}
