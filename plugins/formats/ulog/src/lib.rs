//! `sysid-format-ulog`: the PX4 ULog decoder plugin.
//!
//! Placeholder: the decoder arrives with the flight-log decoder issue. It will implement
//! [`sysid_core::Decoder`] and stream the file with memory bounded by the largest message.
