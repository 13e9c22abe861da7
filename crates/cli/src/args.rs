//! Value parsers for numeric flags: a value that cannot mean anything
//! (NaN, a negative noise, a field of view no pinhole camera has) is refused
//! by clap with the valid range, before any work starts.

fn number(s: &str) -> Result<f64, String> {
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

/// Any finite number (an angle, an offset).
pub fn finite(s: &str) -> Result<f64, String> {
    number(s)
}

/// A finite number ≥ 0 (a noise level: 0 is noiseless).
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is negative; it must be ≥ 0"))
    }
}

/// A finite number > 0 (a spread, a distance).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be > 0"))
    }
}

/// A pinhole camera's horizontal field of view, degrees: 1 ≤ FOV < 180.
pub fn fov_deg(s: &str) -> Result<f64, String> {
    let v = number(s)?;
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
}
