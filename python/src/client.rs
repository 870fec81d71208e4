//! The learner's gRPC control service from Python (what `learner ctl` calls): start,
//! watch and stop experiments on a `learner serve`.

use crate::case::Case;
use crate::error;
use ltlzero::transport::grpc::{ClientOptions, LearnerClient};
use ltlzero::transport::protocol::{ExperimentStatus, StartRequest};
use pyo3::prelude::*;
use std::sync::Mutex;

/// A connection to a learner; every call waits with the interpreter released.
#[pyclass(module = "ltlzero._native", frozen)]
pub struct Client {
    runtime: tokio::runtime::Runtime,
    client: Mutex<LearnerClient>,
}

impl Client {
    fn call<T: Send>(
        &self,
        py: Python<'_>,
        f: impl AsyncFnOnce(&mut LearnerClient) -> Result<T, ltlzero::transport::grpc::ClientError> + Send,
    ) -> PyResult<T> {
        py.detach(|| {
            let mut client = self.client.lock().unwrap_or_else(|e| e.into_inner());
            self.runtime.block_on(f(&mut client))
        })
        .map_err(error)
    }
}

/// Statuses as JSON text, which the Python side turns into dicts.
fn json(statuses: &[ExperimentStatus]) -> PyResult<Vec<String>> {
    statuses.iter().map(|s| serde_json::to_string(s).map_err(error)).collect()
}

#[pymethods]
impl Client {
    /// `url`: `http://host:port` or `https://host:port`; `tls_ca`: the PEM text of the CA
    /// that signed the learner's certificate.
    #[new]
    #[pyo3(signature = (url, token=None, tls_ca=None, tls_domain=None))]
    fn new(
        py: Python<'_>,
        url: String,
        token: Option<String>,
        tls_ca: Option<String>,
        tls_domain: Option<String>,
    ) -> PyResult<Client> {
        let mut options = ClientOptions::new(url);
        options.token = token;
        options.tls_ca_pem = tls_ca.map(String::into_bytes);
        options.tls_domain = tls_domain;
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(error)?;
        let client = py.detach(|| runtime.block_on(LearnerClient::connect(&options))).map_err(error)?;
        Ok(Client { runtime, client: Mutex::new(client) })
    }

    /// Starts an experiment on `case` with `settings` (name → value, as `learner ctl start
    /// --set`); returns its id.
    #[pyo3(signature = (case, settings=Vec::new()))]
    fn start(&self, py: Python<'_>, case: &Case, settings: Vec<(String, String)>) -> PyResult<String> {
        let request = StartRequest { case_toml: case.case.source.clone(), case_name: case.case.name.clone(), settings };
        self.call(py, async move |c| c.start(&request).await)
    }

    /// Stops an experiment; returns its final status (JSON).
    fn stop(&self, py: Python<'_>, experiment_id: String) -> PyResult<String> {
        let status = self.call(py, async move |c| c.stop(&experiment_id).await)?;
        Ok(json(&[status])?.remove(0))
    }

    /// The status of one experiment, or of all (JSON each).
    #[pyo3(signature = (experiment_id=None))]
    fn status(&self, py: Python<'_>, experiment_id: Option<String>) -> PyResult<Vec<String>> {
        json(&self.call(py, async move |c| c.status(experiment_id.as_deref()).await)?)
    }
}
