//! Summary statistics of evaluations and training runs: mean, sample standard deviation and the 95 %
//! confidence interval of the mean from Student's t distribution.

use serde::Serialize;

/// Two-sided 97.5 % quantiles of Student's t distribution for 1 to 30 degrees of freedom
/// (standard tables, e.g. NIST/SEMATECH e-Handbook 1.3.6.7.2).
const T_975: [f64; 30] = [
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281, 2.2010,
    2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860, 2.0796, 2.0739, 2.0687,
    2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
];

/// The 97.5 % quantile of the standard normal distribution.
const Z_975: f64 = 1.959_963_984_540_054;

/// The 97.5 % quantile of Student's t with `df` degrees of freedom (`df >= 1`): the table
/// up to 30, beyond it the Cornish-Fisher expansion around the normal quantile (Abramowitz
/// and Stegun 26.7.5), which agrees with the table to 1e-4 at 30 and improves with `df`.
pub fn t_975(df: usize) -> f64 {
    if df == 0 {
        return f64::INFINITY;
    }
    if let Some(&t) = T_975.get(df - 1) {
        return t;
    }
    let z = Z_975;
    let nu = df as f64;
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * nu)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * nu * nu)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * nu.powi(3))
}

/// Mean, spread and 95 % confidence interval of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (divisor n - 1; 0 for a single value).
    pub sd: f64,
    /// Half-width of the 95 % confidence interval of the mean,
    /// `t(0.975, n - 1) * sd / sqrt(n)`; `None` for fewer than two values.
    pub ci95: Option<f64>,
}

impl Summary {
    /// Summarises `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Self> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n == 1 {
            return Some(Self {
                n,
                mean,
                sd: 0.0,
                ci95: None,
            });
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let sd = var.sqrt();
        Some(Self {
            n,
            mean,
            sd,
            ci95: Some(t_975(n - 1) * sd / (n as f64).sqrt()),
        })
    }
}

/// The plain mean of `values`; `None` when there are none.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// The relative reduction of `best` against `second`: `1 - best / second` (0.1 = 10 % less).
pub fn reduction(best: f64, second: f64) -> Option<f64> {
    (second != 0.0).then(|| 1.0 - best / second)
}

/// For each value, whether it is the smallest present (ties are all marked).
pub fn smallest(values: &[Option<f64>]) -> Vec<bool> {
    let min = values
        .iter()
        .flatten()
        .copied()
        .fold(f64::INFINITY, f64::min);
    values.iter().map(|v| v.is_some_and(|v| v == min)).collect()
}
