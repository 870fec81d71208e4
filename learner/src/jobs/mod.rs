//! The work behind the commands that the paper suite runs too: training a run of ours
//! ([`train`]), pretraining one network over many worlds ([`pretrain`]), training a peer
//! ([`peer`]), scoring a saved run ([`evaluate`]), and finding case files ([`cases`]). Commands validate flags, call these and print; the suite calls
//! them directly. Nothing here prints a report.

pub mod cases;
pub mod evaluate;
pub mod peer;
pub mod pretrain;
pub mod progress;
pub mod train;
