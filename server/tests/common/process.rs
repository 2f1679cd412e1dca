//! `krok` as a child process, for tests that kill it (`kill -9`) or run several replicas.

use super::ADMIN_KEY;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// The `krok` binary: $KROK_BIN, or target/<profile>/krok (built if missing). Built with the
/// workspace's features (`--workspace --bin`), as `cargo test --workspace` already built it: `-p krok`
/// unifies features differently and would rebuild it (and half its dependencies).
pub fn krok_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("KROK_BIN") {
        return p.into();
    }
    // This test binary is target/<profile>/deps/<test>-…; krok is two levels up.
    let exe = std::env::current_exe().expect("test exe");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir").to_path_buf();
    let bin = dir.join("krok");
    let release = dir.file_name().is_some_and(|n| n == "release");
    let mut cmd = Command::new(env!("CARGO"));
    cmd.args(["build", "-q", "--workspace", "--bin", "krok"]).current_dir(super::repo_root());
    if release {
        cmd.arg("--release");
    }
    assert!(cmd.status().expect("cargo build -p krok").success(), "building krok failed");
    bin
}

/// `krok serve` on `db` with `extra` arguments; the child and its base URL.
pub fn spawn_serve(db: &str, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(krok_bin())
        .args(["serve", "--addr", "127.0.0.1:0", "--db", db])
        .args(extra)
        .env("KROK_ADMIN_KEY", ADMIN_KEY)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("krok serve starts");
    let out = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(out).lines();
    let addr = loop {
        let line = lines.next().expect("krok serve printed its address").expect("utf-8");
        if let Some(a) = line.strip_prefix("krok: listening on ") {
            break a.trim().to_string();
        }
    };
    // Keep draining stdout so the child never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (child, addr)
}

/// `krok worker` on `db` with `extra` arguments, once it runs.
pub fn spawn_worker(db: &str, extra: &[&str]) -> Child {
    let mut child =
        Command::new(krok_bin()).args(["worker", "--db", db]).args(extra).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("krok worker starts");
    let out = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(out).lines();
    loop {
        let line = lines.next().expect("krok worker printed that it runs").expect("utf-8");
        if line.starts_with("krok: worker running") {
            break;
        }
    }
    std::thread::spawn(move || for _ in lines {});
    child
}

/// A child killed (SIGKILL) and reaped when this goes, so a failing test leaves no server
/// running.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
