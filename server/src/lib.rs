//! `sysid-server`: log storage, the job queue, versioned models and fleet tracking over gRPC
//! and HTTP.
//!
//! Placeholder: the server arrives with the server issue. It will be a library that takes a
//! listener, with a thin `sysid-server` binary.
