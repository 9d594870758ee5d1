//! The fit flags `sysid fit` (local) and `sysid identify` (on the server) share: estimator,
//! channels, parameters, windows, flight mode, grid, detrending, interpolation and seed.
//!
//! What it is: one clap [`FitSpecArgs`] both commands flatten, so the two accept the same
//! flag names, spellings and defaults, and its two translations: [`FitSpecArgs::fit_request`]
//! for the local fit and [`FitSpecArgs::job_request`] for a job submission.
//!
//! What it is not: the flags of only one command (the log file and its decoding options,
//! `--json`, `--plot`, `--name`, `--vehicle`, `--wait`, the connection), which stay with that
//! command.
//!
//! `--detrend`, `--input-interp` and `--output-interp` have no clap default: the local fit
//! applies [`DEFAULT_DETREND`], [`DEFAULT_INPUT_INTERP`] and [`DEFAULT_OUTPUT_INTERP`], while a
//! job leaves an absent flag unset so the server applies its own defaults (the same ones).

use anyhow::Result;
use clap::{Args, ValueEnum};
use sysid_core::{DatasetSpec, Detrend, Interp, RawParams, Window};
use sysid_plugins::FitRequest;

use crate::remote::pb;

/// `--detrend` of a local fit when the flag is absent.
pub const DEFAULT_DETREND: Detrend = Detrend::None;
/// `--input-interp` of a local fit when the flag is absent.
pub const DEFAULT_INPUT_INTERP: Interp = Interp::Zoh;
/// `--output-interp` of a local fit when the flag is absent.
pub const DEFAULT_OUTPUT_INTERP: Interp = Interp::Linear;

// No doc comments on the variants: clap would turn them into per-value help and change the
// `[possible values: ...]` line of `--help` into a list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum DetrendArg {
    None,
    Mean,
    Linear,
}

impl DetrendArg {
    /// The name on the command line and on the wire.
    fn as_str(self) -> &'static str {
        match self {
            DetrendArg::None => "none",
            DetrendArg::Mean => "mean",
            DetrendArg::Linear => "linear",
        }
    }
}

