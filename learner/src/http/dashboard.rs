//! The live dashboard of `learner serve`: one page (embedded in the binary, no CDN) and
//! the JSON API it polls — the experiments, one experiment's course against its optimum,
//! its actors, its map with the newest episode drawn on it, and Start and Stop.

use crate::hub::LearnerHub;
use axum::Json;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use ltlzero::transport::grpc::{Hub, HubError};
use ltlzero::transport::protocol::StartRequest;
use serde::Deserialize;
use std::sync::Arc;

/// The page: HTML, CSS and JavaScript in one file.
const PAGE: &str = include_str!("../../assets/dashboard.html");

/// The page, which holds no data: it asks the API, with the token.
pub fn page() -> Router {
    Router::new().route("/", get(|| async { Html(PAGE) }))
}

/// The JSON API the page polls, over `hub`.
pub fn api(hub: Arc<LearnerHub>) -> Router {
    Router::new()
        .route("/api/experiments", get(list).post(start))
        .route("/api/experiments/{id}", get(one))
        .route("/api/experiments/{id}/map", get(map))
        .route("/api/experiments/{id}/stop", post(stop))
        .with_state(hub)
}

/// A hub's refusal as an HTTP answer, with its words.
fn refused(e: HubError) -> Response {
    let code = match &e {
        HubError::NotFound(_) => StatusCode::NOT_FOUND,
        HubError::InvalidArgument(_) => StatusCode::BAD_REQUEST,
        HubError::FailedPrecondition(_) => StatusCode::CONFLICT,
        HubError::ResourceExhausted(_) => StatusCode::TOO_MANY_REQUESTS,
        HubError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
    };
    (code, [(header::CONTENT_TYPE, "text/plain; charset=utf-8")], format!("{e}\n")).into_response()
}

async fn list(State(hub): State<Arc<LearnerHub>>) -> Response {
    match hub.status(None) {
        Ok(all) => Json(all).into_response(),
        Err(e) => refused(e),
    }
}

async fn one(State(hub): State<Arc<LearnerHub>>, Path(id): Path<String>) -> Response {
    let answer = hub.status(Some(&id)).and_then(|mut status| {
        let course = hub.course(&id)?;
        let newest = hub.newest_episode(&id)?;
        let playback = hub.policy_playback(&id)?;
        Ok(serde_json::json!({
            "status": status.remove(0), "course": course, "newest_episode": newest, "policy_playback": playback,
        }))
    });
    match answer {
        Ok(value) => Json(value).into_response(),
        Err(e) => refused(e),
    }
}

/// The experiment's map: its size and, per cell, `#` (a wall), `x` (a trap), `.` or the
/// labels that hold there, separated by spaces.
async fn map(State(hub): State<Arc<LearnerHub>>, Path(id): Path<String>) -> Response {
    let case = match hub.case(&id) {
        Ok(case) => case,
        Err(e) => return refused(e),
    };
    let world = &case.world;
    let cell_text = |c| {
        if world.is_wall(c) {
            return "#".to_string();
        }
        if world.is_trap(c) {
            return "x".to_string();
        }
        let bits = world.base_labels(c);
        let names: Vec<&str> =
            world.labels().iter().enumerate().filter(|(i, _)| bits >> i & 1 == 1).map(|(_, n)| n.as_str()).collect();
        if names.is_empty() { ".".to_string() } else { names.join(" ") }
    };
    let cells: Vec<Vec<String>> = (0..world.rows())
        .map(|row| {
            let at = |col| world.cell_at(ltlzero::world::Position { row, col });
            (0..world.cols()).map(|col| at(col).map_or("#".to_string(), cell_text)).collect()
        })
        .collect();
    Json(serde_json::json!({ "case": case.name, "rows": world.rows(), "cols": world.cols(), "cells": cells }))
        .into_response()
}

/// What the page's Start form sends.
#[derive(Deserialize)]
struct StartForm {
    case_toml: String,
    #[serde(default)]
    case_name: String,
    /// `key=value` lines, as `ctl start --set` takes them.
    #[serde(default)]
    settings: Vec<String>,
}

async fn start(State(hub): State<Arc<LearnerHub>>, Json(form): Json<StartForm>) -> Response {
    let mut settings = Vec::new();
    for line in form.settings.iter().map(|l| l.trim()).filter(|l| !l.is_empty()) {
        match line.split_once('=') {
            Some((k, v)) => settings.push((k.trim().to_string(), v.trim().to_string())),
            None => return refused(HubError::InvalidArgument(format!("setting `{line}`: not key=value"))),
        }
    }
    let request = StartRequest { case_toml: form.case_toml, case_name: form.case_name, settings };
    // Starting solves the task exactly: off the async threads.
    match tokio::task::spawn_blocking(move || hub.start(request)).await {
        Ok(Ok(id)) => (StatusCode::CREATED, Json(serde_json::json!({ "experiment_id": id }))).into_response(),
        Ok(Err(e)) => refused(e),
        Err(e) => refused(HubError::Internal(e.to_string())),
    }
}

async fn stop(State(hub): State<Arc<LearnerHub>>, Path(id): Path<String>) -> Response {
    match hub.stop(&id).await {
        Ok(status) => Json(status).into_response(),
        Err(e) => refused(e),
    }
}
