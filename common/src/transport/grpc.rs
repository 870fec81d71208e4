//! The `Learner` gRPC service over tonic: actors join and stream episodes (acknowledged,
//! with new weights streamed back), people start, stop and watch experiments. Server
//! reflection and the standard health service come with it. With a token, every call of
//! the `Learner` service needs `authorization: Bearer <token>` (health and reflection stay
//! open, for probes). TLS is rustls.

use super::protocol::*;
use super::wire::{self, pb};
use pb::learner_server::{Learner, LearnerServer};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;
use subtle::ConstantTimeEq;
use tokio::sync::{mpsc, oneshot};
use tokio_stream::{Stream, StreamExt};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity, Server, ServerTlsConfig};
use tonic::{Code, Request, Response, Status, Streaming};

/// Largest message either side accepts (weights are megabytes; tonic's default is 4 MiB).
pub const MAX_MESSAGE_BYTES: usize = 256 << 20;
/// HTTP/2 flow-control windows: the defaults (64 KiB) throttle streaming to ~100 MB/s.
const STREAM_WINDOW: u32 = 16 << 20;
const CONNECTION_WINDOW: u32 = 64 << 20;
/// Unacknowledged episodes one Play stream may have inside the learner.
const STREAM_PIPELINE: usize = 64;
/// Episode streams a server keeps open at once (one per actor): each may hold a message
/// of up to the limit while tonic decodes it, so this bounds that memory too.
pub const MAX_STREAMS: usize = 4096;

/// Why a hub refused a request; each maps to one gRPC status code.
#[derive(Debug, thiserror::Error)]
pub enum HubError {
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    InvalidArgument(String),
    #[error("{0}")]
    FailedPrecondition(String),
    /// A limit of the learner's (experiments, Start requests at once, memory) is reached.
    #[error("{0}")]
    ResourceExhausted(String),
    #[error("{0}")]
    Internal(String),
}

impl From<HubError> for Status {
    fn from(e: HubError) -> Status {
        match e {
            HubError::NotFound(m) => Status::not_found(m),
            HubError::InvalidArgument(m) => Status::invalid_argument(m),
            HubError::FailedPrecondition(m) => Status::failed_precondition(m),
            HubError::ResourceExhausted(m) => Status::resource_exhausted(m),
            HubError::Internal(m) => Status::internal(m),
        }
    }
}

/// What the server serves: the learner's experiments.
pub trait Hub: Send + Sync + 'static {
    /// The running experiment `experiment_id`, or any running one for `None`.
    fn route(&self, experiment_id: Option<&str>) -> Result<ExperimentLink, HubError>;
    fn start(&self, request: StartRequest) -> Result<String, HubError>;
    fn stop(&self, experiment_id: &str) -> impl Future<Output = Result<ExperimentStatus, HubError>> + Send;
    /// One experiment, or all for `None`.
    fn status(&self, experiment_id: Option<&str>) -> Result<Vec<ExperimentStatus>, HubError>;
}

/// TLS material as PEM files' contents.
#[derive(Clone, Debug)]
pub struct ServerTls {
    pub cert_pem: Vec<u8>,
    pub key_pem: Vec<u8>,
}

/// How the server listens and whom it lets in.
#[derive(Debug)]
pub struct ServerOptions {
    pub token: Option<String>,
    pub tls: Option<ServerTls>,
    /// A second listener serving only the health service, in plain text.
    pub health: Option<tokio::net::TcpListener>,
    /// The largest message the server decodes or sends; a larger one is refused with
    /// `OUT_OF_RANGE` (tonic reads the length first, so it is never buffered).
    pub max_message_bytes: usize,
    /// Episode streams open at once; one more is refused with `RESOURCE_EXHAUSTED`, which
    /// an actor retries after its backoff.
    pub max_streams: usize,
    /// Told of every call's method and answer (for the learner's metrics).
    pub observer: Option<std::sync::Arc<dyn CallObserver>>,
}

/// Hears how every call to the server was answered: its method (`Join`, `Play`, `Start`,
/// `Stop`, `Status`, `List`; `unknown` for one refused before it was routed, such as a
/// call without the token) and its gRPC code in snake case (`ok`, `not_found`, …). A
/// `Play` stream counts once, as it opens.
pub trait CallObserver: Send + Sync + std::fmt::Debug {
    fn call(&self, method: &'static str, code: &'static str);
}