impl From<DetrendArg> for Detrend {
    fn from(v: DetrendArg) -> Self {
        match v {
            DetrendArg::None => Detrend::None,
            DetrendArg::Mean => Detrend::Mean,
            DetrendArg::Linear => Detrend::Linear,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub(crate) enum InterpArg {
    Linear,
    Zoh,
}

impl InterpArg {
    /// The name on the command line and on the wire.
    fn as_str(self) -> &'static str {
        match self {
            InterpArg::Linear => "linear",
            InterpArg::Zoh => "zoh",
        }
    }
}

impl From<InterpArg> for Interp {
    fn from(v: InterpArg) -> Self {
        match v {
            InterpArg::Linear => Interp::Linear,
            InterpArg::Zoh => Interp::Zoh,
        }
    }
}

/// The fit flags shared by `sysid fit` and `sysid identify` (`#[command(flatten)]` it).
#[derive(Args, Clone, Debug)]
pub struct FitSpecArgs {
    /// Estimator id: arx, armax, oe, lse, cia, freq (see `sysid estimators`).
    #[arg(long)]
    method: String,
    /// Input channel or expression such as `0.25*RCOU/Ch2 - 0.25*RCOU/Ch1` (repeat for several).
    #[arg(long = "input", required = true)]
    inputs: Vec<String>,
    /// Output channel or expression.
    #[arg(long)]
    output: String,
    /// Estimator parameter KEY=VALUE (repeatable), e.g. --param na=2.
    #[arg(long = "param")]
    params: Vec<String>,
    /// Estimation window start (s).
    #[arg(long, allow_negative_numbers = true)]
    start: Option<f64>,
    /// Estimation window end (s).
    #[arg(long, allow_negative_numbers = true)]
    end: Option<f64>,
    /// Validation window start (s).
    #[arg(long, allow_negative_numbers = true)]
    validate_start: Option<f64>,
    /// Validation window end (s).
    #[arg(long, allow_negative_numbers = true)]
    validate_end: Option<f64>,
    /// Fit only the longest segment flown in this flight mode (e.g. ALT_HOLD, POSCTL).
    #[arg(long)]
    mode: Option<String>,
    /// The closed loop's external input (rate or attitude target, pilot stick), a channel or
    /// expression: arx, oe and freq then identify the plant without the feedback bias.
    #[arg(long)]
    reference: Option<String>,
    /// Fit the longest clean stretch of each window instead of only warning about ground
    /// time, extreme attitude, impacts, saturated inputs and output outliers.
    #[arg(long)]
    trim_unsafe: bool,
    /// Split at gaps longer than a few sample periods and fit the pieces as separate segments
    /// (each with its own initial conditions and detrending) instead of refusing the window.
    #[arg(long)]
    split_gaps: bool,
    /// Grid period (s); default the output channel's median period. For a local fit also the
    /// sample time of a file without a time column.
    #[arg(long, allow_negative_numbers = true)]
    ts: Option<f64>,
    /// Trend removed before fitting [default: none].
    #[arg(long, value_enum)]
    detrend: Option<DetrendArg>,
    /// How inputs are carried onto the grid [default: zoh].
    #[arg(long, value_enum)]
    input_interp: Option<InterpArg>,
    /// How the output is carried onto the grid [default: linear].
    #[arg(long, value_enum)]
    output_interp: Option<InterpArg>,
    /// Seed for estimators with random starts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl FitSpecArgs {
    /// `--ts`: the grid period, and for a local fit the sample time of a file without a time
    /// column.
    pub fn sample_time(&self) -> Option<f64> {
        self.ts
    }

    /// `--seed`.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The local fit's request, with the defaults of absent flags applied.
    ///
    /// # Errors
    /// A `--param` that is not `KEY=VALUE`.
    pub fn fit_request(&self) -> Result<FitRequest> {
        let params = RawParams::parse_pairs(&self.params)?;
        let mut spec = DatasetSpec::new(self.inputs.clone(), self.output.clone());
        spec.window = Window {
            start: self.start,
            end: self.end,
        };
        spec.sample_time = self.ts;
        spec.detrend = self.detrend.map_or(DEFAULT_DETREND, Detrend::from);
        spec.input_interp = self.input_interp.map_or(DEFAULT_INPUT_INTERP, Interp::from);
        spec.output_interp = self
            .output_interp
            .map_or(DEFAULT_OUTPUT_INTERP, Interp::from);
        spec.split_gaps = self.split_gaps;
        spec.reference = self.reference.clone();
        let validation = (self.validate_start.is_some() || self.validate_end.is_some())
            .then_some((self.validate_start, self.validate_end));
        Ok(FitRequest {
            method: self.method.clone(),
            params,
            spec,
            validation,
            mode: self.mode.clone(),
            trim_unsafe: self.trim_unsafe,
        })
    }

    /// The shared part of a job submission; `log_id`, `name` and `vehicle` are left empty for
    /// the caller. Absent `--detrend`/`--input-interp`/`--output-interp` stay `None` so the
    /// server applies its defaults.
    ///
    /// # Errors
    /// A `--param` that is not `KEY=VALUE`.
    pub(crate) fn job_request(&self) -> Result<pb::SubmitJobRequest> {
        let params = RawParams::parse_pairs(&self.params)?;
        let window = (self.start.is_some() || self.end.is_some()).then_some(pb::Window {
            start: self.start,
            end: self.end,
        });
        let validation =
            (self.validate_start.is_some() || self.validate_end.is_some()).then_some(pb::Window {
                start: self.validate_start,
                end: self.validate_end,
            });
        Ok(pb::SubmitJobRequest {
            estimator: self.method.clone(),
            params: params.0.into_iter().collect(),
            inputs: self.inputs.clone(),
            output: self.output.clone(),
            window,
            validation,
            sample_time: self.ts,
            mode: self.mode.clone().unwrap_or_default(),
            seed: self.seed,
            split_gaps: self.split_gaps,
            input_interp: self.input_interp.map(|v| v.as_str().to_string()),
            output_interp: self.output_interp.map(|v| v.as_str().to_string()),
            detrend: self.detrend.map(|v| v.as_str().to_string()),
            reference: self.reference.clone(),
            trim_unsafe: self.trim_unsafe,
            // Named rather than `..Default::default()` so that a new field of the request is
            // a compile error here, not a silently empty value.
            log_id: String::new(),
            name: String::new(),
            vehicle: String::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct T {
        #[command(flatten)]
        a: FitSpecArgs,
    }

    fn parse(extra: &[&str]) -> FitSpecArgs {
        let mut args = vec!["t", "--method", "arx", "--input", "u", "--output", "y"];
        args.extend_from_slice(extra);
        T::try_parse_from(args).unwrap().a
    }

    #[test]
    fn a_local_fit_without_grid_flags_gets_no_detrend_zoh_inputs_and_linear_output() {
        let r = parse(&[]).fit_request().unwrap();
        assert_eq!(r.spec.detrend, Detrend::None);
        assert_eq!(r.spec.input_interp, Interp::Zoh);
        assert_eq!(r.spec.output_interp, Interp::Linear);
        assert_eq!(r.validation, None);
        assert_eq!(parse(&[]).seed(), 0);
    }

    #[test]
    fn a_job_without_grid_flags_leaves_them_to_the_server() {
        let r = parse(&[]).job_request().unwrap();
        assert_eq!(r.detrend, None);
        assert_eq!(r.input_interp, None);
        assert_eq!(r.output_interp, None);
        assert_eq!(r.window, None);
        assert_eq!(r.seed, 0);
    }

    #[test]
    fn given_grid_flags_reach_both_requests_with_their_lowercase_names() {
        let a = parse(&[
            "--detrend",
            "mean",
            "--input-interp",
            "linear",
            "--output-interp",
            "zoh",
            "--ts",
            "0.01",
            "--start",
            "-2.5",
            "--validate-end",
            "9",
            "--seed",
            "3",
        ]);
        let f = a.fit_request().unwrap();
        assert_eq!(f.spec.detrend, Detrend::Mean);
        assert_eq!(f.spec.input_interp, Interp::Linear);
        assert_eq!(f.spec.output_interp, Interp::Zoh);
        assert_eq!(f.spec.sample_time, Some(0.01));
        assert_eq!(f.spec.window.start, Some(-2.5));
        assert_eq!(f.validation, Some((None, Some(9.0))));
        let j = a.job_request().unwrap();
        assert_eq!(j.detrend.as_deref(), Some("mean"));
        assert_eq!(j.input_interp.as_deref(), Some("linear"));
        assert_eq!(j.output_interp.as_deref(), Some("zoh"));
        assert_eq!(j.sample_time, Some(0.01));
        assert_eq!(j.seed, 3);
    }

    #[test]
    fn grid_flag_values_are_case_sensitive() {
        for (flag, value) in [
            ("--detrend", "Mean"),
            ("--detrend", "NONE"),
            ("--input-interp", "ZOH"),
            ("--output-interp", "Linear"),
        ] {
            let args = [
                "t", "--method", "arx", "--input", "u", "--output", "y", flag, value,
            ];
            let e = T::try_parse_from(args).err().unwrap().to_string();
            assert!(e.contains(flag), "{flag} {value}: {e}");
        }
    }
}
