//! Mean, sample variance and median: the one place they are written (the callers' sums run in
//! slice order, so each caller's figures keep their bits).

/// Arithmetic mean (NaN for an empty slice).
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Sample variance about `mean`, with n − 1 in the denominator (NaN for fewer than 2 values).
pub fn sample_variance(x: &[f64], mean: f64) -> f64 {
    if x.len() < 2 {
        return f64::NAN;
    }
    x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (x.len() - 1) as f64
}

/// Mean and sample standard deviation (sd NaN for fewer than 2 values).
pub fn mean_sd(x: &[f64]) -> (f64, f64) {
    let m = mean(x);
    (m, sample_variance(x, m).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sd_of_a_known_sample() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, sample variance 32/7.
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let (m, sd) = mean_sd(&x);
        assert_eq!(m, 5.0);
        assert!((sd - (32.0f64 / 7.0).sqrt()).abs() < 1e-15, "{sd}");
        assert!(mean_sd(&[3.0]).1.is_nan());
        assert!(mean(&[]).is_nan());
    }
}
