//! Scratch directories for tests: removed when the test ends, so runs leave nothing in the
//! system's temp directory; kept (and named on stderr) when the test fails, to look at.

use std::ops::Deref;
use std::path::Path;

/// A fresh directory under the system's temp directory; derefs to its path.
pub struct Scratch(tempfile::TempDir);

/// A new scratch directory whose name starts with `krok-{name}-`.
pub fn scratch(name: &str) -> Scratch {
    Scratch(tempfile::Builder::new().prefix(&format!("krok-{name}-")).tempdir().expect("create a scratch directory"))
}

impl Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        self
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        // A failing test's files are what one needs to see why.
        if std::thread::panicking() {
            self.0.disable_cleanup(true);
            eprintln!("kept the failing test's files in {}", self.0.path().display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_removed_when_dropped() {
        let s = scratch("scratch-test");
        std::fs::write(s.join("a"), b"x").unwrap();
        let p = s.to_path_buf();
        assert!(p.join("a").exists());
        drop(s);
        assert!(!p.exists());
    }

    #[test]
    fn is_kept_when_the_test_fails() {
        let kept = std::thread::spawn(|| {
            let s = scratch("scratch-test");
            let p = s.to_path_buf();
            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
                let _s = s;
                panic!("a failing test");
            }));
            p
        })
        .join()
        .unwrap();
        assert!(kept.exists());
        std::fs::remove_dir_all(&kept).unwrap();
    }
}
