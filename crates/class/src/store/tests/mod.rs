//! The store's unit tests: each table in memory and in a file reopened, the migrations, the
//! URL forms. (The kill -9 test is crates/class/tests/durability.rs.)

mod migrations;
mod tables;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::Store;

/// A directory of its own under the system's temp dir, removed when dropped.
pub(super) struct TempDir(PathBuf);

impl TempDir {
    pub(super) fn new() -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "sea-class-store-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub(super) fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    pub(super) fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `fill` on an in-memory store and on a file store; for the file, reads `listing` before
/// and after closing and reopening it: the rows must come back the same.
pub(super) fn in_memory_and_reopened<T: PartialEq + std::fmt::Debug>(
    fill: impl Fn(&Store),
    listing: impl Fn(&Store) -> T,
) {
    fill(&Store::open_in_memory().unwrap());
    let dir = TempDir::new();
    let url = format!("sqlite://{}", dir.file("class.db").display());
    let store = Store::open(&url).unwrap();
    fill(&store);
    let before = listing(&store);
    drop(store);
    let after = listing(&Store::open(&url).unwrap());
    assert_eq!(before, after, "the rows after reopening the file");
}
