//! Transport benchmarks: messages/s, MB/s and one-way latency of iceoryx2 and of the gRPC
//! data plane on loopback, measured in one process (sender and receiver on their own
//! threads, so on two cores here). The gRPC figures are the real `Play` stream: episode
//! messages of the given size in, acknowledgements out, through a hub that acknowledges
//! at once — what the learner's transport costs before its own work.

use super::grpc::{self, ClientOptions, Hub, HubError, LearnerClient, ServerOptions};
use super::protocol::*;
use super::shm::{self, ShmError};
use crate::method::episode::{Episode, EpisodeStep};
use crate::product::ProductState;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// What one measurement gave.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Figures {
    pub transport: &'static str,
    pub message_bytes: usize,
    pub messages: usize,
    pub messages_per_second: f64,
    pub megabytes_per_second: f64,
    /// One-way latency of messages sent one at a time (µs).
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
}

impl Figures {
    fn new(transport: &'static str, bytes: usize, messages: usize, seconds: f64, mut latencies: Vec<f64>) -> Figures {
        latencies.sort_by(f64::total_cmp);
        let percentile = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
        Figures {
            transport,
            message_bytes: bytes,
            messages,
            messages_per_second: messages as f64 / seconds,
            megabytes_per_second: (messages * bytes) as f64 / seconds / 1e6,
            latency_p50_us: percentile(0.5),
            latency_p99_us: percentile(0.99),
        }
    }
}

