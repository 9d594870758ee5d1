//! `sysid-proto`: the gRPC API of sysid (package `sysid.v1`).
//!
//! Placeholder: the `.proto` files and their protox build arrive with the server issue.
//! This crate will know no domain types; the server and the client convert at their edges.
