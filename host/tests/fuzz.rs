//! A bounded fuzz run of the host's own file parsers: registry files and the history of
//! measured times, from seeded mutations of valid ones. Neither may panic; a registry file
//! is parsed or refused naming itself, and a history is read (a corrupt one set aside, never
//! lost) with every mean it yields usable as a time.

#[path = "../../tests/fuzz/mutate.rs"]
mod mutate;

use std::cell::Cell;
use std::path::Path;
use trex_host::registry::{Entry, history};

fn registry_files() -> Vec<Vec<u8>> {
    mutate::files_in(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../registry.d"),
        "toml",
    )
}

#[test]
fn mutated_registry_files_are_parsed_or_refused_naming_the_file() {
    let file = Path::new("/etc/trex/registry.d/fuzzed.toml");
    let (parsed, refused) = (Cell::new(0), Cell::new(0));
    mutate::run(0x7265_6731, 3000, &registry_files(), |bytes| {
        let Ok(text) = std::str::from_utf8(bytes) else {
            return; // `Entry::read` reads UTF-8 text; invalid UTF-8 is refused before parsing.
        };
        match Entry::parse(file, text) {
            Ok(entry) => {
                assert!(!entry.library.trim().is_empty());
                assert!(entry.config.is_object(), "{}", entry.config);
                parsed.set(parsed.get() + 1);
            }
            Err(e) => {
                let text = e.to_string();
                assert!(text.starts_with(&file.display().to_string()), "{text:.300}");
                mutate::assert_short(&text, 2000);
                refused.set(refused.get() + 1);
            }
        }
    });
    assert!(
        parsed.get() > 100 && refused.get() > 500,
        "{} parsed, {} refused",
        parsed.get(),
        refused.get()
    );
}

#[test]
fn mutated_history_files_are_read_or_set_aside_never_a_panic() {
    let dir = std::env::temp_dir().join(format!("trex-history-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let valid = dir.join("valid.json");
    let samples: Vec<(String, f64)> =
        [("CenterPointExtractor", 0.0013), ("SE3PoseEstimator", 0.21)]
            .iter()
            .flat_map(|(t, s)| (0..5).map(move |i| (t.to_string(), s * (1.0 + 0.1 * f64::from(i)))))
            .collect();
    history::record(&valid, &samples).expect("write a valid history");
    let original = std::fs::read(&valid).unwrap();
    let path = dir.join("history.json");
    let (read, set_aside) = (Cell::new(0), Cell::new(0));
    mutate::run(0x6869_7374, 1500, &[original], |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let loaded = history::load(&path).expect("a corrupt history is set aside, not an error");
        for (tool, stats) in &loaded.history.tools {
            if let Some(mean) = stats.mean_s() {
                assert!(mean.is_finite() && mean >= 0.0, "{tool}: mean {mean}");
            }
        }
        match loaded.warning {
            Some(_) => {
                set_aside.set(set_aside.get() + 1);
                // Set aside, not deleted: the corrupt bytes are still there under a new name.
                assert!(!path.exists(), "the corrupt file was moved");
            }
            None => read.set(read.get() + 1),
        }
    });
    let kept = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().contains(".corrupt-"))
        })
        .count();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        kept,
        set_aside.get(),
        "every corrupt file is kept under its own name"
    );
    assert!(
        read.get() > 50 && set_aside.get() > 300,
        "{} read, {} set aside",
        read.get(),
        set_aside.get()
    );
}
