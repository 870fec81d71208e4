//! The learner service's experiments: the [`Hub`] the gRPC server serves.
//!
//! Each experiment lives in `<data-dir>/experiments/<id>/` (see [`crate::experiment`]);
//! opening a data directory relaunches every experiment found there, so a restarted
//! learner resumes where it was.
//!
//! A Start request is work and memory that a peer asks for, so the hub bounds it
//! ([`HubLimits`]): experiments held, Start requests being prepared at once, and the table
//! entries (a value per product state and time) all its experiments hold. Past a limit it
//! refuses by name (`RESOURCE_EXHAUSTED`); a case it cannot use is refused as
//! `INVALID_ARGUMENT`. Neither touches a running experiment.

use crate::experiment::{self, CoursePoint, EpisodeView, ExperimentHandle, LoopOptions, SpecFile};
use crate::run_dir::{RunConfig, read_json, write_json};
use anyhow::Context;
use ltlzero::method::node_index::reserved_entries;
use ltlzero::transport::grpc::{Hub, HubError};
use ltlzero::transport::protocol::*;
use ltlzero::transport::shm::ShmServer;
use ltlzero::world::Case;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What one learner takes on.
#[derive(Clone, Copy, Debug)]
pub struct HubLimits {
    /// Experiments held, in any state (an ended one keeps its loop and tables until the
    /// learner restarts).
    pub experiments: usize,
    /// Start requests being parsed, translated and launched at once.
    pub starting: usize,
    /// (product state, time) entries of all experiments' tables together; an experiment
    /// holds about 13 bytes for each.
    pub table_entries: usize,
}

pub struct LearnerHub {
    root: PathBuf,
    options: LoopOptions,
    limits: HubLimits,
    /// Start requests being prepared now, against `limits.starting`.
    starting: AtomicUsize,
    /// By id; ids sort by creation time.
    experiments: Mutex<BTreeMap<String, Arc<ExperimentHandle>>>,
    /// Each experiment's shared-memory server, for actors on this machine (`actor run --local`).
    local: Mutex<Vec<ShmServer>>,
}

/// Launches (or resumes) the experiment in `dir` with its shared-memory server.
fn host(dir: &Path, spec: SpecFile, options: &LoopOptions) -> anyhow::Result<(ExperimentHandle, ShmServer)> {
    let (server, link) = ShmServer::start(&spec.experiment_id)?;
    let handle = experiment::launch(dir, spec, options.clone())?;
    let _ = link.send(handle.link.clone());
    Ok((handle, server))
}

impl LearnerHub {
    /// Opens a data directory, resuming every experiment in it.
    pub fn open(data_dir: PathBuf, options: LoopOptions, limits: HubLimits) -> anyhow::Result<LearnerHub> {
        ltlzero::transport::shm::clean_up_dead_nodes();
        let root = data_dir.join("experiments");
        std::fs::create_dir_all(&root).with_context(|| format!("{}: cannot create", root.display()))?;
        let (mut experiments, mut local) = (BTreeMap::new(), Vec::new());
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
        dirs.sort();
        for dir in dirs.into_iter().filter(|d| d.join("spec.json").exists()) {
            // One experiment that cannot resume must not keep the others down: it is left
            // on disk as it is, for a person to look at, and the learner serves the rest.
            let resumed = read_json::<SpecFile>(&dir, "spec.json").and_then(|spec| {
                spec.config.validate().map_err(|e| anyhow::anyhow!("{}: spec.json: {e}", dir.display()))?;
                let id = spec.experiment_id.clone();
                Ok((id, host(&dir, spec, &options)?))
            });
            match resumed {
                Ok((id, (handle, server))) => {
                    local.push(server);
                    let status = handle.status();
                    tracing::info!(experiment = %id, state = status.state.name(), episodes = status.episodes, "resumed");
                    experiments.insert(id, Arc::new(handle));
                }
                Err(e) => {
                    tracing::error!(dir = %dir.display(), error = format!("{e:#}"), "cannot resume the experiment; left as it is")
                }
            }
        }
        Ok(LearnerHub {
            root,
            options,
            limits,
            starting: AtomicUsize::new(0),
            experiments: Mutex::new(experiments),
            local: Mutex::new(local),
        })
    }

    fn get(&self, id: &str) -> Result<Arc<ExperimentHandle>, HubError> {
        self.experiments
            .lock()
            .expect("experiments lock")
            .get(id)
            .cloned()
            .ok_or_else(|| HubError::NotFound(format!("no experiment `{id}` on this learner")))
    }

    /// Every experiment, oldest first, with its directory: what the metrics and the
    /// dashboard read.
    pub fn experiments(&self) -> Vec<(PathBuf, Arc<ExperimentHandle>)> {
        let experiments = self.experiments.lock().expect("experiments lock");
        experiments.iter().map(|(id, handle)| (self.root.join(id), handle.clone())).collect()
    }

    /// The newest episode experiment `id` took in since this learner launched it.
    pub fn newest_episode(&self, id: &str) -> Result<Option<EpisodeView>, HubError> {
        Ok(self.get(id)?.newest_episode())
    }

    /// A sampled run of experiment `id`'s policy at its newest evaluation.
    pub fn policy_playback(&self, id: &str) -> Result<Option<EpisodeView>, HubError> {
        Ok(self.get(id)?.policy_playback())
    }

    /// The case experiment `id` plays, as its spec.json holds it.
    pub fn case(&self, id: &str) -> Result<Case, HubError> {
        self.get(id)?;
        let internal = |e: String| HubError::Internal(format!("experiment `{id}`: {e}"));
        let spec: SpecFile = read_json(&self.root.join(id), "spec.json").map_err(|e| internal(format!("{e:#}")))?;
        Case::parse(&spec.case_toml, &format!("{}.toml", spec.case_name), &spec.case_name)
            .map_err(|e| internal(e.to_string()))
    }

