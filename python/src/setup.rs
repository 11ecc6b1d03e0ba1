//! What every environment and evaluation is built from: the config (file and `--set`
//! strings, as the command line loads them), the platform a stage name or spec names, the
//! feedback baseline a residual acts on and the inputs the learner sees.

use std::path::PathBuf;

use naohrl::config::Config;
use naohrl::control::inputs::{LearnerInputs, ObservationExtra};
use naohrl::control::residual::ResidualSpec;
use naohrl::sim::PlatformSpec;
use naohrl::task::{BalanceEnv, Stage};
use pyo3::exceptions::PyValueError;
use pyo3::PyResult;

/// The baseline under a residual action, as Python asks for it.
#[derive(Debug, Clone)]
pub enum ResidualArg {
    /// The learner acts alone.
    Off,
    /// `train.residual_on_feedback`'s baseline: the stage's `[feedback.gains]`.
    FromConfig,
    /// Given gains (pitch, roll, rad/(m·step)) and offset limit (rad), e.g. an actor file's.
    Spec(ResidualSpec),
}

impl ResidualArg {
    /// From the native call's arguments: `from_config`, or a (pitch, roll, max offset) triple.
    pub fn new(from_config: bool, spec: Option<(f64, f64, f64)>) -> PyResult<ResidualArg> {
        match (from_config, spec) {
            (true, Some(_)) => Err(PyValueError::new_err(
                "residual_on_feedback: give True or a baseline, not both",
            )),
            (true, None) => Ok(ResidualArg::FromConfig),
            (false, None) => Ok(ResidualArg::Off),
            (false, Some((pitch, roll, max_offset))) => {
                // The actor file's own check (finite gains, a positive limit).
                let json = serde_json::json!({
                    "gains": {"pitch_rad_per_m_step": pitch, "roll_rad_per_m_step": roll},
                    "max_offset_rad": max_offset,
                });
                let spec = ResidualSpec::from_meta(Some(&json.to_string()))
                    .map_err(|e| PyValueError::new_err(format!("residual_on_feedback: {e}")))?
                    .expect("a metadata text was given");
                Ok(ResidualArg::Spec(spec))
            }
        }
    }
}

/// A loaded config with the platform and learner set-up of one environment kind.
pub struct Setup {
    pub config: Config,
    /// The stage's name, or the platform spec as given.
    pub stage: String,
    pub platform: PlatformSpec,
    pub residual: Option<ResidualSpec>,
    pub inputs: LearnerInputs,
}

/// Loads `config` (None: the embedded default) with `sets` applied.
pub fn load_config(config: Option<PathBuf>, sets: &[String]) -> PyResult<Config> {
    if let Some(path) = &config {
        if !path.exists() {
            return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                "config file {} does not exist",
                path.display()
            )));
        }
    }
    Config::load(config.as_deref(), sets).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The platform of a stage name (`[stages]`) or of a platform spec (`flat`, `pitch:7`, ...).
pub fn platform_of(config: &Config, stage: &str) -> PyResult<PlatformSpec> {
    let stage = stage.trim();
    if let Some(s) = Stage::ALL.into_iter().find(|s| s.name() == stage) {
        return Ok(config.stages.platform(s));
    }
    stage.parse().map_err(|e| {
        PyValueError::new_err(format!(
            "stage {stage:?} is neither uphill, downhill, rotating nor a platform spec: {e}"
        ))
    })
}

impl Setup {
    pub fn new(
        stage: &str,
        config: Option<PathBuf>,
        sets: &[String],
        residual: ResidualArg,
        observation_extras: Option<Vec<String>>,
    ) -> PyResult<Setup> {
        let config = load_config(config, sets)?;
        let platform = platform_of(&config, stage)?;
        let stage = stage.trim().to_string();
        let residual = match residual {
            ResidualArg::Off => None,
            ResidualArg::Spec(spec) => Some(spec),
            ResidualArg::FromConfig => Some(
                ResidualSpec::from_config(&config.feedback, &stage)
                    .map_err(|e| PyValueError::new_err(format!("residual_on_feedback: {e}")))?,
            ),
        };
        let inputs = match observation_extras {
            None => config.train.learner_inputs(),
            Some(names) => {
                let extras = names
                    .iter()
                    .map(|n| n.parse::<ObservationExtra>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| PyValueError::new_err(format!("observation_extras: {e}")))?;
                LearnerInputs::new(&extras)
                    .map_err(|e| PyValueError::new_err(format!("observation_extras: {e}")))?
            }
        };
        Ok(Setup {
            config,
            stage,
            platform,
            residual,
            inputs,
        })
    }

    /// A fresh balance environment on the platform.
    pub fn make_env(&self) -> PyResult<BalanceEnv> {
        self.config
            .env_spec()
            .make(self.platform)
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }
}
