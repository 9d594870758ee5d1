//! What the MCAP decoder does to a channel's times, for the tests that compare a decoded log
//! with the one written to MCAP.
//!
//! One file included by path (`#[path] mod ...;`) by the integration tests of
//! `sysid-format-mcap` (real flights written and decoded again) and `sysid-plugins` (`sysid
//! convert`), which compare the same way: a crate of its own for one helper would cost a build
//! and a dependency for test code only.

use sysid_core::Channel;

/// The channel with the samples that repeat an earlier time stamp removed (the first kept),
/// as the MCAP decoder delivers channels: strictly increasing times.
pub fn strictly_increasing(c: &Channel) -> Channel {
    let mut time: Vec<f64> = Vec::new();
    let mut values = Vec::new();
    for (t, v) in c.time.iter().zip(&c.values) {
        if time.last().is_none_or(|last| t > last) {
            time.push(*t);
            values.push(*v);
        }
    }
    Channel {
        time: time.into(),
        values,
        ..c.clone()
    }
}
