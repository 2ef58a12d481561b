//! Chi-square innovation gate.
//!
//! A gate of `k` sigma rejects an update whose NIS exceeds the chi-square quantile that
//! leaves the same two-sided tail probability as `±k σ` of a normal variable:
//! `P(χ²_m > c) = erfc(k / √2)`. For `m = 1` this is `c = k²`; for `m = 2`,
//! `c = -2 ln(erfc(k/√2))` (5 σ, m = 2: c ≈ 28.74).

/// The NIS threshold for a `gate_sigma`-sigma gate in dimension `m`; `None` when the gate is
/// off (`gate_sigma <= 0`).
pub fn nis_threshold(gate_sigma: f64, m: usize) -> Option<f64> {
    if gate_sigma.is_nan() || gate_sigma <= 0.0 || m == 0 {
        return None;
    }
    if gate_sigma.is_infinite() {
        return Some(f64::INFINITY);
    }
    let tail = erfc(gate_sigma / std::f64::consts::SQRT_2);
    if tail <= 0.0 {
        return Some(f64::INFINITY);
    }
    let a = m as f64 / 2.0;
    // Q(a, x/2) decreases in x: bisect in log space.
    let (mut lo, mut hi) = (1e-12f64, 1e6f64);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if gamma_q(a, mid / 2.0) > tail {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo - 1.0 < 1e-13 {
            break;
        }
    }
    Some((lo * hi).sqrt())
}

/// Complementary error function (Numerical Recipes `erfcc`, fractional error < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

fn ln_gamma(x: f64) -> f64 {
    // Lanczos (g = 7, n = 9).
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = x - 1.0;
    let mut s = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        s += c / (x + i as f64);
    }
    let t = x + 7.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// Upper regularised incomplete gamma `Q(a, x)`.
fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_pre = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        // Series for P(a, x).
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        1.0 - sum * ln_pre.exp()
    } else {
        // Continued fraction for Q(a, x) (modified Lentz).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        ln_pre.exp() * h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dimension_is_k_squared() {
        for k in [1.0, 3.0, 5.0] {
            let c = nis_threshold(k, 1).unwrap();
            assert!((c / (k * k) - 1.0).abs() < 1e-5, "{k}: {c}");
        }
    }

    #[test]
    fn two_dimensions_closed_form() {
        for k in [2.0, 5.0] {
            let c = nis_threshold(k, 2).unwrap();
            let exact = -2.0 * erfc(k / std::f64::consts::SQRT_2).ln();
            assert!((c / exact - 1.0).abs() < 1e-9);
        }
        assert!((nis_threshold(5.0, 2).unwrap() - 28.74).abs() < 0.01);
    }

    #[test]
    fn grows_with_dimension_and_off_when_zero() {
        assert!(nis_threshold(0.0, 2).is_none());
        let c2 = nis_threshold(3.0, 2).unwrap();
        let c3 = nis_threshold(3.0, 3).unwrap();
        assert!(c3 > c2);
        // Known value: chi2 quantile for p = 0.9973 (3 sigma), 3 dof ≈ 14.16.
        assert!((c3 - 14.16).abs() < 0.02, "{c3}");
    }
}
