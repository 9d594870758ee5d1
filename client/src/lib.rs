//! `sysid-client`: the `sysid` command line and its library parts.
//!
//! What it is: the local commands (`channels`, `fit`) that need no server, and the
//! human-readable rendering of their results ([`render`]), and the typed gRPC client of a
//! sysid server ([`remote`]) with the remote commands built on it ([`cmd_remote`]: upload,
//! identify, jobs, models, vehicles, fleet; [`cmd_logs`]: logs), their `--json` shapes and tables ([`tables`]) and
//! the `sysid login` file ([`config_file`]). This crate never depends on `sysid-server`.

pub mod cmd_fleet;
pub mod cmd_logs;
pub mod cmd_models;
pub mod cmd_remote;
pub mod config_file;
pub mod dataset_args;
pub mod remote;
pub mod render;
pub mod tables;
