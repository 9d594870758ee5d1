//! `sysid-server`: the command line of the server (skeleton).

fn main() {}
