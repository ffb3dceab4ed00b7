//! Range checks shared by the config sections; each error names the field path.

type Check = std::result::Result<(), String>;

pub(crate) fn positive(path: &str, v: f64) -> Check {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!(
            "{path}: {v} must be a finite number greater than 0"
        ))
    }
}

pub(crate) fn non_negative(path: &str, v: f64) -> Check {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("{path}: {v} must be 0 or more"))
    }
}

pub(crate) fn at_least_one(path: &str, v: usize) -> Check {
    if v >= 1 {
        Ok(())
    } else {
        Err(format!("{path}: must be at least 1"))
    }
}

/// Upper bounds keep a typo (an extra zero or six) from exhausting memory.
pub(crate) fn at_most(path: &str, v: usize, max: usize) -> Check {
    if v <= max {
        Ok(())
    } else {
        Err(format!(
            "{path}: {v} is larger than the supported maximum {max}"
        ))
    }
}
