//! The loop: iteration `i` of seed `S` draws its own RNG from (S, i), so `--seed S --only i`
//! replays it exactly; each input runs under `catch_unwind`, a watchdog thread flags one
//! that runs past the hang limit; findings are saved with a line to replay them.

use crate::mutate::{self, Pools};
use crate::seeds::Seeds;
use crate::targets::{self, Stats};
use crate::{Input, Seed, json};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct Config {
    /// Stop after this long.
    pub secs: Option<f64>,
    /// Stop after this many iterations.
    pub iters: Option<u64>,
    pub seed: u64,
    /// Run only this iteration (a replay).
    pub only: Option<u64>,
    /// An input running longer than this is a hang (the process exits with 2).
    pub hang_secs: f64,
    /// Where findings are saved.
    pub out_dir: PathBuf,
    /// Print progress every 15 s.
    pub progress: bool,
}

#[derive(Debug, Default)]
pub struct Summary {
    pub iters: u64,
    pub secs: f64,
    pub panics: u64,
    pub unclear: u64,
    /// Distinct findings (panic location or unclear-error kind) → (count, first iteration).
    pub distinct: BTreeMap<String, (u64, u64)>,
    pub by_kind: BTreeMap<&'static str, u64>,
    pub stats: Stats,
    /// The slowest input: seconds, iteration, seed name.
    pub slowest: (f64, u64, String),
    /// The slowest mutation, seconds.
    pub slowest_mutation: f64,
}

impl Summary {
    pub fn findings(&self) -> u64 {
        self.panics + self.unclear
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let rate = self.iters as f64 / self.secs.max(1e-9);
        writeln!(
            f,
            "krok-fuzz: {} iterations in {:.1} s ({rate:.1}/s): {} panics, 0 hangs, {} unclear rejections",
            self.iters, self.secs, self.panics, self.unclear
        )?;
        writeln!(f, "  inputs: {:?}", self.by_kind)?;
        writeln!(f, "  outcomes: {:?}", self.stats.0)?;
        writeln!(
            f,
            "  slowest input: {:.2} s (iteration {}, {}); slowest mutation {:.2} s",
            self.slowest.0, self.slowest.1, self.slowest.2, self.slowest_mutation
        )?;
        for (what, (n, first)) in &self.distinct {
            writeln!(f, "  FINDING x{n} (first at iteration {first}): {what}")?;
        }
        Ok(())
    }
}

static PANIC: Mutex<Option<String>> = Mutex::new(None);

struct Current {
    started: Instant,
    iter: u64,
    seed: String,
    input: Input,
}

static CURRENT: Mutex<Option<Current>> = Mutex::new(None);

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic elsewhere never leaves these half-written: the data is still good.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// SplitMix64 of the run seed and the iteration: independent, reproducible streams.
fn iter_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed ^ i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Iteration `i`'s input: a seed of a kind drawn by weight, mutated (rarely left as is).
pub fn make(seeds: &Seeds, rng: &mut StdRng) -> Option<(String, Input)> {
    let pools = Pools { lines: &seeds.lines, tokens: &seeds.tokens };
    let kinds: [(&[Seed], u32); 4] = [(&seeds.logs, 70), (&seeds.batches, 12), (&seeds.sensorlogger, 9), (&seeds.osmand, 9)];
    let total: u32 = kinds.iter().filter(|k| !k.0.is_empty()).map(|k| k.1).sum();
    let mut r = rng.random_range(0..total.max(1));
    let list = kinds.iter().filter(|k| !k.0.is_empty()).find(|k| {
        let hit = r < k.1;
        r = r.saturating_sub(k.1);
        hit
    })?;
    let seed = &list.0[rng.random_range(0..list.0.len())];
    let keep = rng.random_bool(0.03);
    let input = match &seed.input {
        _ if keep => seed.input.clone(),
        Input::Log(files) => Input::Log(mutate::log(rng, files, &pools)),
        Input::Batches(bodies) => {
            let mut b: Vec<Vec<u8>> = bodies.iter().map(|x| if rng.random_bool(0.5) { json::mutate(rng, x) } else { x.clone() }).collect();
            if b.len() > 1 && rng.random_bool(0.1) {
                b.remove(rng.random_range(0..b.len()));
            }
            if rng.random_bool(0.1) {
                let i = rng.random_range(0..b.len().max(1));
                if let Some(x) = b.get(i).cloned() {
                    b.push(x);
                }
            }
            Input::Batches(b)
        }
        Input::SensorLogger(body) => Input::SensorLogger(json::mutate(rng, body)),
        Input::Osmand { query, body } => {
            let q = if rng.random_bool(0.7) { mutate::query(rng, query) } else { query.clone() };
            let b = if body.is_empty() || rng.random_bool(0.5) { body.clone() } else { mutate::query(rng, body) };
            let b = if rng.random_bool(0.1) { mutate::bytes(rng, &b) } else { b };
            Input::Osmand { query: q, body: b }
        }
    };
    Some((seed.name.clone(), input))
}