/// A gRPC code's name in snake case, as metrics label it.
pub fn code_name(code: tonic::Code) -> &'static str {
    use tonic::Code::*;
    match code {
        Ok => "ok",
        Cancelled => "cancelled",
        Unknown => "unknown",
        InvalidArgument => "invalid_argument",
        DeadlineExceeded => "deadline_exceeded",
        NotFound => "not_found",
        AlreadyExists => "already_exists",
        PermissionDenied => "permission_denied",
        ResourceExhausted => "resource_exhausted",
        FailedPrecondition => "failed_precondition",
        Aborted => "aborted",
        OutOfRange => "out_of_range",
        Unimplemented => "unimplemented",
        Internal => "internal",
        Unavailable => "unavailable",
        DataLoss => "data_loss",
        Unauthenticated => "unauthenticated",
    }
}

impl Default for ServerOptions {
    fn default() -> Self {
        ServerOptions {
            token: None,
            tls: None,
            health: None,
            max_message_bytes: MAX_MESSAGE_BYTES,
            max_streams: MAX_STREAMS,
            observer: None,
        }
    }
}

struct Service<H> {
    hub: std::sync::Arc<H>,
    /// A permit per open episode stream.
    streams: std::sync::Arc<tokio::sync::Semaphore>,
    /// Turns true when the server shuts down: episode streams end then, so that a
    /// graceful shutdown does not wait for actors to hang up.
    closing: tokio::sync::watch::Receiver<bool>,
    observer: Option<std::sync::Arc<dyn CallObserver>>,
}

impl<H> Service<H> {
    /// Tells the observer how `method` was answered, and passes the answer on.
    fn observed<T>(&self, method: &'static str, answer: Result<T, Status>) -> Result<T, Status> {
        if let Some(observer) = &self.observer {
            observer.call(method, code_name(answer.as_ref().map_or_else(|s| s.code(), |_| tonic::Code::Ok)));
        }
        answer
    }
}

fn checked<T>(result: Result<T, wire::WireError>, what: &str) -> Result<T, Status> {
    result.map_err(|e| {
        tracing::warn!(error = %e, "refused a malformed {what}");
        Status::invalid_argument(format!("{what}: {e}"))
    })
}

fn hub_error(e: HubError) -> Status {
    match &e {
        // Idle actors ask for work every second or so: not worth a warning.
        HubError::NotFound(_) => tracing::debug!(error = %e, "request refused"),
        _ => tracing::warn!(error = %e, "request refused"),
    }
    e.into()
}

type Outgoing = Pin<Box<dyn Stream<Item = Result<pb::LearnerMessage, Status>> + Send>>;

/// The answers, before the observer hears of them.
impl<H: Hub> Service<H> {
    async fn answer_join(&self, request: Request<pb::JoinRequest>) -> Result<Response<pb::JoinReply>, Status> {
        let join = wire::join_from_pb(request.into_inner());
        let link = self.hub.route(join.experiment_id.as_deref()).map_err(hub_error)?;
        let (reply, answer) = oneshot::channel();
        let gone = || Status::unavailable("the experiment has ended");
        link.inbound.send(Inbound::Join { request: join, reply }).await.map_err(|_| gone())?;
        let welcome = answer.await.map_err(|_| gone())?.map_err(|refusal| match refusal {
            // An actor told so stops (or waits for the next experiment).
            JoinRefusal::Ended(reason) => Status::failed_precondition(reason),
            // Worth a retry later (room for another actor), as actors retry this code.
            JoinRefusal::Refused(reason) => Status::resource_exhausted(reason),
        })?;
        Ok(Response::new(wire::welcome_to_pb(&welcome)))
    }

