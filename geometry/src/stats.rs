//! Robust statistics: medians, quantiles and the median absolute deviation, for data with
//! outliers (depth that bleeds at silhouettes, a slow call among timings).

/// The MAD of a normal distribution times this is its standard deviation.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// The median of `values` (reordered in place); the mean of the two middle values for an
/// even count. `None` for no values. NaNs sort last and so only matter if they are the
/// majority; callers pass finite data.
pub fn median(values: &mut [f64]) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let (_, &mut upper, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return Some(upper);
    }
    // After the selection, the lower middle is the largest of the lower half.
    let lower = values[..n / 2]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    Some(0.5 * (lower + upper))
}

/// The `q`-quantile (`q` in 0..=1, nearest rank) of `values`, reordered in place; `None` for
/// no values.
pub fn quantile(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let rank = (q.clamp(0.0, 1.0) * (values.len() - 1) as f64).round() as usize;
    let (_, &mut value, _) = values.select_nth_unstable_by(rank, f64::total_cmp);
    Some(value)
}

/// The `q`- and `(1 − q)`-quantiles of `values` (reordered in place): their extent, a few
/// stray values at either end left out; `None` for no values.
pub fn extent(values: &mut [f64], q: f64) -> Option<(f64, f64)> {
    Some((quantile(values, q)?, quantile(values, 1.0 - q)?))
}

/// The median and the median absolute deviation from it; `None` for no values.
pub fn median_and_mad(values: &[f64]) -> Option<(f64, f64)> {
    let mut scratch = values.to_vec();
    let med = median(&mut scratch)?;
    for (s, v) in scratch.iter_mut().zip(values) {
        *s = (v - med).abs();
    }
    let mad = median(&mut scratch)?;
    Some((med, mad))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_and_quantiles() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(quantile(&mut [], 0.5), None);
        assert_eq!(quantile(&mut [5.0, 1.0, 4.0, 2.0, 3.0], 1.0), Some(5.0));
        assert_eq!(quantile(&mut [5.0, 1.0, 4.0, 2.0, 3.0], 0.0), Some(1.0));
        assert_eq!(
            extent(&mut [5.0, 1.0, 4.0, 2.0, 3.0], 0.25),
            Some((2.0, 4.0))
        );
        assert_eq!(extent(&mut [], 0.02), None);
        assert_eq!(quantile(&mut [5.0, 1.0, 4.0, 2.0, 3.0], 0.5), Some(3.0));
        assert_eq!(
            median_and_mad(&[1.0, 2.0, 3.0, 4.0, 100.0]),
            Some((3.0, 1.0))
        );
        assert_eq!(median_and_mad(&[]), None);
    }
}
