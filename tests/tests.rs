//! Integration tests: run the real binary in a fresh temporary directory. One `mod` per area.

mod architecture;
mod badinput;
mod cli;
mod collect;
mod config;
mod faults;
mod hgp;
mod nn;
mod recording;
mod robustness;
mod run;
mod shard;
mod sim;
mod train;
mod util;
