//! The effective config a shard's results depend on (the command line's overrides folded
//! in) and its hash: shards of one unit must agree on it, and `naohrl merge` finds the
//! pipeline step a merged unit completes by it.

use crate::config::Config;
use crate::robustness::RobustnessConfig;
use crate::stamp::hash_parts;
use crate::task::Stage;
use crate::train::Method;

/// A training unit's: `--episodes` and `--trials` folded in.
pub fn train(
    config: &Config,
    stage: Stage,
    method: Method,
    episodes: usize,
    trials: usize,
) -> (Config, String) {
    let mut config = config.clone();
    config.train.trials = trials;
    match stage {
        Stage::Uphill => config.train.episodes_uphill = episodes,
        Stage::Downhill => config.train.episodes_downhill = episodes,
        Stage::Rotating => config.train.episodes_rotating = episodes,
    }
    let hash = hash_parts(&[
        "train".into(),
        stage.name().into(),
        method.name().into(),
        config.to_toml(),
    ]);
    (config, hash)
}

/// The robustness unit's: `[robustness]` as the command line overrode it.
pub fn robustness(config: &Config, section: &RobustnessConfig) -> (Config, String) {
    let mut effective = config.clone();
    effective.robustness = section.clone();
    let hash = hash_parts(&["eval-robustness".to_string(), effective.to_toml()]);
    (effective, hash)
}
