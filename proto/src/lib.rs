//! `sysid-proto`: the gRPC API of sysid (package `sysid.v1`), generated from
//! `proto/sysid/v1/*.proto` by protox and tonic-prost-build at build time.
//!
//! This crate knows no domain types: the server and the client convert between these messages
//! and `sysid-core` types at their edges. It is also not a client: the typed client lives in
//! `sysid-client`.

/// Messages, clients and servers of package `sysid.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod v1 {
    tonic::include_proto!("sysid.v1");
}

/// The encoded `FileDescriptorSet` of every sysid `.proto`, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/sysid_descriptor.bin"));
