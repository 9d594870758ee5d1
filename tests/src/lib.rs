//! `sysid-tests`: end-to-end tests driving a real server through the client library.
//!
//! Placeholder until the server exists; the command-line end-to-end tests live in
//! `client/tests/` because they only need the `sysid` binary.
