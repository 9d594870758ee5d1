//! `sysid-client`: the `sysid` command line and its library parts.
//!
//! What it is: the local commands (`channels`, `fit`) that need no server, and the
//! human-readable rendering of their results ([`render`]). The typed gRPC client for the
//! remote commands arrives with the server issue; this crate never depends on `sysid-server`.

pub mod render;
