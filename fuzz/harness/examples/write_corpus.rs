//! Writes the seed corpus of every target to `fuzz/corpus/<target>/` (see `seeds`):
//! `cargo run -p firefield-fuzz-harness --example write_corpus`.

use std::path::PathBuf;

use anyhow::Context as _;
use firefield_fuzz_harness::{TARGETS, seeds};

fn main() -> anyhow::Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../corpus");
    for target in TARGETS {
        let dir = root.join(target.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let seeds = seeds::seeds(target.name);
        for seed in &seeds {
            let path = dir.join(&seed.name);
            std::fs::write(&path, &seed.bytes)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        println!(
            "{}: {} seeds in {}",
            target.name,
            seeds.len(),
            dir.display()
        );
    }
    Ok(())
}
