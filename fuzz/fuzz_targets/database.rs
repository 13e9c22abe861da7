//! The database opener: any bytes at the database path give an open,
//! checked database or an error, never a panic or an unbounded allocation.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rewag_db::Database;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("db.safetensors");
    std::fs::write(&path, data).expect("writing the input");
    if let Ok(db) = Database::open(&path) {
        let dim = db.meta().dim;
        assert_eq!(db.descriptors().len(), db.len() * dim);
        assert!(db.descriptors().iter().all(|v| v.is_finite()));
    }
});