/// iceoryx2: `count` messages of `bytes` as fast as they go, then `probes` one at a
/// time, the receiver asleep on the event between them.
pub fn shm(bytes: usize, count: usize, probes: usize) -> Result<Figures, ShmError> {
    let name = format!("bench-{:08x}", rand::random::<u32>());
    let epoch = Instant::now();
    let receiver = shm::BenchEnd::receiver(&name)?;
    let sender_name = name.clone();
    let sender = std::thread::spawn(move || -> Result<(), ShmError> {
        let sender = shm::BenchEnd::sender(&sender_name)?;
        let mut message = vec![7u8; bytes.max(16)];
        // Until the receiver has attached, samples can be lost: a handshake first.
        sender.handshake()?;
        for _ in 0..count {
            sender.send(&message)?;
        }
        for _ in 0..probes {
            std::thread::sleep(Duration::from_micros(500));
            let now = epoch.elapsed().as_nanos() as u64;
            message[..8].copy_from_slice(&now.to_le_bytes());
            sender.send(&message)?;
        }
        Ok(())
    });
    receiver.answer_handshake()?;
    let started = Instant::now();
    for _ in 0..count {
        receiver.receive_one()?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let mut latencies = Vec::with_capacity(probes);
    for _ in 0..probes {
        let message = receiver.receive_one()?;
        let sent = u64::from_le_bytes(message[..8].try_into().expect("8 bytes"));
        latencies.push((epoch.elapsed().as_nanos() as u64).saturating_sub(sent) as f64 / 1e3);
    }
    sender.join().expect("the sender thread")?;
    Ok(Figures::new("iceoryx2", bytes, count, seconds, latencies))
}

/// A hub that acknowledges every episode at once, and notes when each arrived.
pub(crate) struct AckingHub {
    pub(crate) link: ExperimentLink,
}

impl Hub for AckingHub {
    fn route(&self, _: Option<&str>) -> Result<ExperimentLink, HubError> {
        Ok(self.link.clone())
    }
    fn start(&self, _: StartRequest) -> Result<String, HubError> {
        Err(HubError::FailedPrecondition("a benchmark hub".into()))
    }
    async fn stop(&self, _: &str) -> Result<ExperimentStatus, HubError> {
        Err(HubError::FailedPrecondition("a benchmark hub".into()))
    }
    fn status(&self, _: Option<&str>) -> Result<Vec<ExperimentStatus>, HubError> {
        Ok(Vec::new())
    }
}

/// A link to a stand-in for the learner loop (a task on the current runtime) that accepts
/// every episode, after showing it to `seen`; and the sender of its weights.
pub(crate) fn acking_link(
    mailboxes: super::mailbox::Mailboxes,
    mut seen: impl FnMut(&EpisodeReport) + Send + 'static,
) -> (ExperimentLink, watch::Sender<WeightsUpdate>) {
    let (inbound, mut inbox) = mpsc::channel::<Inbound>(1024);
    let weights = WeightsUpdate { version: 0, safetensors: Arc::new(Vec::new()), last: false };
    let (weights_tx, weights_rx) = watch::channel(weights);
    tokio::spawn(async move {
        while let Some(message) = inbox.recv().await {
            if let Inbound::Episode { report, reply, .. } = message {
                seen(&report);
                let ack = Ack {
                    sequence: report.origin.sequence,
                    next_start: Some(0),
                    stop: false,
                    weights_version: 0,
                    accepted: true,
                    shared: Vec::new(),
                };
                let _ = reply.send(Ok(ack));
            }
        }
    });
    let budget = InboundBudget::new(InboundBudget::DEFAULT_BYTES);
    (ExperimentLink { experiment_id: "bench".into(), inbound, budget, weights: weights_rx, mailboxes }, weights_tx)
}

/// An episode whose encoding is about `bytes` long (each step is 28 bytes on the wire).
pub(crate) fn episode_of(bytes: usize, sequence: u64, stamp: u64) -> EpisodeReport {
    let step = EpisodeStep { state: ProductState { world: 3, dfa: 1 }, remaining: 7, policy: [0.25; 4] };
    EpisodeReport {
        origin: EpisodeOrigin {
            experiment_id: "bench".into(),
            actor_run_id: "bench".into(),
            sequence,
            weights_version: 0,
        },
        episode: Episode {
            start: 0,
            steps: vec![step; (bytes / 28).max(1)],
            success: true,
            search_steps: stamp,
            simulator_calls: 0,
            expansions: 0,
        },
        statistics: Vec::new(),
    }
}

/// gRPC: the `Play` stream, `count` episodes of about `bytes` pipelined, then `probes`
/// one at a time (one-way latency: sent by the client, taken by the hub).
pub fn grpc(bytes: usize, count: usize, probes: usize) -> Result<Figures, Box<dyn std::error::Error>> {
    let runtime = tokio::runtime::Runtime::new()?;
    runtime.block_on(async move {
        let epoch = Instant::now();
        let (latency_tx, mut latency_rx) = mpsc::unbounded_channel::<f64>();
        let (link, _weights_tx) = acking_link(Default::default(), move |report| {
            let sent = report.episode.search_steps;
            if sent > 0 {
                let _ = latency_tx.send((epoch.elapsed().as_nanos() as u64).saturating_sub(sent) as f64 / 1e3);
            }
        });
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let server =
            tokio::spawn(grpc::serve(Arc::new(AckingHub { link }), listener, ServerOptions::default(), async {
                let _ = stop_rx.await;
            }));
        let mut client = LearnerClient::connect(&ClientOptions::new(url)).await?;
        let template = episode_of(bytes, 0, 0);
        let (tx, mut rx) = client.play(template.clone()).await?;
        let started = Instant::now();
        let (burst_tx, burst_rx) = tokio::sync::oneshot::channel::<Instant>();
        let acks = tokio::spawn(async move {
            let (mut acks, mut burst) = (0, Some(burst_tx));
            while acks < count + probes {
                match rx.recv().await {
                    Some(Ok(ToActor::Ack(_))) => {
                        acks += 1;
                        if acks == count {
                            let _ = burst.take().map(|t| t.send(Instant::now()));
                        }
                    }
                    Some(Ok(_)) => {}
                    _ => break,
                }
            }
            acks
        });
        for i in 1..count {
            let mut report = template.clone();
            report.origin.sequence = i as u64;
            tx.send(report).await?;
        }
        let seconds = (burst_rx.await? - started).as_secs_f64();
        for i in 0..probes {
            tokio::time::sleep(Duration::from_micros(500)).await;
            let stamp = (epoch.elapsed().as_nanos() as u64).max(1);
            tx.send(episode_of(bytes, (count + i) as u64, stamp)).await?;
        }
        let acked = acks.await?;
        // A graceful shutdown would wait for this client's connection: end it first.
        drop((tx, client));
        let _ = stop_tx.send(());
        let _ = server.await;
        let mut latencies = Vec::new();
        while let Ok(l) = latency_rx.try_recv() {
            latencies.push(l);
        }
        if acked < count + probes || latencies.is_empty() {
            return Err(format!("only {acked} of {} acknowledgements", count + probes).into());
        }
        // Throughput in the bytes that actually went over the wire.
        let encoded = super::wire::encode_episode(&template).len();
        Ok(Figures::new("gRPC", encoded, count, seconds, latencies))
    })
}

#[cfg(test)]
mod tests {
    /// Both benchmarks deliver every message (the figures are computed from counts that
    /// are checked): a loopback round trip of each transport.
    #[test]
    fn both_transports_deliver_every_message() {
        let g = super::grpc(2_000, 50, 5).unwrap();
        assert_eq!(g.messages, 50);
        assert!(g.messages_per_second > 0.0 && g.latency_p50_us > 0.0);
        let s = super::shm(2_000, 50, 5).unwrap();
        assert!(s.messages_per_second > 0.0 && s.latency_p50_us > 0.0);
    }
}
