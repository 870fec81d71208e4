//! Watching a learner as a service is watched: its `/metrics` and dashboard
//! (`learner serve --http-listen`), the actors' `/metrics` (`actor run --http-listen`), a
//! real Prometheus scraping them, and a real headless browser loading the page. Prometheus
//! and Chromium are Debian's packages, which .ci/run installs; elsewhere those tests skip.

use ltlzero_tests::{
    Spawned, binary, case_path, command, free_port, in_ci, scratch_dir, tls_material, wait_until, workspace,
};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::Stdio;
use std::sync::Mutex;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

const TOKEN: &str = "watch-token";

/// A stochastic case that keeps training until stopped.
const LONG: &[&str] = &["slip=0.8", "horizon=100", "target_fraction=1", "max_seconds=120"];

/// `learner serve` with the dashboard on: the process, its gRPC port and its HTTP address.
fn serve(data_dir: &Path) -> (Spawned, u16, String) {
    let (learner, port, url) = serve_with(data_dir, &[]);
    (learner, port, url.strip_prefix("http://").unwrap_or_else(|| panic!("{url}")).to_string())
}

/// `learner serve` with the dashboard on and `extra` arguments: the process, its gRPC port
/// and the URL its second line gives for the HTTP listener.
fn serve_with(data_dir: &Path, extra: &[&std::ffi::OsStr]) -> (Spawned, u16, String) {
    let mut learner = Spawned::spawn(
        command("learner")
            .args(["serve", "--listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0", "--data-dir"])
            .arg(data_dir)
            .args(extra)
            .env("LTLZERO_TOKEN", TOKEN)
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    );
    let mut lines = BufReader::new(learner.0.stdout.take().unwrap()).lines();
    let grpc = lines.next().unwrap().unwrap();
    let http = lines.next().unwrap().unwrap();
    let port = grpc.trim().rsplit(':').next().and_then(|p| p.parse().ok()).unwrap_or_else(|| panic!("{grpc:?}"));
    let url = http.trim().rsplit(' ').next().unwrap().to_string();
    (learner, port, url)
}