    async fn answer_play(&self, request: Request<Streaming<pb::Episode>>) -> Result<Response<Outgoing>, Status> {
        let open = self.streams.clone().try_acquire_owned().map_err(|_| {
            tracing::warn!("refused an episode stream: every stream is taken");
            Status::resource_exhausted("the learner has as many episode streams open as it takes; retry later")
        })?;
        let mut incoming = request.into_inner();
        let first = match incoming.message().await {
            Ok(Some(first)) => first,
            Ok(None) => return Err(Status::invalid_argument("an empty episode stream")),
            Err(status) => {
                tracing::warn!(error = %status, "refused an episode stream");
                return Err(status);
            }
        };
        let first = checked(wire::episode_from_pb(first), "episode")?;
        let link = self.hub.route(Some(&first.origin.experiment_id)).map_err(|e| {
            tracing::warn!(error = %e, actor = %first.origin.actor_run_id, "refused an episode stream");
            Status::from(e)
        })?;
        let actor = first.origin.actor_run_id.clone();
        // An actor that never joined in this process (the learner restarted) is told so by
        // its acknowledgements; nothing is posted for it meanwhile.
        let mailbox = link.mailboxes.get(&actor).unwrap_or_default();
        let (out, out_rx) = mpsc::channel::<Result<pb::LearnerMessage, Status>>(STREAM_PIPELINE + 4);
        // Replies come back in order: a bounded queue of pending acknowledgements.
        let (pending, mut pending_rx) = mpsc::channel::<oneshot::Receiver<Result<Ack, String>>>(STREAM_PIPELINE);
        let to_loop = link.clone();
        let out_reader = out.clone();
        tokio::spawn(async move {
            // The stream counts as open until its episodes stop coming.
            let _open = open;
            let mut next = Some(first);
            loop {
                let report = match next.take() {
                    Some(report) => report,
                    None => match incoming.message().await {
                        Ok(Some(message)) => match checked(wire::episode_from_pb(message), "episode") {
                            Ok(report) => report,
                            Err(status) => {
                                let _ = out_reader.send(Err(status)).await;
                                break;
                            }
                        },
                        Ok(None) => break,
                        Err(status) => {
                            // A broken connection (an actor killed) is only worth a note; a
                            // message too large or undecodable is refused, to the actor too.
                            if matches!(status.code(), Code::Cancelled | Code::Unknown | Code::Unavailable) {
                                tracing::info!(actor = %actor, error = %status, "episode stream broken");
                            } else {
                                tracing::warn!(actor = %actor, error = %status, "refused an episode stream");
                                let _ = out_reader.send(Err(status)).await;
                            }
                            break;
                        }
                    },
                };
                let Ok(answer) = to_loop.send_episode(Box::new(report)).await else { break };
                if pending.send(answer).await.is_err() {
                    break;
                }
            }
            let _ = to_loop.inbound.send(Inbound::Left { actor_run_id: actor }).await;
        });
        let out_acks = out.clone();
        tokio::spawn(async move {
            while let Some(answer) = pending_rx.recv().await {
                let message = match answer.await {
                    Ok(Ok(ack)) => {
                        Ok(pb::LearnerMessage { kind: Some(pb::learner_message::Kind::Ack(wire::ack_to_pb(&ack))) })
                    }
                    Ok(Err(reason)) => Err(Status::invalid_argument(reason)),
                    Err(_) => Err(Status::unavailable("the experiment has ended")),
                };
                let failed = message.is_err();
                if out_acks.send(message).await.is_err() || failed {
                    break;
                }
            }
        });
        let mut weights = link.weights.clone();
        let mut closing = self.closing.clone();
        tokio::spawn(async move {
            weights.mark_changed();
            loop {
                let kind = tokio::select! {
                    changed = weights.changed() => {
                        if changed.is_err() {
                            break;
                        }
                        // Cloned (an Arc) so that the encoding does not hold the loop's writer up.
                        let update = weights.borrow_and_update().clone();
                        pb::learner_message::Kind::Weights(wire::weights_to_pb(&update))
                    }
                    () = mailbox.posted() => {
                        let reports = mailbox.take();
                        if reports.is_empty() {
                            continue;
                        }
                        pb::learner_message::Kind::Shared(wire::shared_to_pb(&reports))
                    }
                    _ = out.closed() => break,
                    _ = async { closing.wait_for(|closing| *closing).await.is_ok() } => {
                        let _ = out.send(Err(Status::unavailable("the learner is shutting down"))).await;
                        break;
                    }
                };
                if out.send(Ok(pb::LearnerMessage { kind: Some(kind) })).await.is_err() {
                    break;
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(out_rx))))
    }

    async fn answer_start(&self, request: Request<pb::StartRequest>) -> Result<Response<pb::StartReply>, Status> {
        let r = request.into_inner();
        let request = StartRequest {
            case_toml: r.case_toml,
            case_name: r.case_name,
            settings: r.settings.into_iter().map(|s| (s.key, s.value)).collect(),
        };
        let hub = self.hub.clone();
        // Starting solves the task exactly: off the async threads.
        let id = tokio::task::spawn_blocking(move || hub.start(request))
            .await
            .map_err(|e| Status::internal(e.to_string()))?
            .map_err(hub_error)?;
        Ok(Response::new(pb::StartReply { experiment_id: id }))
    }

    async fn answer_stop(&self, request: Request<pb::StopRequest>) -> Result<Response<pb::StopReply>, Status> {
        let status = self.hub.stop(&request.into_inner().experiment_id).await.map_err(hub_error)?;
        Ok(Response::new(pb::StopReply { status: Some(wire::status_to_pb(&status)) }))
    }

    async fn answer_status(&self, request: Request<pb::StatusRequest>) -> Result<Response<pb::StatusReply>, Status> {
        let id = request.into_inner().experiment_id;
        let all = self.hub.status(Some(id.as_str()).filter(|id| !id.is_empty())).map_err(hub_error)?;
        Ok(Response::new(pb::StatusReply { experiments: all.iter().map(wire::status_to_pb).collect() }))
    }

    async fn answer_list(&self) -> Result<Response<pb::StatusReply>, Status> {
        let all = self.hub.status(None).map_err(hub_error)?;
        Ok(Response::new(pb::StatusReply { experiments: all.iter().map(wire::status_to_pb).collect() }))
    }
}

#[tonic::async_trait]
impl<H: Hub> Learner for Service<H> {
    type PlayStream = Outgoing;

