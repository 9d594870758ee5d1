//! `sysid vehicles create | list | show` and `sysid fleet summary | drift`: the fleet's
//! vehicles and its model statistics.

use anyhow::{Result, anyhow, bail};
use clap::{Args, Subcommand};
use serde_json::Value;

use crate::cmd_remote::{Conn, Session, out, out_json, page, paged};
use crate::remote::pb;
use crate::tables;

/// `sysid vehicles`.
#[derive(Args, Debug)]
pub struct VehiclesArgs {
    #[command(flatten)]
    conn: Conn,
    #[command(subcommand)]
    cmd: VehiclesCmd,
}

/// `sysid vehicles ...`.
#[derive(Subcommand, Debug)]
pub enum VehiclesCmd {
    /// Create a vehicle with its configuration.
    Create {
        /// The vehicle's name (letters, digits, `-`, `_`, `.`).
        name: String,
        /// Take-off mass (kg).
        #[arg(long)]
        mass_kg: Option<f64>,
        /// Battery, e.g. 4S 5000mAh.
        #[arg(long)]
        battery: Option<String>,
        /// Propellers, e.g. 10x4.5.
        #[arg(long)]
        propellers: Option<String>,
        /// Frame, e.g. quad-x 450.
        #[arg(long)]
        frame: Option<String>,
        /// Any other configuration KEY=VALUE (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        extra: Vec<String>,
    },
    /// List the fleet's vehicles.
    List,
    /// Show one vehicle.
    Show {
        /// The vehicle's name.
        name: String,
    },
}

/// `sysid fleet`.
#[derive(Args, Debug)]
pub struct FleetArgs {
    #[command(flatten)]
    conn: Conn,
    #[command(subcommand)]
    cmd: FleetCmd,
}

/// `sysid fleet ...`.
#[derive(Subcommand, Debug)]
pub enum FleetCmd {
    /// Per vehicle the latest version of a model name, and the fleet's mean, spread and outliers.
    Summary {
        /// The model name (e.g. roll).
        name: String,
    },
    /// Versions that moved a parameter beyond its uncertainty.
    Drift {
        /// Only this vehicle.
        #[arg(long)]
        vehicle: Option<String>,
        /// Only this model name.
        #[arg(long)]
        name: Option<String>,
    },
}

// ---------------------------------------------------------------------------------------------
// vehicles and fleet

pub(crate) async fn vehicles(a: VehiclesArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    match a.cmd {
        VehiclesCmd::Create {
            name,
            mass_kg,
            battery,
            propellers,
            frame,
            extra,
        } => {
            if let Some(m) = mass_kg
                && !(m.is_finite() && m > 0.0)
            {
                bail!("--mass-kg: the mass must be a positive number of kilograms, got {m}");
            }
            let extra = sysid_core::RawParams::parse_pairs(&extra)
                .map_err(|e| anyhow!("{}", e.to_string().replace("--param", "--set")))?;
            let v = s
                .client
                .create_vehicle(pb::CreateVehicleRequest {
                    name,
                    config: Some(pb::VehicleConfig {
                        mass_kg,
                        battery: battery.unwrap_or_default(),
                        propellers: propellers.unwrap_or_default(),
                        frame: frame.unwrap_or_default(),
                        extra: extra.0.into_iter().collect(),
                    }),
                })
                .await
                .map_err(|e| s.fail(e))?;
            print_vehicle(&s, &v)
        }
        VehiclesCmd::List => {
            let list = paged(None, |cursor| {
                let client = s.client.clone();
                async move {
                    let r = client
                        .list_vehicles(pb::ListVehiclesRequest {
                            page: page(&cursor),
                        })
                        .await?;
                    Ok((r.vehicles, r.next_cursor))
                }
            })
            .await
            .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&Value::Array(
                    list.iter().map(tables::vehicle_json).collect(),
                ))
            } else {
                out(&tables::vehicles_table(&list))
            }
        }
        VehiclesCmd::Show { name } => {
            let v = s
                .client
                .get_vehicle(pb::GetVehicleRequest { name })
                .await
                .map_err(|e| s.fail(e))?;
            print_vehicle(&s, &v)
        }
    }
}

fn print_vehicle(s: &Session, v: &pb::Vehicle) -> Result<()> {
    if s.json {
        out_json(&tables::vehicle_json(v))
    } else {
        out(&tables::vehicle_table(v))
    }
}

pub(crate) async fn fleet(a: FleetArgs) -> Result<()> {
    let s = Session::open(&a.conn).await?;
    match a.cmd {
        FleetCmd::Summary { name } => {
            let r = s
                .client
                .fleet_summary(pb::FleetSummaryRequest { name })
                .await
                .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&tables::summary_json(&r))
            } else {
                out(&tables::summary_table(&r))
            }
        }
        FleetCmd::Drift { vehicle, name } => {
            let r = s
                .client
                .list_drift(pb::ListDriftRequest {
                    vehicle: vehicle.unwrap_or_default(),
                    name: name.unwrap_or_default(),
                })
                .await
                .map_err(|e| s.fail(e))?;
            if s.json {
                out_json(&tables::drift_json(&r.drifts))
            } else {
                out(&tables::drift_table(&r.drifts))
            }
        }
    }
}
