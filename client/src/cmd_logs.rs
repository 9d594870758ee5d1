//! `sysid logs list | show | channels`: the stored logs of the caller's fleet, as the HTTP API
//! (`GET /api/v1/logs`, `/api/v1/logs/{id}`, `/api/v1/logs/{id}/channels`) lists them.

use std::fmt::Write;

use crate::remote::pb;
use anyhow::Result;
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use crate::cmd_remote::{Conn, Session, out, out_json, page, paged};
use crate::tables::table;

/// `sysid logs`.
#[derive(Args, Debug)]
pub struct LogsArgs {
    #[command(flatten)]
    conn: Conn,
    #[command(subcommand)]
    cmd: LogsCmd,
}

/// `sysid logs ...`.
#[derive(Subcommand, Debug)]
pub enum LogsCmd {
    /// List the fleet's stored logs, newest first.
    List {
        /// Only the logs of this vehicle.
        #[arg(long)]
        vehicle: Option<String>,
    },
    /// Show one log: file, format, span, metadata, warnings and flight-mode segments.
    Show {
        /// The log's id (as `sysid upload` or `sysid logs list` printed it).
        id: String,
    },
    /// List one log's channels with counts, rates, units and spans.
    Channels {
        /// The log's id.
        id: String,
    },
}

/// Runs `sysid logs ...`.
pub async fn logs(a: LogsArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    match a.cmd {
        LogsCmd::List { vehicle } => {
            let vehicle = vehicle.unwrap_or_default();
            let list = paged(None, |cursor| {
                let client = s.client.clone();
                let vehicle = vehicle.clone();
                async move {
                    let r = client
                        .list_logs(pb::ListLogsRequest {
                            vehicle,
                            page: page(&cursor),
                            ..Default::default()
                        })
                        .await?;
                    Ok((r.logs, r.next_cursor))
                }
            })
            .await
            .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&Value::Array(list.iter().map(log_json).collect()))
            } else {
                out(&logs_table(&list))
            }
        }
        LogsCmd::Show { id } => {
            let log = s
                .client
                .get_log(pb::GetLogRequest { log_id: id })
                .await
                .map_err(|e| s.fail(e))?;
            if s.json {
                let mut v = log_json(&log);
                v["sha256"] = json!(log.sha256);
                v["warnings"] = json!(log.warnings);
                v["metadata"] = metadata(&log);
                out_json(&v)
            } else {
                out(&log_text(&log))
            }
        }
        LogsCmd::Channels { id } => {
            let r = s
                .client
                .list_channels(pb::ListChannelsRequest { log_id: id })
                .await
                .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&Value::Array(r.channels.iter().map(channel_json).collect()))
            } else {
                out(&channels_table(&r.channels))
            }
        }
    }
}

/// The decoder's metadata object of a stored log (`null` when it is not JSON).
fn metadata(log: &pb::Log) -> Value {
    serde_json::from_str(&log.metadata_json).unwrap_or(Value::Null)
}

/// `logs list --json` item.
pub fn log_json(l: &pb::Log) -> Value {
    json!({
        "log_id": l.log_id,
        "vehicle": l.vehicle,
        "file_name": l.file_name,
        "format": l.format,
        "bytes": l.bytes,
        "uploaded_at": l.uploaded_at,
        "start": l.start,
        "end": l.end,
        "channels": l.channel_count,
    })
}

/// `logs channels --json` item: the `channels --json` channel shape of DESIGN.md.
pub fn channel_json(c: &pb::ChannelInfo) -> Value {
    json!({
        "name": c.name,
        "samples": c.samples,
        "rate_hz": c.rate_hz,
        "unit": if c.unit.is_empty() { Value::Null } else { json!(c.unit) },
        "start": c.start,
        "end": c.end,
    })
}

fn span(start: f64, end: f64) -> String {
    format!("{start:.3}..{end:.3} s")
}

/// Logs as a table, one per row.
pub fn logs_table(logs: &[pb::Log]) -> String {
    if logs.is_empty() {
        return "no logs\n".into();
    }
    let rows: Vec<Vec<String>> = logs
        .iter()
        .map(|l| {
            vec![
                l.log_id.clone(),
                l.vehicle.clone(),
                l.file_name.clone(),
                l.format.clone(),
                span(l.start, l.end),
                l.channel_count.to_string(),
                l.uploaded_at.clone(),
            ]
        })
        .collect();
    table(
        &[
            "log", "vehicle", "file", "format", "span", "channels", "uploaded",
        ],
        &rows,
    )
}

/// One log in full: identity, span, metadata, warnings, mode segments.
pub fn log_text(l: &pb::Log) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "log: {}", l.log_id);
    let _ = writeln!(s, "vehicle: {}", l.vehicle);
    let _ = writeln!(
        s,
        "file: {} ({} bytes, sha256 {})",
        l.file_name, l.bytes, l.sha256
    );
    let _ = writeln!(s, "format: {}", l.format);
    let _ = writeln!(s, "span: {}", span(l.start, l.end));
    let _ = writeln!(
        s,
        "channels: {} (sysid logs channels {})",
        l.channel_count, l.log_id
    );
    let _ = writeln!(s, "uploaded: {}", l.uploaded_at);
    let md = metadata(l);
    for key in ["vehicle", "start_time", "origin"] {
        if let Some(v) = md[key].as_str() {
            let _ = writeln!(s, "log {}: {v}", key.replace('_', " "));
        }
    }
    if let Some(info) = md["info"].as_object() {
        for (k, v) in info {
            let _ = writeln!(s, "{k}: {}", v.as_str().unwrap_or_default());
        }
    }
    if let Some(p) = md["parameters"].as_object()
        && !p.is_empty()
    {
        let _ = writeln!(s, "parameters: {}", p.len());
    }
    for w in &l.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    if let Some(modes) = md["modes"].as_array() {
        for m in modes {
            let _ = writeln!(
                s,
                "mode {} {:.3}..{:.3} s",
                m["mode"].as_str().unwrap_or("?"),
                m["start"].as_f64().unwrap_or(f64::NAN),
                m["end"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    s
}

/// Channels as a table.
pub fn channels_table(channels: &[pb::ChannelInfo]) -> String {
    if channels.is_empty() {
        return "no channels\n".into();
    }
    let rows: Vec<Vec<String>> = channels
        .iter()
        .map(|c| {
            vec![
                c.name.clone(),
                c.samples.to_string(),
                c.rate_hz.map_or_else(|| "-".into(), |r| format!("{r:.1}")),
                if c.unit.is_empty() {
                    "-".into()
                } else {
                    c.unit.clone()
                },
                span(c.start, c.end),
            ]
        })
        .collect();
    table(&["channel", "samples", "rate Hz", "unit", "span"], &rows)
}