/// An actor serving its metrics on `metrics_port`.
fn actor(port: u16, metrics_port: u16) -> Spawned {
    Spawned::spawn(
        std::process::Command::new(binary("actor"))
            .args(["run", "--learner", &format!("http://127.0.0.1:{port}")])
            .args(["--http-listen", &format!("127.0.0.1:{metrics_port}")])
            .env("LTLZERO_TOKEN", TOKEN)
            .env("RAYON_NUM_THREADS", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    )
}

/// `learner ctl ARGS`'s output, which must succeed.
fn ctl_text(port: u16, args: &[&str]) -> String {
    let out = command("learner")
        .args(["ctl", "--learner", &format!("http://127.0.0.1:{port}")])
        .args(args)
        .env("LTLZERO_TOKEN", TOKEN)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// `learner ctl status ID --json`.
fn status(port: u16, id: &str) -> Value {
    serde_json::from_str(&ctl_text(port, &["status", id, "--json"])).unwrap()
}

fn start(port: u16, case: &str) -> String {
    let mut c = command("learner");
    c.args(["ctl", "--learner", &format!("http://127.0.0.1:{port}"), "start"]).arg(case_path(case));
    for s in LONG {
        c.args(["--set", s]);
    }
    let out = c.env("LTLZERO_TOKEN", TOKEN).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().last().unwrap().to_string()
}

/// One HTTP/1.1 request: the status code and the body.
fn http(address: &str, method: &str, path: &str, token: Option<&str>, body: &[u8]) -> (u16, String) {
    request(address, method, path, token, body.len(), body)
}

/// A request whose header declares `length` bytes of body, of which `body` is sent.
fn request(address: &str, method: &str, path: &str, token: Option<&str>, length: usize, body: &[u8]) -> (u16, String) {
    let stream = std::net::TcpStream::connect(address).unwrap_or_else(|e| panic!("{address}: {e}"));
    exchange(stream, address, method, path, token, length, body)
}

/// One HTTP/1.1 exchange on `stream`: the status code and the body. The answer is read up
/// to its content-length (chromedriver keeps the connection open after it), else to the
/// end; a connection the server resets after answering (as past the body limit) keeps what
/// it had sent.
fn exchange(
    mut stream: impl Read + Write,
    host: &str,
    method: &str,
    path: &str,
    token: Option<&str>,
    length: usize,
    body: &[u8],
) -> (u16, String) {
    let auth = token.map_or(String::new(), |t| format!("authorization: Bearer {t}\r\n"));
    let head = format!(
        "{method} {path} HTTP/1.1\r\nhost: {host}\r\n{auth}content-type: application/json\r\ncontent-length: {length}\r\nconnection: close\r\n\r\n"
    );
    stream.write_all(head.as_bytes()).unwrap();
    stream.write_all(body).unwrap();
    stream.flush().unwrap();
    let (mut answer, mut chunk) = (Vec::new(), [0; 8192]);
    loop {
        let text = String::from_utf8_lossy(&answer);
        if let Some((head, rest)) = text.split_once("\r\n\r\n") {
            let declared = head.lines().find_map(|l| {
                let (name, value) = l.split_once(':')?;
                name.eq_ignore_ascii_case("content-length").then(|| value.trim().parse::<usize>().ok())?
            });
            if declared.is_some_and(|n| rest.len() >= n) {
                break;
            }
        }
        match stream.read(&mut chunk) {
            Ok(0) | Err(_) => break,
            Ok(n) => answer.extend_from_slice(&chunk[..n]),
        }
    }
    let answer = String::from_utf8_lossy(&answer).to_string();
    let code = answer.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or_else(|| panic!("{answer:?}"));
    let body = answer.split_once("\r\n\r\n").map_or(String::new(), |(_, b)| b.to_string());
    (code, body)
}

/// The value of the sample `name{labels…}` whose labels contain `with`, from OpenMetrics text.
fn sample(text: &str, name: &str, with: &str) -> Option<f64> {
    text.lines()
        .filter(|l| l.starts_with(&format!("{name}{{")) || l.starts_with(&format!("{name} ")))
        .find(|l| l.contains(with))
        .and_then(|l| l.rsplit(' ').next()?.parse().ok())
}

#[test]
fn metrics_and_the_dashboard_answer_for_a_served_experiment_and_refuse_bad_requests() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch_dir("watch-api");
    let (_learner, port, web) = serve(&dir);
    let id = start(port, "sequential_delivery_0");
    let actor_ports = [free_port(), free_port()];
    let _actors: Vec<Spawned> = actor_ports.iter().map(|&p| actor(port, p)).collect();
    wait_until(60.0, "episodes from both actors", || {
        let s = status(port, &id);
        s["episodes"].as_u64().unwrap() >= 10 && s["actors"] == 2
    });

    // /metrics needs no token and says what ctl status says.
    let (code, text) = http(&web, "GET", "/metrics", None, b"");
    assert_eq!(code, 200, "{text}");
    let with = format!("experiment=\"{id}\"");
    let episodes = sample(&text, "ltlzero_episodes_total", &with).expect("ltlzero_episodes_total");
    assert!(episodes >= 10.0, "{episodes}");
    assert_eq!(sample(&text, "ltlzero_actors", &with), Some(2.0), "{text}");
    assert!(sample(&text, "ltlzero_optimum_ratio", &with).is_some_and(|v| v > 0.9));
    assert!(sample(&text, "ltlzero_grpc_requests_total", "method=\"Start\",code=\"ok\"") == Some(1.0), "{text}");
    assert!(sample(&text, "ltlzero_episode_log_sync_seconds_count", "").is_some_and(|n| n >= 1.0), "{text}");
    assert!(text.trim_end().ends_with("# EOF"), "OpenMetrics text ends with # EOF");
    for &p in &actor_ports {
        let (code, text) = http(&format!("127.0.0.1:{p}"), "GET", "/metrics", None, b"");
        assert_eq!(code, 200);
        assert!(sample(&text, "ltlzero_actor_episodes_total", "").is_some_and(|n| n >= 1.0), "{text}");
        assert!(sample(&text, "ltlzero_actor_search_steps_total", "").is_some_and(|n| n > 0.0), "{text}");
    }

    // The dashboard's API needs the token.
    assert_eq!(http(&web, "GET", "/api/experiments", None, b"").0, 401);
    assert_eq!(http(&web, "GET", "/api/experiments", Some("wrong"), b"").0, 401);
    let (code, body) = http(&web, "GET", "/api/experiments", Some(TOKEN), b"");
    assert_eq!(code, 200, "{body}");
    let all: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(all[0]["experiment_id"], id.as_str(), "{body}");
    let (code, body) = http(&web, "GET", &format!("/api/experiments/{id}"), Some(TOKEN), b"");
    assert_eq!(code, 200, "{body}");
    let one: Value = serde_json::from_str(&body).unwrap();
    assert!(!one["course"].as_array().unwrap().is_empty(), "{body}");
    assert!(one["newest_episode"]["cells"].as_array().is_some_and(|c| !c.is_empty()), "{body}");
    // At an evaluation the learner plays its current policy once, for the map.
    let playback = || {
        let (_, body) = http(&web, "GET", &format!("/api/experiments/{id}"), Some(TOKEN), b"");
        serde_json::from_str::<Value>(&body).unwrap()["policy_playback"].clone()
    };
    wait_until(60.0, "a playback of the policy", || !playback().is_null());
    let played = playback();
    let cells = played["cells"].as_array().unwrap();
    assert!(!cells.is_empty() && cells.len() <= 100, "at most T = 100 states: {played}");
    assert!(played["played_by"].as_str().unwrap().starts_with("the policy after"), "{played}");
    let (code, body) = http(&web, "GET", &format!("/api/experiments/{id}/map"), Some(TOKEN), b"");
    assert_eq!(code, 200, "{body}");
    let map: Value = serde_json::from_str(&body).unwrap();
    assert_eq!(map["cells"].as_array().unwrap().len(), map["rows"].as_u64().unwrap() as usize);

    // Bad requests are refused, by the listener alone.
    assert_eq!(http(&web, "GET", "/no/such/page", Some(TOKEN), b"").0, 404);
    assert_eq!(http(&web, "GET", "/api/experiments/e0", Some(TOKEN), b"").0, 404);
    let malformed = http(&web, "POST", "/api/experiments", Some(TOKEN), b"{\"case_toml\": ");
    assert!((400..500).contains(&malformed.0), "{malformed:?}");
    let not_a_case = http(&web, "POST", "/api/experiments", Some(TOKEN), br#"{"case_toml": "map = 3"}"#);
    assert_eq!(not_a_case.0, 400, "{not_a_case:?}");
    // A body past the 1 MiB limit is refused as soon as the limit is passed, not read whole.
    let past_the_limit = vec![b' '; (1 << 20) + 1];
    assert_eq!(request(&web, "POST", "/api/experiments", Some(TOKEN), 2 << 20, &past_the_limit).0, 413);
    let running = status(port, &id);
    assert_eq!(running["state"], "running", "the experiment goes on: {running}");

    // Stop from the dashboard's API; ctl status agrees.
    let (code, body) = http(&web, "POST", &format!("/api/experiments/{id}/stop"), Some(TOKEN), b"");
    assert_eq!(code, 200, "{body}");
    assert_eq!(status(port, &id)["state"], "stopped");
    assert_eq!(http(&web, "GET", "/healthz", None, b"").0, 200);
}

/// A tool of Debian's that CI installs; `None` (and a note) elsewhere when it is missing.
fn tool(name: &str) -> Option<std::path::PathBuf> {
    let found = std::env::var_os("PATH")
        .and_then(|paths| std::env::split_paths(&paths).map(|p| p.join(name)).find(|p| p.is_file()));
    if found.is_none() {
        assert!(!in_ci(), "{name} is missing: .ci/run installs it (apt-get install {name})");
        eprintln!("skipped: {name} is not installed (apt-get install {name})");
    }
    found
}

/// Prometheus's answer to an instant query: (labels, value) per series.
fn query(prometheus: &str, expression: &str) -> Vec<(Value, f64)> {
    let encoded: String = expression
        .bytes()
        .map(|b| if b.is_ascii_alphanumeric() || b == b'_' { (b as char).to_string() } else { format!("%{b:02X}") })
        .collect();
    let (code, body) = http(prometheus, "GET", &format!("/api/v1/query?query={encoded}"), None, b"");
    assert_eq!(code, 200, "{body}");
    let answer: Value = serde_json::from_str(&body).unwrap();
    answer["data"]["result"]
        .as_array()
        .map(|series| {
            series.iter().map(|s| (s["metric"].clone(), s["value"][1].as_str().unwrap().parse().unwrap())).collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_real_prometheus_scrapes_the_learner_and_its_actors() {
    let Some(prometheus) = tool("prometheus") else { return };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch_dir("watch-prometheus");
    let (_learner, port, web) = serve(&dir.join("learner"));
    let id = start(port, "sequential_delivery_0");
    let actor_ports = [free_port(), free_port()];
    let _actors: Vec<Spawned> = actor_ports.iter().map(|&p| actor(port, p)).collect();
    let targets: Vec<String> = actor_ports.iter().map(|p| format!("'127.0.0.1:{p}'")).collect();
    let config = format!(
        "global:\n  scrape_interval: 1s\n  evaluation_interval: 1s\nscrape_configs:\n  - job_name: learner\n    \
         static_configs:\n      - targets: ['{web}']\n  - job_name: actors\n    static_configs:\n      - targets: [{}]\n",
        targets.join(", ")
    );
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("prometheus.yml"), config).unwrap();
    let listen = format!("127.0.0.1:{}", free_port());
    let _prometheus = Spawned::spawn(
        std::process::Command::new(prometheus)
            .arg(format!("--config.file={}", dir.join("prometheus.yml").display()))
            .arg(format!("--storage.tsdb.path={}", dir.join("tsdb").display()))
            .arg(format!("--web.listen-address={listen}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    // Prometheus answers 503 while it opens its storage: ask only once it says it is ready.
    wait_until(60.0, "Prometheus to be ready", || {
        std::net::TcpStream::connect(&listen).is_ok() && http(&listen, "GET", "/-/ready", None, b"").0 == 200
    });
    let episodes = |expression: &str| query(&listen, expression).first().map(|s| s.1);
    let selector = format!("ltlzero_episodes_total{{experiment=\"{id}\"}}");
    wait_until(90.0, "Prometheus to scrape episodes", || episodes(&selector).is_some_and(|n| n > 0.0));
    let first = episodes(&selector).unwrap();
    wait_until(60.0, "the scraped episodes to grow", || episodes(&selector).is_some_and(|n| n > first));
    wait_until(30.0, "two actors in the scraped figures", || {
        episodes(&format!("ltlzero_actors{{experiment=\"{id}\"}}")) == Some(2.0)
    });
    wait_until(30.0, "both actors' own metrics", || {
        query(&listen, "ltlzero_actor_episodes_total").iter().filter(|s| s.1 > 0.0).count() == 2
    });
    // Once stopped, the figures stand still: the scraped success is ctl's.
    ctl_text(port, &["stop", &id]);
    let stopped = status(port, &id);
    let exact = stopped["success_exact"].as_f64().unwrap();
    let success = format!("ltlzero_success_exact_ratio{{experiment=\"{id}\"}}");
    wait_until(30.0, "the scraped success to be ctl's", || {
        episodes(&format!("ltlzero_experiment_running{{experiment=\"{id}\"}}")) == Some(0.0)
            && episodes(&success).is_some_and(|v| (v - exact).abs() < 1e-9)
    });
    // Every metric the Grafana dashboard graphs is one the processes expose.
    let (_, learner_text) = http(&web, "GET", "/metrics", None, b"");
    let (_, actor_text) = http(&format!("127.0.0.1:{}", actor_ports[0]), "GET", "/metrics", None, b"");
    let grafana = std::fs::read_to_string(workspace().join("deploy/monitoring/grafana-dashboard.json")).unwrap();
    let names = metric_names(&grafana);
    assert!(names.len() >= 8, "{names:?}");
    for name in names {
        let exposed = |text: &str| {
            text.lines().any(|l| l.starts_with(&format!("{name}{{")) || l.starts_with(&format!("{name} ")))
        };
        assert!(exposed(&learner_text) || exposed(&actor_text), "the dashboard graphs {name}, which nothing exposes");
    }
}

/// The `ltlzero_…` names in a text (the Grafana dashboard's queries), histogram suffixes kept.
fn metric_names(text: &str) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("ltlzero_") {
        let tail = &rest[at..];
        let end = tail.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(tail.len());
        let name = tail[..end].to_string();
        if !names.contains(&name) {
            names.push(name);
        }
        rest = &tail[end..];
    }
    names
}

/// The DOM of `url` after its scripts ran for a few seconds, in headless Chromium.
fn rendered(chromium: &Path, url: &str, screenshot: Option<&Path>) -> String {
    let mut c = std::process::Command::new(chromium);
    c.args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--virtual-time-budget=6000"]);
    c.arg(format!(
        "--user-data-dir={}",
        std::env::temp_dir().join(format!("chromium-{}", std::process::id())).display()
    ));
    match screenshot {
        Some(path) => c.arg("--window-size=1300,1000").arg(format!("--screenshot={}", path.display())),
        None => c.arg("--dump-dom"),
    };
    let out = c.arg(url).stderr(Stdio::null()).output().unwrap();
    assert!(out.status.success(), "chromium failed on {url}");
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// The number in `data-count="N"` of the chart's point counter.
fn chart_points(dom: &str) -> usize {
    let at = dom.find("data-count=\"").expect("the chart's point counter") + "data-count=\"".len();
    dom[at..].split('"').next().unwrap().parse().unwrap()
}

#[test]
fn a_headless_browser_shows_the_experiment_its_actors_and_a_growing_chart() {
    let Some(chromium) = tool("chromium") else { return };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch_dir("watch-browser");
    let (_learner, port, web) = serve(&dir);
    let id = start(port, "office_world");
    let _actors: Vec<Spawned> = [free_port(), free_port()].iter().map(|&p| actor(port, p)).collect();
    wait_until(60.0, "episodes from both actors", || status(port, &id)["actors"] == 2);
    let page = format!("http://{web}/#token={TOKEN}");
    let first = rendered(&chromium, &page, None);
    assert!(first.contains(&id), "the page lists the experiment");
    assert_eq!(first.matches("class=\"actor\"").count(), 2, "both actors in the table");
    std::thread::sleep(std::time::Duration::from_secs(4));
    let second = rendered(&chromium, &page, None);
    assert!(
        chart_points(&second) > chart_points(&first),
        "the chart grows: {} then {}",
        chart_points(&first),
        chart_points(&second)
    );
    let artifacts = workspace().join("target/test-artifacts");
    std::fs::create_dir_all(&artifacts).unwrap();
    let shot = artifacts.join("dashboard.png");
    rendered(&chromium, &page, Some(&shot));
    assert!(std::fs::metadata(&shot).is_ok_and(|m| m.len() > 10_000), "a screenshot of the page");
    // Without the token the page gets no data: it asks for the token instead.
    let locked = rendered(&chromium, &format!("http://{web}/"), None);
    assert!(!locked.contains(&id), "the page without the token shows no experiment");
    assert!(locked.contains("the token is missing or wrong"), "it says why");
    ctl_text(port, &["stop", &id]);
}

/// A W3C WebDriver command to chromedriver at `address` (a body for POST only): its
/// `value`, which must not be an error. chromedriver keeps the connection open after its
/// answer, so the answer is read by its Content-Length, not to the end.
fn webdriver(address: &str, method: &str, path: &str, body: Option<&Value>) -> Value {
    let body = body.map_or(String::new(), Value::to_string);
    let stream = std::net::TcpStream::connect(address).unwrap();
    stream.set_read_timeout(Some(std::time::Duration::from_secs(60))).unwrap();
    let (code, text) = exchange(stream, address, method, path, None, body.len(), body.as_bytes());
    let answer: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert!(code == 200, "{method} {path}: {code} {answer}");
    answer["value"].clone()
}

#[test]
fn the_dashboards_stop_button_stops_the_experiment() {
    let (Some(chromium), Some(chromedriver)) = (tool("chromium"), tool("chromedriver")) else { return };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch_dir("watch-stop-button");
    let (_learner, port, web) = serve(&dir.join("learner"));
    let id = start(port, "office_world");
    let driver_port = free_port();
    let _driver = Spawned::spawn(
        std::process::Command::new(chromedriver)
            .arg(format!("--port={driver_port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    let driver = format!("127.0.0.1:{driver_port}");
    wait_until(30.0, "chromedriver to listen", || std::net::TcpStream::connect(&driver).is_ok());
    let options = serde_json::json!({
        "binary": chromium,
        "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--disable-background-networking", "--no-first-run",
                 format!("--user-data-dir={}", dir.join("chromium").display())],
    });
    let capabilities = serde_json::json!({"capabilities": {"alwaysMatch": {"goog:chromeOptions": options}}});
    let session =
        webdriver(&driver, "POST", "/session", Some(&capabilities))["sessionId"].as_str().unwrap().to_string();
    let at = |path: &str| format!("/session/{session}{path}");
    let page = serde_json::json!({"url": format!("http://{web}/#token={TOKEN}")});
    webdriver(&driver, "POST", &at("/url"), Some(&page));
    let find = serde_json::json!({"using": "css selector", "value": "#stop"});
    let button = webdriver(&driver, "POST", &at("/element"), Some(&find));
    let button = button.as_object().unwrap().values().next().unwrap().as_str().unwrap().to_string();
    // The page enables Stop once it has polled the experiment and seen it running.
    let enabled = |d: &str| webdriver(d, "GET", &at(&format!("/element/{button}/enabled")), None) == true;
    wait_until(30.0, "the Stop button to be enabled", || enabled(&driver));
    assert_eq!(status(port, &id)["state"], "running");
    webdriver(&driver, "POST", &at(&format!("/element/{button}/click")), Some(&serde_json::json!({})));
    wait_until(30.0, "the click to stop the experiment", || status(port, &id)["state"] == "stopped");
    // The page sees it too: Stop is disabled for an experiment that no longer runs.
    wait_until(30.0, "the page to disable Stop", || !enabled(&driver));
    webdriver(&driver, "DELETE", &at(""), None);
}

/// One HTTPS request to `address`, trusting only the CA in `ca`, for the name localhost.
fn https(address: &str, ca: &Path, path: &str, token: Option<&str>) -> (u16, String) {
    use tokio_rustls::rustls::pki_types::{CertificateDer, ServerName, pem::PemObject};
    use tokio_rustls::rustls::{ClientConfig, ClientConnection, RootCertStore, StreamOwned};
    let mut roots = RootCertStore::empty();
    for cert in CertificateDer::pem_file_iter(ca).unwrap() {
        roots.add(cert.unwrap()).unwrap();
    }
    let config = ClientConfig::builder_with_provider(ltlzero::transport::http::crypto_provider())
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let name = ServerName::try_from("localhost").unwrap();
    let connection = ClientConnection::new(std::sync::Arc::new(config), name).unwrap();
    let tcp = std::net::TcpStream::connect(address).unwrap();
    // Under the handshake's own limit (10 s): a listener that finished one handshake before
    // starting the next would keep this one waiting behind a silent client until then.
    tcp.set_read_timeout(Some(std::time::Duration::from_secs(5))).unwrap();
    exchange(StreamOwned::new(connection, tcp), address, "GET", path, token, 0, b"")
}

#[test]
fn with_a_certificate_the_http_listener_speaks_only_https() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch_dir("watch-tls");
    let (ca, cert, key) = tls_material(&dir.join("tls"), &["localhost"]);
    let tls = [std::ffi::OsStr::new("--tls-cert"), cert.as_os_str(), "--tls-key".as_ref(), key.as_os_str()];
    let (_learner, _port, url) = serve_with(&dir.join("learner"), &tls);
    let web = url.strip_prefix("https://").unwrap_or_else(|| panic!("the learner printed {url}, not https://"));

    // A client that connects and says nothing holds up no one: handshakes run side by side.
    let _silent = std::net::TcpStream::connect(web).unwrap();

    let (code, text) = https(web, &ca, "/metrics", None);
    assert_eq!(code, 200, "{text}");
    assert!(text.contains("# TYPE ltlzero_episode_log_sync_seconds histogram"), "{text}");
    assert_eq!(https(web, &ca, "/api/experiments", None).0, 401);
    let (code, text) = https(web, &ca, "/api/experiments", Some(TOKEN));
    assert_eq!(code, 200, "{text}");
    assert!(serde_json::from_str::<Value>(&text).unwrap().is_array(), "{text}");

    // Plain HTTP gets no HTTP answer: the token would have crossed in the clear.
    let mut plain = std::net::TcpStream::connect(web).unwrap();
    plain.set_read_timeout(Some(std::time::Duration::from_secs(30))).unwrap();
    plain.write_all(b"GET /metrics HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n").unwrap();
    let mut answer = Vec::new();
    let _ = plain.read_to_end(&mut answer);
    assert!(!answer.starts_with(b"HTTP/"), "{}", String::from_utf8_lossy(&answer));
    // And the listener still serves after it.
    assert_eq!(https(web, &ca, "/healthz", None).0, 200);
}