    async fn join(&self, request: Request<pb::JoinRequest>) -> Result<Response<pb::JoinReply>, Status> {
        self.observed("Join", self.answer_join(request).await)
    }

    async fn play(&self, request: Request<Streaming<pb::Episode>>) -> Result<Response<Outgoing>, Status> {
        self.observed("Play", self.answer_play(request).await)
    }

    async fn start(&self, request: Request<pb::StartRequest>) -> Result<Response<pb::StartReply>, Status> {
        self.observed("Start", self.answer_start(request).await)
    }

    async fn stop(&self, request: Request<pb::StopRequest>) -> Result<Response<pb::StopReply>, Status> {
        self.observed("Stop", self.answer_stop(request).await)
    }

    async fn status(&self, request: Request<pb::StatusRequest>) -> Result<Response<pb::StatusReply>, Status> {
        self.observed("Status", self.answer_status(request).await)
    }

    async fn list(&self, _: Request<pb::ListRequest>) -> Result<Response<pb::StatusReply>, Status> {
        self.observed("List", self.answer_list().await)
    }
}

/// Serves `hub` on `listener` until `shutdown` resolves.
pub async fn serve<H: Hub>(
    hub: std::sync::Arc<H>,
    listener: tokio::net::TcpListener,
    options: ServerOptions,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let token = options.token.map(|t| format!("Bearer {t}"));
    let observer = options.observer.clone();
    let authorise = move |request: Request<()>| -> Result<Request<()>, Status> {
        let Some(expected) = &token else { return Ok(request) };
        let refused = match request.metadata().get("authorization").map(|v| v.as_bytes()) {
            // In constant time: how long a guess matched must not show in the answer's time.
            Some(given) if bool::from(given.ct_eq(expected.as_bytes())) => return Ok(request),
            Some(_) => {
                tracing::warn!("refused a call with a wrong token");
                Status::unauthenticated("wrong bearer token")
            }
            None => {
                tracing::warn!("refused a call without a token");
                Status::unauthenticated("this learner needs `authorization: Bearer <token>`")
            }
        };
        if let Some(observer) = &observer {
            observer.call("unknown", code_name(refused.code()));
        }
        Err(refused)
    };
    let (closing_tx, closing) = tokio::sync::watch::channel(false);
    let shutdown = async move {
        shutdown.await;
        let _ = closing_tx.send(true);
    };
    let health_closing = closing.clone();
    let streams = std::sync::Arc::new(tokio::sync::Semaphore::new(options.max_streams));
    let learner = LearnerServer::new(Service { hub, streams, closing, observer: options.observer })
        .max_decoding_message_size(options.max_message_bytes)
        .max_encoding_message_size(options.max_message_bytes);
    // Every service on this port needs the token; only the probe listener below answers
    // health checks without one (it serves nothing else).
    let learner = InterceptedService::new(learner, authorise.clone());
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<LearnerServer<Service<H>>>().await;
    if let Some(listener) = options.health {
        let mut closing = health_closing.clone();
        let probes = Server::builder().add_service(health_service.clone()).serve_with_incoming_shutdown(
            tokio_stream::wrappers::TcpListenerStream::new(listener),
            async move {
                let _ = closing.wait_for(|c| *c).await;
            },
        );
        tokio::spawn(async move {
            if let Err(e) = probes.await {
                tracing::error!(error = %e, "the health listener failed");
            }
        });
    }
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::DESCRIPTOR)
        .build_v1()
        .expect("the embedded descriptor set is valid");
    let mut server = Server::builder()
        // A vanished actor (power, network) is noticed and its starts handed out again.
        .http2_keepalive_interval(Some(Duration::from_secs(10)))
        .http2_keepalive_timeout(Some(Duration::from_secs(10)))
        .initial_stream_window_size(STREAM_WINDOW)
        .initial_connection_window_size(CONNECTION_WINDOW)
        .tcp_nodelay(true);
    if let Some(tls) = options.tls {
        server = server.tls_config(ServerTlsConfig::new().identity(Identity::from_pem(tls.cert_pem, tls.key_pem)))?;
    }
    let mut closed = health_closing;
    let served = server
        .add_service(InterceptedService::new(health_service, authorise.clone()))
        .add_service(InterceptedService::new(reflection, authorise))
        .add_service(learner)
        .serve_with_incoming_shutdown(tokio_stream::wrappers::TcpListenerStream::new(listener), shutdown);
    // A graceful shutdown waits for every connection to close, and one whose peer went
    // silent (a cut link, a client that no longer polls) only closes when keepalive gives
    // up, 20 s on: past a short grace the remaining connections are dropped.
    let grace = async {
        let _ = closed.wait_for(|c| *c).await;
        tokio::time::sleep(SHUTDOWN_GRACE).await;
    };
    tokio::select! {
        served = served => served,
        () = grace => {
            tracing::info!(grace = ?SHUTDOWN_GRACE, "connections still open after the grace period are dropped");
            Ok(())
        }
    }
}

