//! The learner process's own instruments: what its parts observe as they work (the episode
//! log's syncs, checkpoints, gRPC calls, policy lag), for `/metrics` to expose. One set per
//! process, made on first use, so that the experiment loop records without knowing who, if
//! anyone, scrapes.

use ltlzero::transport::grpc::CallObserver;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use std::sync::LazyLock;

/// A gRPC call's labels.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct CallLabels {
    pub method: &'static str,
    pub code: &'static str,
}

/// An experiment's label.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ExperimentLabel {
    pub experiment: String,
}

fn lag_histogram() -> Histogram {
    // 0, 1, 2, 4, … 64 weights versions behind.
    Histogram::new([0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0])
}

/// The instruments; clones share their values.
#[derive(Debug)]
pub struct Instruments {
    /// Seconds each durable append to an episode log took (write and sync).
    pub log_sync_seconds: Histogram,
    /// Seconds each checkpoint took to write (and its log to compact).
    pub checkpoint_seconds: Histogram,
    /// gRPC calls by method and answer.
    pub grpc_calls: Family<CallLabels, Counter>,
    /// Policy lag of each ingested episode, in weights versions, by experiment.
    pub policy_lag: Family<ExperimentLabel, Histogram, fn() -> Histogram>,
}

/// This process's instruments.
pub static INSTRUMENTS: LazyLock<Instruments> = LazyLock::new(|| Instruments {
    // 100 µs to about 3 s.
    log_sync_seconds: Histogram::new(exponential_buckets(1e-4, 2.0, 15)),
    // 1 ms to about 30 s.
    checkpoint_seconds: Histogram::new(exponential_buckets(1e-3, 2.0, 15)),
    grpc_calls: Family::default(),
    policy_lag: Family::new_with_constructor(lag_histogram),
});

/// Counts the gRPC server's calls into [`Instruments::grpc_calls`].
#[derive(Debug)]
pub struct CallCounter;

impl CallObserver for CallCounter {
    fn call(&self, method: &'static str, code: &'static str) {
        INSTRUMENTS.grpc_calls.get_or_create(&CallLabels { method, code }).inc();
    }
}
