//! Several hosts on one machine: network namespaces joined by veth pairs, addresses from
//! 198.18.0.0/15 (reserved for such tests). The learner runs in one namespace, two actors in
//! two others, over gRPC with a token and TLS. Cutting one actor's link leaves the learner
//! training with the other; the cut actor rejoins when its link returns. The test makes and
//! removes its namespaces itself, and is skipped with a message where it cannot (not root,
//! no iproute2).

use ltlzero_tests::{Spawned, binary, case_path, in_ci, scratch_dir, tls_material, wait_until};
use serde_json::Value;
use std::process::{Command, Stdio};

const TOKEN: &str = "multi-host-token";

/// Namespaces and links, removed when dropped (after the processes inside, which are
/// declared later and so dropped first).
struct Hosts {
    names: Vec<String>,
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for name in &self.names {
            let _ = Command::new("ip").args(["netns", "del", name]).status();
        }
    }
}

fn ip(args: &[&str]) -> bool {
    Command::new("ip").args(args).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

fn must(args: &[&str]) {
    assert!(ip(args), "ip {}", args.join(" "));
}

/// Learner `l`, actors `a1` and `a2`: `l` is 198.18.<k>.1 towards actor k at 198.18.<k>.2.
fn make_hosts() -> Option<(Hosts, [String; 3], [String; 2])> {
    let tag = std::process::id() % 100_000;
    let names = [format!("ltlz{tag}l"), format!("ltlz{tag}a1"), format!("ltlz{tag}a2")];
    let root = Command::new("id").arg("-u").output().ok().is_some_and(|o| o.stdout == b"0\n");
    if !root || !ip(&["netns", "add", &names[0]]) {
        eprintln!(
            "skipped: network namespaces cannot be made here (root: {root}; needs root, iproute2 and CAP_SYS_ADMIN{})",
            if in_ci() { "; CI" } else { "" }
        );
        return None;
    }
    let hosts = Hosts { names: names.to_vec() };
    let mut actor_links = Vec::new();
    for k in 1..=2 {
        must(&["netns", "add", &names[k]]);
        let (near, far) = (format!("v{tag}l{k}"), format!("v{tag}a{k}"));
        must(&["link", "add", &near, "type", "veth", "peer", "name", &far]);
        must(&["link", "set", &near, "netns", &names[0]]);
        must(&["link", "set", &far, "netns", &names[k]]);
        must(&["-n", &names[0], "addr", "add", &format!("198.18.{k}.1/24"), "dev", &near]);
        must(&["-n", &names[k], "addr", "add", &format!("198.18.{k}.2/24"), "dev", &far]);
        must(&["-n", &names[0], "link", "set", &near, "up"]);
        must(&["-n", &names[k], "link", "set", &far, "up"]);
        must(&["-n", &names[k], "link", "set", "lo", "up"]);
        actor_links.push(far);
    }
    must(&["-n", &names[0], "link", "set", "lo", "up"]);
    Some((hosts, names, [actor_links[0].clone(), actor_links[1].clone()]))
}

/// A command run inside namespace `host`.
fn on(host: &str, program: &std::path::Path) -> Command {
    let mut command = Command::new("ip");
    command.args(["netns", "exec", host]).arg(program).env("LTLZERO_TOKEN", TOKEN);
    command
}

#[test]
fn actors_on_other_hosts_train_over_tls_and_survive_a_cut_link() {
    let Some((_hosts, names, links)) = make_hosts() else { return };
    let dir = scratch_dir("multi-host");
    let (ca, cert, key) = tls_material(&dir.join("tls"), &["198.18.1.1", "198.18.2.1"]);
    let (learner_bin, actor_bin) = (binary("learner"), binary("actor"));
    let _learner = Spawned::spawn(
        on(&names[0], &learner_bin)
            .args(["serve", "--listen", "0.0.0.0:50051", "--data-dir"])
            .arg(dir.join("data"))
            .arg("--tls-cert")
            .arg(&cert)
            .arg("--tls-key")
            .arg(&key)
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
    );
    // People reach the learner from the first actor's host.
    let ctl = |args: &[&str]| {
        on(&names[1], &learner_bin)
            .args(["ctl", "--learner", "https://198.18.1.1:50051", "--tls-ca"])
            .arg(&ca)
            .args(args)
            .output()
            .unwrap()
    };
    wait_until(30.0, "the learner to listen", || ctl(&["list"]).status.success());
    let case = case_path("office_world");
    let settings = ["slip=0.8", "horizon=100", "target_fraction=1", "max_seconds=300"];
    let mut args = vec!["start", case.to_str().unwrap()];
    for s in &settings {
        args.extend(["--set", s]);
    }
    let started = ctl(&args);
    assert!(started.status.success(), "{}", String::from_utf8_lossy(&started.stderr));
    let id = String::from_utf8(started.stdout).unwrap().lines().last().unwrap().to_string();
    let status = || -> Value {
        let out = ctl(&["status", &id, "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let playing = |s: &Value| -> Vec<String> {
        s["actor_details"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["episodes"].as_u64().unwrap() > 0)
            .map(|a| a["actor_run_id"].as_str().unwrap().to_string())
            .collect()
    };
    let logs: Vec<_> = (1..=2).map(|k| dir.join(format!("actor{k}.log"))).collect();
    let _actors: Vec<Spawned> = (1..=2)
        .map(|k| {
            Spawned::spawn(
                on(&names[k], &actor_bin)
                    .args(["run", "--learner", &format!("https://198.18.{k}.1:50051"), "--tls-ca"])
                    .arg(&ca)
                    .env("RAYON_NUM_THREADS", "1")
                    .stdout(Stdio::null())
                    .stderr(std::fs::File::create(&logs[k - 1]).unwrap()),
            )
        })
        .collect();
    let actor_log = |k: usize| std::fs::read_to_string(&logs[k - 1]).unwrap_or_default();
    wait_until(90.0, "both remote actors to play", || playing(&status()).len() == 2);

    // Cut the second actor's link for 25 s, long enough for both ends to give the
    // connection up (HTTP/2 keep-alives): the learner goes on with the first actor.
    must(&["-n", &names[2], "link", "set", &links[1], "down"]);
    let cut = std::time::Instant::now();
    let before = status()["episodes"].as_u64().unwrap();
    wait_until(90.0, "training to go on without the cut actor", || {
        status()["episodes"].as_u64().unwrap() >= before + 10
    });
    std::thread::sleep(std::time::Duration::from_secs(25).saturating_sub(cut.elapsed()));
    assert_eq!(status()["state"], "running");
    let known = playing(&status());

    // The link returns: the cut actor rejoins (a fresh run id) and plays again.
    must(&["-n", &names[2], "link", "set", &links[1], "up"]);
    let rejoined = (0..1200).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(100));
        playing(&status()).iter().any(|run| !known.contains(run))
    });
    assert!(rejoined, "the cut actor did not rejoin within 120 s; its log:\n{}", actor_log(2));
    assert!(ctl(&["stop", &id]).status.success());
    let _ = std::fs::remove_dir_all(&dir);
}
