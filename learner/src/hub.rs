//! The learner service's experiments: the [`Hub`] the gRPC server serves.
//!
//! Each experiment lives in `<data-dir>/experiments/<id>/` (see [`crate::experiment`]);
//! opening a data directory relaunches every experiment found there, so a restarted
//! learner resumes where it was.

use crate::experiment::{self, ExperimentHandle, LoopOptions, SpecFile};
use crate::run_dir::{RunConfig, read_json, write_json};
use anyhow::Context;
use ltlzero::transport::grpc::{Hub, HubError};
use ltlzero::transport::protocol::*;
use ltlzero::transport::shm::ShmServer;
use ltlzero::world::Case;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

pub struct LearnerHub {
    root: PathBuf,
    options: LoopOptions,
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
    pub fn open(data_dir: PathBuf, options: LoopOptions) -> anyhow::Result<LearnerHub> {
        let root = data_dir.join("experiments");
        std::fs::create_dir_all(&root).with_context(|| format!("{}: cannot create", root.display()))?;
        let (mut experiments, mut local) = (BTreeMap::new(), Vec::new());
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)?.filter_map(|e| e.ok().map(|e| e.path())).collect();
        dirs.sort();
        for dir in dirs.into_iter().filter(|d| d.join("spec.json").exists()) {
            // One experiment that cannot resume must not keep the others down: it is left
            // on disk as it is, for a person to look at, and the learner serves the rest.
            let resumed = read_json::<SpecFile>(&dir, "spec.json").and_then(|spec| {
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
        Ok(LearnerHub { root, options, experiments: Mutex::new(experiments), local: Mutex::new(local) })
    }

    fn get(&self, id: &str) -> Result<Arc<ExperimentHandle>, HubError> {
        self.experiments
            .lock()
            .expect("experiments lock")
            .get(id)
            .cloned()
            .ok_or_else(|| HubError::NotFound(format!("no experiment `{id}` on this learner")))
    }

    /// Ends the shared-memory servers, then checkpoints every experiment and ends their loops.
    pub fn shutdown(&self) {
        for server in std::mem::take(&mut *self.local.lock().expect("servers lock")) {
            if let Err(e) = server.stop() {
                tracing::warn!(error = %e, "a shared-memory server ended with an error");
            }
        }
        let all: Vec<_> = self.experiments.lock().expect("experiments lock").values().cloned().collect();
        for handle in all {
            handle.shutdown();
        }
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
        let name = if request.case_name.is_empty() { "case".to_string() } else { request.case_name.clone() };
        let case = Case::parse(&request.case_toml, &format!("{name}.toml"), &name)
            .map_err(|e| HubError::InvalidArgument(e.to_string()))?;
        let config = RunConfig::build(&case, &request.settings).map_err(HubError::InvalidArgument)?;
        config.product(&case).map_err(|e| HubError::InvalidArgument(format!("{}: {e}", case.name)))?;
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