    /// The course of experiment `id` since this learner launched it.
    pub fn course(&self, id: &str) -> Result<Vec<CoursePoint>, HubError> {
        Ok(self.get(id)?.course())
    }

    /// Ends the shared-memory servers, then checkpoints every experiment and ends their loops.
    /// Each kind is asked to end all at once and then waited for, so that a learner with
    /// hundreds of experiments ends in about the time one takes.
    pub fn shutdown(&self) {
        let servers = std::mem::take(&mut *self.local.lock().expect("servers lock"));
        servers.iter().for_each(ShmServer::request_stop);
        for server in servers {
            if let Err(e) = server.stop() {
                tracing::warn!(error = %e, "a shared-memory server ended with an error");
            }
        }
        tracing::debug!("every shared-memory server ended");
        let all: Vec<_> = self.experiments.lock().expect("experiments lock").values().cloned().collect();
        all.iter().for_each(|handle| handle.request_shutdown());
        for handle in all {
            handle.shutdown();
        }
    }

    /// Refuses a new experiment of `table_entries` when the learner holds as many as it
    /// takes, or their tables would pass the learner's budget.
    fn check_room(&self, table_entries: usize) -> Result<(), HubError> {
        let experiments = self.experiments.lock().expect("experiments lock");
        // Other Start requests being prepared count as experiments already.
        let held = experiments.len() + self.starting.load(Ordering::SeqCst).saturating_sub(1);
        if held >= self.limits.experiments {
            return Err(HubError::ResourceExhausted(format!(
                "this learner holds {held} experiments, as many as it takes (--max-experiments {})",
                self.limits.experiments
            )));
        }
        let held: usize = experiments.values().map(|h| h.table_entries).sum();
        if held.saturating_add(table_entries) > self.limits.table_entries {
            return Err(HubError::ResourceExhausted(format!(
                "the experiment's tables need {table_entries} entries and this learner's experiments hold \
                 {held} of at most {} (--max-table-entries)",
                self.limits.table_entries
            )));
        }
        Ok(())
    }
}

/// One Start request being prepared, counted against [`HubLimits::starting`] while it lives.
struct Starting<'a>(&'a AtomicUsize);

impl Drop for Starting<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

fn new_id() -> String {
    let millis = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
    format!("e{millis:012x}{:04x}", rand::random::<u16>())
}

impl Hub for LearnerHub {
    fn route(&self, experiment_id: Option<&str>) -> Result<ExperimentLink, HubError> {
        match experiment_id {
            Some(id) => Ok(self.get(id)?.link.clone()),
            None => self
                .experiments
                .lock()
                .expect("experiments lock")
                .values()
                .find(|h| h.status().state == ExperimentState::Running)
                .map(|h| h.link.clone())
                .ok_or_else(|| HubError::NotFound("no experiment is running on this learner".into())),
        }
    }

    fn start(&self, request: StartRequest) -> Result<String, HubError> {
        let _starting = Starting(&self.starting);
        if self.starting.fetch_add(1, Ordering::SeqCst) >= self.limits.starting {
            return Err(HubError::ResourceExhausted(format!(
                "{} Start requests are being prepared, as many as this learner takes at once; retry later",
                self.limits.starting
            )));
        }
        self.check_room(0)?;
        let name = if request.case_name.is_empty() { "case".to_string() } else { request.case_name.clone() };
        let case = Case::parse(&request.case_toml, &format!("{name}.toml"), &name)
            .map_err(|e| HubError::InvalidArgument(e.to_string()))?;
        let config = RunConfig::build(&case, &request.settings).map_err(HubError::InvalidArgument)?;
        let product = config.product(&case).map_err(|e| HubError::InvalidArgument(format!("{}: {e}", case.name)))?;
        self.check_room(reserved_entries(product.states().saturating_mul(config.horizon)))?;
        let id = new_id();
        let dir = self.root.join(&id);
        let spec = SpecFile { experiment_id: id.clone(), case_name: case.name.clone(), case_toml: case.source, config };
        let internal = |e: anyhow::Error| HubError::Internal(format!("{e:#}"));
        std::fs::create_dir_all(&dir).map_err(|e| internal(e.into()))?;
        let launched = write_json(&dir, "spec.json", &spec).and_then(|()| host(&dir, spec, &self.options));
        let (handle, server) = launched.map_err(|e| {
            // Nothing was acknowledged yet: leave no directory that a restart would resume.
            let _ = std::fs::remove_dir_all(&dir);
            internal(e)
        })?;
        self.local.lock().expect("servers lock").push(server);
        tracing::info!(experiment = %id, case = %case.name, "experiment started");
        self.experiments.lock().expect("experiments lock").insert(id.clone(), Arc::new(handle));
        Ok(id)
    }

    async fn stop(&self, experiment_id: &str) -> Result<ExperimentStatus, HubError> {
        let handle = self.get(experiment_id)?;
        handle.request_stop();
        let status = tokio::task::spawn_blocking(move || handle.status_within(Duration::from_secs(30)))
            .await
            .map_err(|e| HubError::Internal(e.to_string()))?;
        if status.state == ExperimentState::Running {
            return Err(HubError::Internal(format!("experiment `{experiment_id}` did not stop within 30 s")));
        }
        Ok(status)
    }

    fn status(&self, experiment_id: Option<&str>) -> Result<Vec<ExperimentStatus>, HubError> {
        match experiment_id {
            Some(id) => Ok(vec![self.get(id)?.status()]),
            None => Ok(self.experiments.lock().expect("experiments lock").values().map(|h| h.status()).collect()),
        }
    }
}
