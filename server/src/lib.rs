//! `sysid-server`: stores flight logs, runs the estimator plugins on them as durable jobs,
//! keeps every identified model as a numbered version with its metrics, and serves it all over
//! gRPC (`sysid.v1`, with health and reflection) and HTTP/JSON (`/api/v1`, with an OpenAPI
//! document) on one address.
//!
//! The server is a library: [`serve`] takes a bound listener, so tests start it on port 0.
//! The binary `sysid-server` only parses the command line. This crate holds no numerical or
//! format code: jobs run the same `sysid-plugins` registries as the CLI.

pub mod app;
pub mod auth;
pub mod blobs;
pub mod config;
pub mod demo;
pub mod error;
pub mod grpc;
pub mod http;
pub mod metrics;
pub mod serve;
pub mod store;
pub mod web;
pub mod worker;

pub use app::App;
pub use config::Config;
pub use error::{ApiError, ApiResult, Code};
pub use serve::{ServeError, Stopping, serve};