/// Save an input and what it did; returns the directory.
pub fn save(out: &Path, seed: u64, iter: u64, input: &Input, what: &str) -> PathBuf {
    let dir = out.join(format!("{}-seed{seed}-iter{iter}", input.kind()));
    let _ = std::fs::create_dir_all(&dir);
    let safe = |n: &str| n.replace(['/', '\\'], "__").replace('\0', "NUL");
    match input {
        Input::Log(files) => {
            for (k, (n, d)) in files.iter().enumerate() {
                let _ = std::fs::write(dir.join(format!("{k:02}-{}", safe(n))), d);
            }
        }
        Input::Batches(b) => {
            for (k, d) in b.iter().enumerate() {
                let _ = std::fs::write(dir.join(format!("batch-{k:02}.json")), d);
            }
        }
        Input::SensorLogger(b) => {
            let _ = std::fs::write(dir.join("body.json"), b);
        }
        Input::Osmand { query, body } => {
            let _ = std::fs::write(dir.join("query.txt"), query);
            let _ = std::fs::write(dir.join("body.txt"), body);
        }
    }
    let replay = format!("cargo run --release -p krok-fuzz -- --seed {seed} --only {iter}");
    let _ = std::fs::write(dir.join("finding.txt"), format!("{what}\n\nreplay: {replay}\n"));
    dir
}

/// Largest number of findings saved to disk in one run.
const MAX_SAVED: usize = 50;

/// Run the fuzz loop.
pub fn run(cfg: &Config, seeds: &Seeds) -> Summary {
    let prev_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(non-string panic)".into());
        let at = info.location().map_or_else(|| "?".into(), |l| format!("{}:{}", l.file(), l.line()));
        *lock(&PANIC) = Some(format!("panic at {at}: {msg}"));
    }));
    let done = std::sync::Arc::new(AtomicBool::new(false));
    let watchdog = {
        let (done, hang, out, seed) = (done.clone(), cfg.hang_secs, cfg.out_dir.clone(), cfg.seed);
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                let cur = lock(&CURRENT);
                if let Some(c) = cur.as_ref().filter(|c| c.started.elapsed().as_secs_f64() > hang) {
                    let what = format!("HANG: iteration {} ({}) still running after {hang} s", c.iter, c.seed);
                    let dir = save(&out, seed, c.iter, &c.input, &what);
                    eprintln!("krok-fuzz: {what}; input saved in {}; replay: --seed {seed} --only {}", dir.display(), c.iter);
                    std::process::exit(2);
                }
            }
        })
    };

    let t0 = Instant::now();
    let mut s = Summary::default();
    let mut saved = 0;
    let mut last_progress = Instant::now();
    let range: Box<dyn Iterator<Item = u64>> = match cfg.only {
        Some(i) => Box::new(std::iter::once(i)),
        None => Box::new(0..),
    };
    for i in range {
        if cfg.iters.is_some_and(|n| s.iters >= n) || cfg.secs.is_some_and(|secs| t0.elapsed().as_secs_f64() >= secs) {
            break;
        }
        let mut rng = StdRng::seed_from_u64(iter_seed(cfg.seed, i));
        let made = Instant::now();
        let Some((seed_name, input)) = make(seeds, &mut rng) else { break };
        // The harness's own time: a mutation must stay cheap next to the run.
        s.slowest_mutation = s.slowest_mutation.max(made.elapsed().as_secs_f64());
        *s.by_kind.entry(input.kind()).or_default() += 1;
        *lock(&CURRENT) = Some(Current { started: Instant::now(), iter: i, seed: seed_name.clone(), input: input.clone() });
        let started = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| targets::run(&input, &mut rng)));
        let took = started.elapsed().as_secs_f64();
        *lock(&CURRENT) = None;
        s.iters += 1;
        if took > s.slowest.0 {
            s.slowest = (took, i, seed_name.clone());
        }
        let mut found: Vec<(String, String)> = Vec::new();
        match r {
            Err(_) => {
                s.panics += 1;
                let msg = lock(&PANIC).take().unwrap_or_else(|| "panic (no message)".into());
                found.push((msg.clone(), msg));
            }
            Ok(o) => {
                s.stats.merge(&o.stats);
                for u in o.unclear {
                    s.unclear += 1;
                    // The kind of problem, without the input-specific tail.
                    let key = u.split(": ").take(2).collect::<Vec<_>>().join(": ");
                    found.push((key.chars().take(160).collect(), u));
                }
            }
        }
        for (key, full) in found {
            let e = s.distinct.entry(key).or_insert((0, i));
            e.0 += 1;
            if e.0 == 1 && saved < MAX_SAVED {
                saved += 1;
                let dir = save(&cfg.out_dir, cfg.seed, i, &input, &format!("{full}\n(seed input: {seed_name})"));
                eprintln!("krok-fuzz: iteration {i} ({seed_name}): {full}\n  saved in {}", dir.display());
            }
        }
        if cfg.progress && last_progress.elapsed() > Duration::from_secs(15) {
            last_progress = Instant::now();
            eprintln!("krok-fuzz: {} iterations, {:.0} s, {} findings", s.iters, t0.elapsed().as_secs_f64(), s.findings());
        }
    }
    s.secs = t0.elapsed().as_secs_f64();
    done.store(true, Ordering::Relaxed);
    let _ = watchdog.join();
    std::panic::set_hook(prev_hook);
    s
}