/// How long a shutting-down server waits for open connections to close.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

/// How a client reaches a learner.
#[derive(Clone, Debug)]
pub struct ClientOptions {
    /// `http://host:port` or `https://host:port`.
    pub url: String,
    pub token: Option<String>,
    /// PEM of the CA that signed the learner's certificate (for https).
    pub tls_ca_pem: Option<Vec<u8>>,
    /// The name the certificate is for, when it is not the URL's host.
    pub tls_domain: Option<String>,
    pub connect_timeout: Duration,
}

impl ClientOptions {
    pub fn new(url: impl Into<String>) -> ClientOptions {
        ClientOptions {
            url: url.into(),
            token: None,
            tls_ca_pem: None,
            tls_domain: None,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

/// Why a call failed: the connection or the learner's refusal.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("cannot reach the learner at {url}: {reason}")]
    Connect { url: String, reason: String },
    #[error("the learner refused: {}: {}", .0.code(), .0.message())]
    Refused(Status),
    /// Not the error's source: the message already says it, and a chain would repeat it.
    #[error("the learner sent a malformed reply: {0}")]
    Wire(wire::WireError),
}

impl From<wire::WireError> for ClientError {
    fn from(error: wire::WireError) -> Self {
        ClientError::Wire(error)
    }
}

impl ClientError {
    /// Whether retrying later may help (the learner is down or restarting).
    ///
    /// Anything but a refusal of this client itself (a bad token, a malformed message, an
    /// unknown method) or a malformed reply: a broken connection shows as Unavailable,
    /// Unknown, Cancelled, Internal or DeadlineExceeded, depending on where it broke.
    pub fn is_transient(&self) -> bool {
        use tonic::Code;
        match self {
            ClientError::Connect { .. } => true,
            ClientError::Refused(s) => !matches!(
                s.code(),
                Code::Unauthenticated | Code::PermissionDenied | Code::InvalidArgument | Code::Unimplemented
            ),
            ClientError::Wire(_) => false,
        }
    }
}

type Intercepted = tonic::service::interceptor::InterceptedService<Channel, Authorisation>;

/// Adds the bearer token to every call.
#[derive(Clone)]
pub struct Authorisation(Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for Authorisation {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(value) = &self.0 {
            request.metadata_mut().insert("authorization", value.clone());
        }
        Ok(request)
    }
}

/// A connection to a learner.
#[derive(Clone)]
pub struct LearnerClient {
    inner: pb::learner_client::LearnerClient<Intercepted>,
}

impl LearnerClient {
    pub async fn connect(options: &ClientOptions) -> Result<LearnerClient, ClientError> {
        let connect_error = |reason: String| ClientError::Connect { url: options.url.clone(), reason };
        let mut endpoint = Endpoint::from_shared(options.url.clone())
            .map_err(|e| connect_error(e.to_string()))?
            .connect_timeout(options.connect_timeout)
            // A cut link shows as missed pings within ~10 s, not a stream silent forever.
            .http2_keep_alive_interval(Duration::from_secs(5))
            .keep_alive_timeout(Duration::from_secs(5))
            .keep_alive_while_idle(true)
            .initial_stream_window_size(STREAM_WINDOW)
            .initial_connection_window_size(CONNECTION_WINDOW)
            .tcp_nodelay(true);
        if let Some(ca) = &options.tls_ca_pem {
            let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
            if let Some(domain) = &options.tls_domain {
                tls = tls.domain_name(domain.clone());
            }
            endpoint = endpoint.tls_config(tls).map_err(|e| connect_error(e.to_string()))?;
        }
        let channel = endpoint.connect().await.map_err(|e| connect_error(message_chain(&e)))?;
        let token = match &options.token {
            Some(t) => Some(format!("Bearer {t}").parse().map_err(|_| connect_error("the token is not ASCII".into()))?),
            None => None,
        };
        let inner = pb::learner_client::LearnerClient::with_interceptor(channel, Authorisation(token))
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        Ok(LearnerClient { inner })
    }

    pub async fn join(&mut self, join: &JoinRequest) -> Result<Welcome, ClientError> {
        let reply = self.inner.join(wire::join_to_pb(join)).await.map_err(ClientError::Refused)?;
        Ok(wire::welcome_from_pb(reply.into_inner())?)
    }

    /// Opens the episode stream: send reports into the returned sender; acknowledgements,
    /// weights and other actors' statistics arrive on the receiver (an error ends it).
    pub async fn play(
        &mut self,
        first: EpisodeReport,
    ) -> Result<(mpsc::Sender<EpisodeReport>, mpsc::Receiver<Result<ToActor, ClientError>>), ClientError> {
        let (tx, rx) = mpsc::channel::<EpisodeReport>(STREAM_PIPELINE);
        let first = wire::episode_to_pb(&first);
        let outgoing = tokio_stream::once(first)
            .chain(tokio_stream::wrappers::ReceiverStream::new(rx).map(|r| wire::episode_to_pb(&r)));
        let mut incoming = self.inner.play(outgoing).await.map_err(ClientError::Refused)?.into_inner();
        let (in_tx, in_rx) = mpsc::channel(STREAM_PIPELINE + 4);
        tokio::spawn(async move {
            loop {
                let item = match incoming.message().await {
                    Ok(Some(message)) => match message.kind {
                        Some(pb::learner_message::Kind::Ack(ack)) => Ok(ToActor::Ack(wire::ack_from_pb(ack))),
                        Some(pb::learner_message::Kind::Weights(w)) => {
                            wire::weights_from_pb(w).map(ToActor::Weights).map_err(ClientError::from)
                        }
                        Some(pb::learner_message::Kind::Shared(shared)) => {
                            Ok(ToActor::Shared(wire::shared_from_pb(shared)))
                        }
                        None => continue,
                    },
                    Ok(None) => Err(ClientError::Refused(Status::unavailable("the learner closed the stream"))),
                    Err(status) => Err(ClientError::Refused(status)),
                };
                let end = item.is_err();
                if in_tx.send(item).await.is_err() || end {
                    break;
                }
            }
        });
        Ok((tx, in_rx))
    }

    pub async fn start(&mut self, request: &StartRequest) -> Result<String, ClientError> {
        let message = pb::StartRequest {
            case_toml: request.case_toml.clone(),
            case_name: request.case_name.clone(),
            settings: request.settings.iter().map(|(k, v)| pb::Setting { key: k.clone(), value: v.clone() }).collect(),
        };
        Ok(self.inner.start(message).await.map_err(ClientError::Refused)?.into_inner().experiment_id)
    }

    pub async fn stop(&mut self, experiment_id: &str) -> Result<ExperimentStatus, ClientError> {
        let reply = self
            .inner
            .stop(pb::StopRequest { experiment_id: experiment_id.to_string() })
            .await
            .map_err(ClientError::Refused)?;
        let status =
            reply.into_inner().status.ok_or(wire::WireError::Missing { message: "StopReply", field: "status" })?;
        Ok(wire::status_from_pb(status)?)
    }

    pub async fn status(&mut self, experiment_id: Option<&str>) -> Result<Vec<ExperimentStatus>, ClientError> {
        let request = pb::StatusRequest { experiment_id: experiment_id.unwrap_or_default().to_string() };
        let reply = self.inner.status(request).await.map_err(ClientError::Refused)?;
        Ok(reply.into_inner().experiments.into_iter().map(wire::status_from_pb).collect::<Result<_, _>>()?)
    }

    pub async fn list(&mut self) -> Result<Vec<ExperimentStatus>, ClientError> {
        let reply = self.inner.list(pb::ListRequest {}).await.map_err(ClientError::Refused)?;
        Ok(reply.into_inner().experiments.into_iter().map(wire::status_from_pb).collect::<Result<_, _>>()?)
    }
}

/// The causes behind a transport error (tonic's own message is often only "transport error").
/// An error and its sources, each said once (hyper's and tonic's layers repeat
/// their sources' messages).
fn message_chain(e: &dyn std::error::Error) -> String {
    let mut parts = vec![e.to_string()];
    let mut source = e.source();
    while let Some(s) = source {
        parts.push(s.to_string());
        source = s.source();
    }
    parts.dedup();
    parts.join(": ")
}

impl From<ClientError> for super::LinkError {
    fn from(e: ClientError) -> super::LinkError {
        use super::LinkError;
        match &e {
            ClientError::Refused(s) if s.code() == tonic::Code::NotFound => {
                LinkError::NoExperiment(s.message().to_string())
            }
            ClientError::Refused(s) if s.code() == tonic::Code::FailedPrecondition => {
                LinkError::Ended(s.message().to_string())
            }
            _ if e.is_transient() => LinkError::Transient(e.to_string()),
            _ => LinkError::Refused(e.to_string()),
        }
    }
}

/// An actor's end of the gRPC data plane: a blocking façade over the async client, with
/// its own one-thread runtime (the actor's main thread plays episodes).
pub struct GrpcActorLink {
    runtime: tokio::runtime::Runtime,
    client: LearnerClient,
    stream: Option<PlayStream>,
}

/// The open `Play` stream: episodes out, the learner's messages in.
type PlayStream = (mpsc::Sender<EpisodeReport>, mpsc::Receiver<Result<ToActor, ClientError>>);

impl GrpcActorLink {
    pub fn connect(options: &ClientOptions) -> Result<GrpcActorLink, super::LinkError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| super::LinkError::Transient(e.to_string()))?;
        let client = runtime.block_on(LearnerClient::connect(options))?;
        Ok(GrpcActorLink { runtime, client, stream: None })
    }
}

