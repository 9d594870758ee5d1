//! The streaming byte window is shared with the other record-oriented decoders: see
//! [`sysid_core::io`].

pub(crate) use sysid_core::io::LookaheadReader as Source;
