//! `sysid-client`: the `sysid` command line and its library parts.
//!
//! What it is: the local commands (`channels`, `fit`) that need no server, and the
//! human-readable rendering of their results ([`render`]), and the typed gRPC client of a
//! sysid server ([`remote`]). This crate never depends on `sysid-server`.

pub mod remote;
pub mod render;