impl super::ActorLink for GrpcActorLink {
    fn join(&mut self, request: &JoinRequest) -> Result<Welcome, super::LinkError> {
        Ok(self.runtime.block_on(self.client.join(request))?)
    }

    fn send(&mut self, report: EpisodeReport) -> Result<(), super::LinkError> {
        match &self.stream {
            Some((tx, _)) => tx
                .blocking_send(report)
                .map_err(|_| super::LinkError::Transient("the episode stream to the learner closed".into())),
            None => {
                self.stream = Some(self.runtime.block_on(self.client.play(report))?);
                Ok(())
            }
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<ToActor>, super::LinkError> {
        let Some((_, rx)) = &mut self.stream else {
            std::thread::sleep(timeout);
            return Ok(None);
        };
        match self.runtime.block_on(async { tokio::time::timeout(timeout, rx.recv()).await }) {
            Err(_) => Ok(None),
            Ok(Some(Ok(message))) => Ok(Some(message)),
            Ok(Some(Err(e))) => Err(e.into()),
            Ok(None) => Err(super::LinkError::Transient("the learner closed the episode stream".into())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::bench::{AckingHub, acking_link, episode_of};
    use crate::transport::mailbox::{Mailboxes, keys_of, report_of};
    use std::sync::Arc;

    /// A server on a free loopback port before a stand-in loop that acknowledges every
    /// episode.
    struct TestServer {
        url: String,
        stop: oneshot::Sender<()>,
        server: tokio::task::JoinHandle<Result<(), tonic::transport::Error>>,
        _weights: tokio::sync::watch::Sender<WeightsUpdate>,
    }

    impl TestServer {
        async fn start(mailboxes: Mailboxes, options: ServerOptions) -> TestServer {
            let (link, weights) = acking_link(mailboxes, |_| {});
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let url = format!("http://{}", listener.local_addr().unwrap());
            let (stop, stopped) = oneshot::channel::<()>();
            let server = tokio::spawn(serve(Arc::new(AckingHub { link }), listener, options, async {
                let _ = stopped.await;
            }));
            TestServer { url, stop, server, _weights: weights }
        }

        /// Its graceful shutdown waits for every client to hang up.
        async fn stop(self) {
            let _ = self.stop.send(());
            let _ = self.server.await;
        }
    }

    /// With a token, the health and reflection services on the learner's port need it too;
    /// the probe listener answers health checks without one.
    #[test]
    fn a_token_guards_every_service_on_the_port_but_not_the_probe_listener() {
        use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
        let runtime = tokio::runtime::Runtime::new().unwrap();
        runtime.block_on(async {
            let probes = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
            let probe_url = format!("http://{}", probes.local_addr().unwrap());
            let options =
                ServerOptions { token: Some("secret".into()), health: Some(probes), ..ServerOptions::default() };
            let server = TestServer::start(Mailboxes::default(), options).await;
            let urls = [server.url.clone(), probe_url];
            let check = |url: String, token: Option<&'static str>| async move {
                let channel = Endpoint::from_shared(url).unwrap().connect().await.unwrap();
                let mut client = HealthClient::with_interceptor(channel, move |mut request: Request<()>| {
                    if let Some(token) = token {
                        request.metadata_mut().insert("authorization", format!("Bearer {token}").parse().unwrap());
                    }
                    Ok(request)
                });
                client.check(HealthCheckRequest { service: String::new() }).await.map(|_| ()).map_err(|s| s.code())
            };
            assert_eq!(check(urls[0].clone(), None).await, Err(Code::Unauthenticated));
            assert_eq!(check(urls[0].clone(), Some("wrong")).await, Err(Code::Unauthenticated));
            assert_eq!(check(urls[0].clone(), Some("secret")).await, Ok(()));
            assert_eq!(check(urls[1].clone(), None).await, Ok(()), "probes need no token");
            server.stop().await;
        });
    }

    /// A stream beyond `max_streams` is refused as exhausted (an actor retries), and the
    /// slot comes back when an open stream ends.
    #[test]
    fn episode_streams_beyond_the_limit_are_refused_until_one_ends() {
        let runtime = tokio::runtime::Runtime::new().unwrap();
        runtime.block_on(async {
            let server =
                TestServer::start(Mailboxes::default(), ServerOptions { max_streams: 1, ..ServerOptions::default() })
                    .await;
            let url = server.url.clone();
            let mut first = LearnerClient::connect(&ClientOptions::new(url.clone())).await.unwrap();
            let (tx, mut rx) = first.play(episode_of(100, 0, 0)).await.unwrap();
            while !matches!(rx.recv().await, Some(Ok(ToActor::Ack(_)))) {}
            let mut second = LearnerClient::connect(&ClientOptions::new(url)).await.unwrap();
            match second.play(episode_of(100, 0, 0)).await {
                Err(ClientError::Refused(s)) => assert_eq!(s.code(), Code::ResourceExhausted, "{s}"),
                other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
            }
            drop((tx, rx, first));
            let reopened = async {
                loop {
                    match second.play(episode_of(100, 0, 0)).await {
                        Ok(stream) => break stream,
                        Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
                    }
                }
            };
            let (tx, mut rx) = tokio::time::timeout(Duration::from_secs(10), reopened).await.expect("a slot again");
            assert!(matches!(rx.recv().await, Some(Ok(ToActor::Ack(_))) | Some(Ok(ToActor::Weights(_)))));
            drop((tx, rx, second));
            server.stop().await;
        });
    }

    /// Other actors' statistics reach an actor on its episode stream as soon as they are
    /// posted to its mailbox, not with the acknowledgement of its next episode.
    #[test]
    fn shared_statistics_reach_a_streaming_actor_at_once() {
        let runtime = tokio::runtime::Runtime::new().unwrap();
        runtime.block_on(async {
            let mailboxes = Mailboxes::default();
            let mailbox = mailboxes.open("bench");
            let server = TestServer::start(mailboxes, ServerOptions::default()).await;
            let mut client = LearnerClient::connect(&ClientOptions::new(server.url.clone())).await.unwrap();
            let (tx, mut rx) = client.play(episode_of(100, 0, 0)).await.unwrap();
            let mut seen = Vec::new();
            while !seen.iter().any(|m| matches!(m, ToActor::Ack(_))) {
                seen.push(
                    tokio::time::timeout(Duration::from_secs(10), rx.recv())
                        .await
                        .expect("an answer")
                        .expect("open")
                        .unwrap(),
                );
            }
            mailbox.post(report_of([4, 9]));
            let shared = loop {
                let message = tokio::time::timeout(Duration::from_secs(10), rx.recv()).await;
                match message.expect("the statistics, without another episode").expect("open").unwrap() {
                    ToActor::Shared(reports) => break reports,
                    ToActor::Weights(_) => continue,
                    other => panic!("{other:?}"),
                }
            };
            assert_eq!(keys_of(&shared), vec![4, 9]);
            assert!(mailbox.is_empty(), "taken once");
            drop((tx, client));
            server.stop().await;
        });
    }
}
