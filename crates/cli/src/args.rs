//! Value parsers for numeric flags: a value that cannot mean anything
//! (NaN, a negative noise, a field of view no pinhole camera has) is refused
//! by clap with the valid range, before any work starts.

/// Any finite number (an angle, an offset); the other parsers start here.
pub fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{s} is not a finite number"))
    }
}

/// A finite number ≥ 0 (a noise level: 0 is noiseless).
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is negative; it must be ≥ 0"))
    }
}

/// A finite number > 0 (a spread, a distance).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be > 0"))
    }
}

/// A pinhole camera's horizontal field of view, degrees: 1 ≤ FOV < 180.
pub fn fov_deg(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if (1.0..180.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{v}° is no pinhole camera's field of view; it must be in 1…180° (180 excluded)"
        ))
    }
}

/// A count of at least 1 (a batch, a number of views).
pub fn count(s: &str) -> Result<usize, String> {
    let v: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a whole number"))?;
    if v >= 1 {
        Ok(v)
    } else {
        Err("0 does nothing; it must be at least 1".into())
    }
}

/// An RFC 3339 / ISO 8601 date and time with its offset
/// ("2011-09-26T13:02:25Z", "2026-06-01T08:00:00+02:00"), in UTC.
pub fn start_time(s: &str) -> Result<chrono::DateTime<chrono::Utc>, String> {
    chrono::DateTime::parse_from_rfc3339(s.trim())
        .map(|t| t.to_utc())
        .map_err(|e| {
            format!("{s:?} is not an ISO 8601 date and time with an offset, e.g. 2011-09-26T13:02:25Z ({e})")
        })
}

/// Makes `dir` (and its parents) and checks that a file can be written in
/// it, so that a run into an unwritable folder fails before its work, not
/// after.
pub fn writable_folder(dir: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    if dir.is_file() {
        anyhow::bail!("--out {} is a file, not a folder", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let probe = dir.join(".rewag-write-probe");
    std::fs::write(&probe, b"").with_context(|| format!("{} is not writable", dir.display()))?;
    std::fs::remove_file(&probe).with_context(|| format!("removing {}", probe.display()))?;
    Ok(())
}

/// Checks that an output file can be made at `path`: not an existing
/// folder, its folder made and writable.
pub fn writable_file(path: &std::path::Path) -> anyhow::Result<()> {
    if path.is_dir() {
        anyhow::bail!("--out {} is a folder; give a file name", path.display());
    }
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => writable_folder(dir),
        _ => writable_folder(std::path::Path::new(".")),
    }
}

/// Bytes of memory the filter holds per particle: the state, weights and
/// per-step buffers (about 84 measured at 10⁸ particles), with a margin.
pub const BYTES_PER_PARTICLE: f64 = 96.0;

/// Memory the system can give a new allocation now (Linux: MemAvailable of
/// /proc/meminfo); `None` where it cannot be read.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// Refuses a particle count whose state alone would not fit in the memory
/// available (a run that asks too much is aborted by the allocator, or
/// swaps for hours).
pub fn particles_fit(particles: usize) -> anyhow::Result<()> {
    let need = particles as f64 * BYTES_PER_PARTICLE;
    if let Some(available) = available_memory() {
        if need > available {
            anyhow::bail!(
                "--particles {particles} needs about {:.1} GB for the filter, and {:.1} GB are available",
                need / 1e9,
                available / 1e9
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonsense_numbers_are_refused_with_the_range() {
        for bad in ["nan", "NaN", "inf", "-inf", "x", ""] {
            assert!(finite(bad).is_err(), "{bad}");
            assert!(non_negative(bad).is_err(), "{bad}");
        }
        assert_eq!(non_negative("0"), Ok(0.0));
        assert!(non_negative("-1").unwrap_err().contains("≥ 0"));
        assert!(positive("0").is_err());
        assert_eq!(positive("900"), Ok(900.0));
        assert_eq!(fov_deg("72"), Ok(72.0));
        for bad in ["0", "180", "400", "-90"] {
            assert!(fov_deg(bad).unwrap_err().contains("1…180"), "{bad}");
        }
        assert_eq!(finite("-30"), Ok(-30.0));
        assert_eq!(count("64"), Ok(64));
        assert!(count("0").unwrap_err().contains("at least 1"));
        assert!(count("-1").is_err());
    }

    #[test]
    fn output_paths_are_checked_before_work() {
        let tmp = tempfile::tempdir().unwrap();
        let nested = tmp.path().join("a/b");
        writable_folder(&nested).unwrap();
        assert!(nested.is_dir());
        assert!(
            std::fs::read_dir(&nested).unwrap().next().is_none(),
            "probe left behind"
        );
        let file = tmp.path().join("f");
        std::fs::write(&file, b"x").unwrap();
        assert!(writable_folder(&file)
            .unwrap_err()
            .to_string()
            .contains("is a file"));
        assert!(writable_file(&nested)
            .unwrap_err()
            .to_string()
            .contains("is a folder"));
        writable_file(&tmp.path().join("c/db.safetensors")).unwrap();
    }

    #[test]
    fn a_particle_count_beyond_memory_is_refused() {
        particles_fit(30_000).unwrap();
        if available_memory().is_some() {
            let e = particles_fit(10_000_000_000).unwrap_err().to_string();
            assert!(e.contains("GB"), "{e}");
        }
    }
}
