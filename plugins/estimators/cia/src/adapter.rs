//! The object-safe [`Estimator`] adapter over raw `KEY=VALUE` parameters.

use sysid_core::{
    Dataset, Error, Estimator, EstimatorInfo, FitContext, FittedModel, RawParams, Result,
};

use crate::fit::{Cia, VERSION};
use crate::params::{CiaParams, ID, param_specs};

/// `cia` as a plugin: parses and checks raw parameters, runs [`Cia`], returns a
/// [`FittedModel`].
#[derive(Debug, Clone, Copy, Default)]
pub struct CiaEstimator;

impl CiaEstimator {
    fn typed(params: &RawParams) -> Result<Cia> {
        params.check_against(ID, &param_specs())?;
        Ok(Cia::new(CiaParams::from_raw(params)?.check()?))
    }
}

impl Estimator for CiaEstimator {
    fn info(&self) -> EstimatorInfo {
        EstimatorInfo {
            id: ID.to_string(),
            version: VERSION,
            summary: "continuous-time recursive identification (Gawthrop's CIA, paper 000): \
                      state-variable filters and a forgetting least-squares ODE; altitude \
                      template (K, Ku, g) or transfer function, with parameter trajectories"
                .to_string(),
            params: param_specs(),
        }
    }

    fn check_params(&self, params: &RawParams, n_inputs: usize) -> Result<()> {
        Self::typed(params)?;
        if n_inputs != 1 {
            return Err(Error::arg(
                "--input",
                format!(
                    "cia identifies a single-input model; {n_inputs} inputs were given: give \
                     exactly one --input (a channel expression can combine motor channels)"
                ),
            ));
        }
        Ok(())
    }

    fn fit(&self, data: &Dataset, params: &RawParams, ctx: &FitContext) -> Result<FittedModel> {
        let fitted = Self::typed(params)?.fit(data, ctx)?;
        Ok(fitted.to_fitted_model())
    }
}
