//! The engine's version for stored tracks: the package version alone never changes between
//! releases, so a track stored by an older engine would be served after an upgrade. A hash
//! of the engine's sources changes with every change to what it computes (and, harmlessly,
//! with comments: those tracks are recomputed in the background).

use std::path::Path;

fn visit(dir: &Path, files: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            visit(&p, files);
        } else if p.extension().is_some_and(|x| x == "rs") {
            files.push(p);
        }
    }
}

#[path = "src/fnv.rs"]
mod fnv;

fn main() {
    let src = Path::new("src");
    println!("cargo:rerun-if-changed=src");
    let mut files = Vec::new();
    visit(src, &mut files);
    files.sort();
    // Each file's path and bytes, in order: stable across builds and machines.
    let h = fnv::fnv1a(files.iter().flat_map(|f| {
        let name = f.strip_prefix(src).unwrap_or(f).to_string_lossy().replace('\\', "/");
        name.into_bytes().into_iter().chain(std::fs::read(f).unwrap_or_default())
    }));
    println!("cargo:rustc-env=KROK_ENGINE_SOURCE_HASH={:012x}", h & 0xffff_ffff_ffff);
}
