//! Authentication and token calls.
//!
//! (Skeleton: the logs helper replaces the stubs.)

use super::{App, pb, unimplemented};
use crate::auth::{Principal, Role};
use crate::error::ApiResult;

impl App {
    /// The principal of a bearer token: `Unauthenticated` when missing, unknown or revoked.
    pub async fn authenticate(&self, token: Option<&str>) -> ApiResult<Principal> {
        let _ = token;
        Err(unimplemented("authentication"))
    }

    /// Creates the fleet `fleet` if needed and a token of `role` for it (the `token create`
    /// command; no principal: whoever can open the data directory is trusted).
    pub async fn bootstrap_token(
        &self,
        fleet: &str,
        role: Role,
        label: &str,
    ) -> ApiResult<pb::CreateTokenResponse> {
        let _ = (fleet, role, label);
        Err(unimplemented("token create"))
    }

    /// A new token of the caller's fleet (admin).
    pub async fn create_token(
        &self,
        p: &Principal,
        req: pb::CreateTokenRequest,
    ) -> ApiResult<pb::CreateTokenResponse> {
        let _ = (p, req);
        Err(unimplemented("CreateToken"))
    }

    /// Tokens of the caller's fleet, without secrets (admin).
    pub async fn list_tokens(
        &self,
        p: &Principal,
        req: pb::ListTokensRequest,
    ) -> ApiResult<pb::ListTokensResponse> {
        let _ = (p, req);
        Err(unimplemented("ListTokens"))
    }

    /// Revokes a token of the caller's fleet (admin); it stops working at once.
    pub async fn revoke_token(
        &self,
        p: &Principal,
        req: pb::RevokeTokenRequest,
    ) -> ApiResult<pb::TokenInfo> {
        let _ = (p, req);
        Err(unimplemented("RevokeToken"))
    }
}
