//! `sysid models list | show | compare | export | history | watch`: the fleet's versioned
//! models.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use serde_json::Value;

use crate::cmd_remote::{
    Conn, PlotArgs, Session, out, out_json, page, paged, print_model, svg_path,
};
use crate::remote::pb;
use crate::tables;

/// `sysid models`.
#[derive(Args, Debug)]
pub struct ModelsArgs {
    #[command(flatten)]
    conn: Conn,
    #[command(subcommand)]
    cmd: ModelsCmd,
}

/// `sysid models ...`.
#[derive(Subcommand, Debug)]
pub enum ModelsCmd {
    /// List models.
    List {
        /// Only models of this vehicle.
        #[arg(long)]
        vehicle: Option<String>,
        /// Only models of this name (e.g. roll).
        #[arg(long)]
        name: Option<String>,
        /// At most this many models.
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Show one model: parameters, metrics, poles, residual tests.
    Show {
        /// The model's id.
        id: String,
        /// `--plot FILE.svg [--plot-kind KIND]`.
        #[command(flatten)]
        plot: PlotArgs,
    },
    /// One parameter across the versions of a vehicle's model.
    History {
        /// The vehicle.
        #[arg(long)]
        vehicle: String,
        /// The model name (e.g. roll).
        #[arg(long)]
        name: String,
        /// The parameter (e.g. a1).
        #[arg(long)]
        parameter: String,
        /// Also write an SVG plot of the history to this file.
        #[arg(long, value_name = "FILE.svg", value_parser = svg_path)]
        plot: Option<PathBuf>,
    },
    /// Two models' parameters side by side, with the change in standard errors.
    Compare {
        /// The first model's id.
        a: String,
        /// The second model's id.
        b: String,
    },
    /// Export a model for controller-design tools (server-side conversion).
    Export {
        /// The model's id.
        id: String,
        /// Export format.
        #[arg(long, value_parser = ["json", "matlab", "python", "csv"], default_value = "json")]
        format: String,
        /// Convert to continuous or discrete time first (zero-order hold).
        #[arg(long, value_parser = ["continuous", "discrete"])]
        to: Option<String>,
        /// Sample time (s) of a conversion to discrete time.
        #[arg(long, allow_negative_numbers = true)]
        ts: Option<f64>,
        /// Write to this file (or into this directory under the server's file name) instead of
        /// stdout.
        #[arg(short = 'o', long = "out", value_name = "FILE")]
        out: Option<PathBuf>,
    },
}

// ---------------------------------------------------------------------------------------------
// models

pub(crate) async fn models(a: ModelsArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    match a.cmd {
        ModelsCmd::List {
            vehicle,
            name,
            limit,
        } => {
            let vehicle = vehicle.unwrap_or_default();
            let name = name.unwrap_or_default();
            let models = paged(limit, |cursor| {
                let req = pb::ListModelsRequest {
                    vehicle: vehicle.clone(),
                    name: name.clone(),
                    page: page(&cursor),
                    include_series: false,
                };
                let client = s.client.clone();
                async move {
                    let r = client.list_models(req).await?;
                    Ok((r.models, r.next_cursor))
                }
            })
            .await
            .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&Value::Array(
                    models.iter().map(tables::model_json).collect(),
                ))
            } else {
                out(&tables::models_table(&models))
            }
        }
        ModelsCmd::Show { id, plot } => {
            let model = s
                .client
                .get_model(pb::GetModelRequest { model_id: id })
                .await
                .map_err(|e| s.fail(e))?;
            print_model(&model, s.json, &plot)
        }
        ModelsCmd::History {
            vehicle,
            name,
            parameter,
            plot,
        } => {
            let r = s
                .client
                .model_history(pb::ModelHistoryRequest {
                    vehicle,
                    name,
                    parameter: parameter.clone(),
                })
                .await
                .map_err(|e| s.fail(e))?;
            if let Some(path) = &plot {
                let points: Vec<sysid_plot::HistoryPoint> = r
                    .points
                    .iter()
                    .map(|p| sysid_plot::HistoryPoint {
                        version: p.version,
                        value: p.value,
                        std: p.std,
                    })
                    .collect();
                let svg = sysid_plot::history_plot(&points, &parameter, "")?;
                std::fs::write(path, svg)
                    .with_context(|| format!("cannot write `{}`", path.display()))?;
                eprintln!("wrote the history plot to {}", path.display());
            }
            if s.json {
                out_json(&tables::history_json(&r.points))
            } else {
                out(&tables::history_table(&parameter, &r.points))
            }
        }
        ModelsCmd::Compare { a: ma, b: mb } => {
            let r = s
                .client
                .compare_models(pb::CompareModelsRequest {
                    model_a: ma.clone(),
                    model_b: mb.clone(),
                })
                .await
                .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&tables::compare_json(&r))
            } else {
                out(&tables::compare_table(&ma, &mb, &r))
            }
        }
        ModelsCmd::Export {
            id,
            format,
            to,
            ts,
            out: target,
        } => {
            if let Some(ts) = ts
                && !(ts.is_finite() && ts > 0.0)
            {
                bail!("--ts: sample time must be a positive number of seconds, got {ts}");
            }
            let r = s
                .client
                .export_model(pb::ExportModelRequest {
                    model_id: id,
                    format,
                    to: to.unwrap_or_default(),
                    sample_time: ts,
                })
                .await
                .map_err(|e| s.fail(e))?;
            let Some(target) = target else {
                let mut stdout = std::io::stdout().lock();
                return match stdout.write_all(&r.content).and_then(|()| stdout.flush()) {
                    Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                        Err(anyhow!("cannot write to stdout: {e}"))
                    }
                    _ => Ok(()),
                };
            };
            let path = if target.is_dir() {
                target.join(Path::new(&r.file_name).file_name().unwrap_or_default())
            } else {
                target
            };
            std::fs::write(&path, &r.content)
                .with_context(|| format!("cannot write `{}`", path.display()))?;
            if s.json {
                out_json(&serde_json::json!({
                    "file": path.display().to_string(),
                    "content_type": r.content_type,
                    "bytes": r.content.len(),
                }))
            } else {
                out(&format!(
                    "wrote {} ({} bytes, {})\n",
                    path.display(),
                    r.content.len(),
                    r.content_type
                ))
            }
        }
    }
}
