//! The soak's machines on one machine: a network namespace for the learner and one per
//! remote actor, joined by veth pairs (addresses from 198.18.0.0/15, reserved for such
//! tests), a control link from this process's namespace that is never cut, and a small
//! tmpfs as the learner's disk, which can be filled. All of it is removed when dropped.
//! It needs root (CAP_SYS_ADMIN) and iproute2; without them the soak runs on loopback and
//! the ordinary disk, and says which faults it could not make.

use anyhow::{Context, bail};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let status = Command::new("ip").args(args).stderr(Stdio::null()).status().context("cannot run `ip`")?;
    if !status.success() {
        bail!("`ip {}` failed ({status})", args.join(" "));
    }
    Ok(())
}

/// Namespaces `<tag>l` (the learner) and `<tag>a<k>` (remote actor k), each actor linked
/// to the learner at 198.18.<k>.1 (the learner's side) and 198.18.<k>.2.
pub struct Hosts {
    tag: String,
    actors: usize,
}

impl Hosts {
    /// Makes the namespaces, or says why it cannot.
    pub fn make(actors: usize) -> anyhow::Result<Hosts> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            bail!("not root");
        }
        let tag = format!("chaos{}", std::process::id() % 100_000);
        ip(&["netns", "add", &format!("{tag}l")])?;
        let hosts = Hosts { tag, actors };
        let learner = hosts.learner_namespace();
        ip(&["-n", &learner, "link", "set", "lo", "up"])?;
        for k in 1..=actors {
            let host = hosts.actor_namespace(k);
            ip(&["netns", "add", &host])?;
            ip(&["-n", &host, "link", "set", "lo", "up"])?;
            hosts.link(k, Some(&host))?;
        }
        // The control link: this namespace to the learner's, at 198.18.0.1 / 198.18.0.2.
        hosts.link(0, None)?;
        Ok(hosts)
    }

    pub fn learner_namespace(&self) -> String {
        format!("{}l", self.tag)
    }

    pub fn actor_namespace(&self, k: usize) -> String {
        format!("{}a{k}", self.tag)
    }

    /// The veth ends of link `k` (interface names stay under 16 bytes).
    fn ends(&self, k: usize) -> (String, String) {
        let short = &self.tag[5..];
        (format!("v{short}l{k}"), format!("v{short}a{k}"))
    }

    /// A veth pair between the learner's namespace and `host` (None: this one).
    fn link(&self, k: usize, host: Option<&str>) -> anyhow::Result<()> {
        let (near, far) = self.ends(k);
        let learner = self.learner_namespace();
        ip(&["link", "add", &near, "type", "veth", "peer", "name", &far])?;
        ip(&["link", "set", &near, "netns", &learner])?;
        ip(&["-n", &learner, "addr", "add", &format!("198.18.{k}.1/24"), "dev", &near])?;
        ip(&["-n", &learner, "link", "set", &near, "up"])?;
        match host {
            Some(host) => {
                ip(&["link", "set", &far, "netns", host])?;
                ip(&["-n", host, "addr", "add", &format!("198.18.{k}.2/24"), "dev", &far])?;
                ip(&["-n", host, "link", "set", &far, "up"])
            }
            None => {
                ip(&["addr", "add", &format!("198.18.{k}.2/24"), "dev", &far])?;
                ip(&["link", "set", &far, "up"])
            }
        }
    }

    /// Cuts (or restores) remote actor k's link, at the learner's end.
    pub fn set_link(&self, k: usize, up: bool) -> anyhow::Result<()> {
        ip(&["-n", &self.learner_namespace(), "link", "set", &self.ends(k).0, if up { "up" } else { "down" }])
    }

    /// `program` run inside namespace `host`.
    pub fn command(&self, host: &str, program: &Path) -> Command {
        let mut command = Command::new("ip");
        command.args(["netns", "exec", host]).arg(program);
        command
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth ends in it, and with them their peers.
        let mut names = vec![self.learner_namespace()];
        names.extend((1..=self.actors).map(|k| self.actor_namespace(k)));
        for name in names {
            let _ = ip(&["netns", "del", &name]);
        }
    }
}

/// A tmpfs of a given size mounted for the learner's data, unmounted when dropped.
pub struct SmallDisk {
    mount: PathBuf,
}

/// The file that fills the disk.
const BALLAST: &str = "ballast";

impl SmallDisk {
    pub fn mount(at: &Path, mib: u64) -> anyhow::Result<SmallDisk> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            bail!("not root");
        }
        std::fs::create_dir_all(at)?;
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mib}m"), "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .context("cannot run `mount`")?;
        if !status.success() {
            bail!("`mount -t tmpfs` failed ({status})");
        }
        Ok(SmallDisk { mount: at.to_path_buf() })
    }

    /// Fills the disk to the last byte; returns how many bytes that took.
    pub fn fill(&self) -> anyhow::Result<u64> {
        let path = self.mount.join(BALLAST);
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&path)?;
        let chunk = vec![0xa5u8; 1 << 16];
        let mut written = 0u64;
        loop {
            match file.write(&chunk) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(e) if e.kind() == std::io::ErrorKind::StorageFull => break,
                Err(e) => return Err(e).context("filling the disk"),
            }
        }
        // The last partial page: byte by byte would be slow, small writes are enough.
        while matches!(file.write(&chunk[..512]), Ok(n) if n > 0) {
            written += 512;
        }
        Ok(written)
    }

    /// Gives the space back.
    pub fn free(&self) -> anyhow::Result<()> {
        std::fs::remove_file(self.mount.join(BALLAST)).context("freeing the disk")
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.mount).stderr(Stdio::null()).status();
    }
}
