//! `naohrl._native`: the Rust half of the `naohrl` Python package. It wraps the root
//! crate's public API (`EnvSpec`, `BalanceEnv`, `control::run_episode`, the residual
//! composition, `PolicyController`, `Config::load`) and nothing else; the Gymnasium classes
//! and the numpy conversions are in Python (`naohrl/`).

mod actor;
mod core;
mod env;
mod evaluate;
mod setup;
mod workers;

use pyo3::prelude::*;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::NativeEnv>()?;
    m.add_class::<env::NativeVecEnv>()?;
    m.add_class::<actor::NativeActor>()?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate_actor, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate_spec, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate_callable, m)?)?;
    m.add("ACTION_DIM", naohrl::task::ACTION_DIM)?;
    m.add("STATE_DIM", naohrl::task::STATE_DIM)?;
    Ok(())
}
