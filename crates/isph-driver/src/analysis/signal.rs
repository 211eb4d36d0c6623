//! Signal tools shared by the analyses: least-squares fits, the dominant
//! frequency of an unevenly sampled signal (FFT), harmonic amplitudes, the
//! noise scale of a spectral peak, and the two halves of a window.

use std::f64::consts::PI;

/// Least-squares slope of `ln y` against `t` over the samples with `y > 0`
/// (`None` with fewer than two).
pub(super) fn log_slope(samples: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|(_, y)| *y > 0.0)
        .map(|(t, y)| (*t, y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (st, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mt, my) = (st / n, sy / n);
    let num: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
    (den > 0.0).then(|| num / den)
}

/// Standard deviation `σ √(2/N)` of each coefficient of a least-squares
/// sinusoid fitted to `n` samples of white noise of rms `sigma`: the scale
/// of the amplitude such a fit finds in noise alone (Rayleigh-distributed).
pub fn noise_amplitude_scale(sigma: f64, n: usize) -> f64 {
    sigma * (2.0 / n.max(1) as f64).sqrt()
}

/// Signal-to-noise ratio (amplitude over [`noise_amplitude_scale`]) above
/// which a spectral peak of `n` samples is taken as a real oscillation: the
/// largest of ~n/2 independent Rayleigh amplitudes exceeds `k` with
/// probability ≈ (n/2)·exp(−k²/2), set here to 10⁻³, so k = √(2 ln(500 n)).
pub fn shedding_threshold(n: usize) -> f64 {
    (2.0 * (500.0 * n.max(1) as f64).ln()).sqrt()
}

/// Frequency of the largest spectral peak of an unevenly sampled signal
/// `(t, y)`: linear resampling onto 2^k ≥ the sample count points, mean
/// removed, Hann window, zero padding ×4, radix-2 FFT, and a parabola
/// through the log magnitudes of the peak bin and its neighbours. None when
/// the signal is flat or too short.
pub fn dominant_frequency(series: &[(f64, f64)]) -> Option<f64> {
    let n_in = series.len();
    if n_in < 8 {
        return None;
    }
    let (t0, t1) = (series[0].0, series[n_in - 1].0);
    if t1 <= t0 {
        return None;
    }
    let n = n_in.next_power_of_two().min(1 << 16);
    let dt = (t1 - t0) / (n - 1) as f64;
    let mut y = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let t = t0 + i as f64 * dt;
        while j + 2 < n_in && series[j + 1].0 < t {
            j += 1;
        }
        let (a, b) = (series[j], series[j + 1]);
        let s = if b.0 > a.0 {
            ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        y.push(a.1 + s * (b.1 - a.1));
    }
    let mean = y.iter().sum::<f64>() / n as f64;
    let m = 4 * n;
    let mut re = vec![0.0; m];
    let mut im = vec![0.0; m];
    for (i, v) in y.iter().enumerate() {
        let hann = 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos();
        re[i] = (v - mean) * hann;
    }
    fft_in_place(&mut re, &mut im);
    let mag: Vec<f64> = (0..m / 2)
        .map(|k| (re[k] * re[k] + im[k] * im[k]).sqrt())
        .collect();
    let (kmax, &peak) = mag
        .iter()
        .enumerate()
        .skip(1)
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if peak <= 0.0 || kmax + 1 >= mag.len() {
        return None;
    }
    let (l, c, r) = (
        mag[kmax - 1].max(1e-300).ln(),
        peak.ln(),
        mag[kmax + 1].max(1e-300).ln(),
    );
    let den = l - 2.0 * c + r;
    let shift = if den < 0.0 { 0.5 * (l - r) / den } else { 0.0 };
    Some((kmax as f64 + shift) / (m as f64 * dt))
}

/// The two halves in time of a signal `(t, y)`, split at the middle of its
/// time span. A statistic over each half (its [`sample_mean`], its
/// [`dominant_frequency`]) measures how well a window of this length pins
/// it down: two runs whose St or mean C_D differ by less than their halves
/// do cannot be told apart by that window. None when a half holds fewer
/// than 8 samples.
pub fn window_halves(series: &[(f64, f64)]) -> Option<[&[(f64, f64)]; 2]> {
    let n = series.len();
    if n < 16 {
        return None;
    }
    let mid = 0.5 * (series[0].0 + series[n - 1].0);
    let split = series.partition_point(|s| s.0 < mid);
    let (a, b) = series.split_at(split);
    if a.len() < 8 || b.len() < 8 {
        return None;
    }
    Some([a, b])
}

/// Mean of the values `y` of samples `(t, y)` (unweighted, as `cd_mean`).
pub fn sample_mean(series: &[(f64, f64)]) -> f64 {
    series.iter().map(|s| s.1).sum::<f64>() / series.len().max(1) as f64
}

/// Amplitude of the harmonic of frequency `freq` in an unevenly sampled
/// signal `(t, y)`: the weighted least-squares fit of
/// `a + b cos ωt + c sin ωt` (ω = 2π·freq, trapezoidal weights, so that the
/// fit is that of the piecewise-linear signal), amplitude `√(b² + c²)`.
/// Uncorrelated per-step noise averages out of it, unlike the rms or the
/// peak-to-peak of the raw signal. None when the 3×3 normal equations are
/// singular (fewer than three distinct samples, or ω·span ≈ 0).
pub fn harmonic_amplitude(series: &[(f64, f64)], freq: f64) -> Option<f64> {
    let n = series.len();
    if n < 3 || freq.is_nan() || freq <= 0.0 {
        return None;
    }
    let w = 2.0 * PI * freq;
    let t0 = series[0].0;
    let (mut ata, mut aty) = (glam::DMat3::ZERO, glam::DVec3::ZERO);
    for k in 0..n {
        let lo = series[k.saturating_sub(1)].0;
        let hi = series[(k + 1).min(n - 1)].0;
        let wt = 0.5 * (hi - lo);
        let (t, y) = series[k];
        let phase = w * (t - t0);
        let f = glam::DVec3::new(1.0, phase.cos(), phase.sin());
        aty += wt * y * f;
        // f fᵀ, column by column (symmetric)
        ata += glam::DMat3::from_cols(f.x * f, f.y * f, f.z * f) * wt;
    }
    // singular when a sample set cannot tell the three functions apart
    let scale = ata.x_axis.x.abs().max(f64::MIN_POSITIVE);
    if ata.determinant().abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let c = ata.inverse() * aty;
    Some(c.y.hypot(c.z))
}

/// Iterative radix-2 Cooley–Tukey FFT (length a power of two).
fn fft_in_place(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (wr, wi) = ((ang * k as f64).cos(), (ang * k as f64).sin());
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
            }
        }
        len <<= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_slope_recovers_an_exponential_rate() {
        let s: Vec<(f64, f64)> = (0..50)
            .map(|k| (0.02 * k as f64, 3.0 * (-0.79 * 0.02 * k as f64).exp()))
            .collect();
        let b = log_slope(&s).unwrap();
        // exact for an exponential up to rounding of ln
        assert!((b + 0.79).abs() < 1e-12, "b = {b}");
        assert!(log_slope(&s[..1]).is_none());
    }

    #[test]
    fn dominant_frequency_recovers_a_noisy_sine_on_uneven_samples() {
        // 12.3 cycles of f = 0.1413 with a drift, a harmonic and uneven Δt
        let f0 = 0.1413;
        let mut t = 0.0;
        let mut s = vec![];
        let mut k = 0u64;
        while t < 87.0 {
            let y = 0.4 * (2.0 * PI * f0 * t).sin() + 0.05 * (4.0 * PI * f0 * t).cos() + 0.002 * t;
            s.push((t, y));
            k += 1;
            t += 0.02 + 0.01 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let f = dominant_frequency(&s).unwrap();
        // Hann + ×4 padding + parabolic refinement: well below the bin width 1/87 (8 %)
        assert!((f - f0).abs() / f0 < 5e-3, "f = {f}");
        assert!(dominant_frequency(&s[..4]).is_none());
    }

    #[test]
    fn shedding_is_detected_in_a_noisy_sine_and_not_in_noise_alone() {
        // the per-step noise of a coarse body's lift (rms 0.7) with and
        // without a 0.3 sinusoid at f = 0.13, 2000 samples over 80 time units
        let (n, f0) = (2000usize, 0.13);
        let noise = |k: u64| {
            // splitmix64 of k: independent uniform samples (an affine map of
            // k alone would be a Weyl sequence, i.e. a spectral line)
            let mut z = k.wrapping_mul(0x9e3779b97f4a7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
            z ^= z >> 31;
            let r = (z >> 11) as f64 / (1u64 << 53) as f64;
            // uniform on [−1.21, 1.21): rms 0.7
            (2.0 * r - 1.0) * 0.7 * 3f64.sqrt()
        };
        let snr_of = |amp: f64| {
            let s: Vec<(f64, f64)> = (0..n)
                .map(|k| {
                    let t = 0.04 * k as f64;
                    (t, amp * (2.0 * PI * f0 * t).sin() + noise(k as u64 + 1))
                })
                .collect();
            let rms = (s.iter().map(|p| p.1 * p.1).sum::<f64>() / n as f64).sqrt();
            let f = dominant_frequency(&s).unwrap();
            harmonic_amplitude(&s, f).unwrap() / noise_amplitude_scale(rms, n)
        };
        let k = shedding_threshold(n);
        // k = √(2 ln 10⁶) = 5.26 at n = 2000
        assert!((k - 5.26).abs() < 0.01, "k = {k}");
        let (with, without) = (snr_of(0.3), snr_of(0.0));
        // 0.3 / (0.76 √(2/2000)) ≈ 12.5: well above; noise alone below
        assert!(with > k, "signal snr {with}");
        assert!(without < k, "noise snr {without}");
    }

    #[test]
    fn window_halves_see_a_drift_and_a_chirp() {
        // uneven samples of y = c(t) + sin(2π φ(t)) over t = 0–200: a mean
        // drifting linearly from 1.0 to 1.2 and a frequency rising linearly
        // from 0.125 to 0.135 (a chirp, f = dφ/dt)
        let (f0, f1, tend) = (0.125, 0.135, 200.0);
        let (mut t, mut k, mut s) = (0.0, 0u64, vec![]);
        while t <= tend {
            let phase = f0 * t + 0.5 * (f1 - f0) / tend * t * t;
            s.push((t, 1.0 + 0.2 * t / tend + (2.0 * PI * phase).sin()));
            k += 1;
            t += 0.01 + 0.004 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let [a, b] = window_halves(&s).unwrap();
        let (ma, mb) = (sample_mean(a), sample_mean(b));
        let (fa, fb) = (
            dominant_frequency(a).unwrap(),
            dominant_frequency(b).unwrap(),
        );
        // the halves' means are 1.05 and 1.15 plus the sine's unfinished
        // cycle, which biases a mean over T by ≤ 1/(π f T) ≈ 0.025 (13 cycles)
        assert!(
            (ma - 1.05).abs() < 0.025 && (mb - 1.15).abs() < 0.025,
            "{ma} {mb}"
        );
        // mean frequencies 0.1275 and 0.1325; 1e-3 (0.8 %): the chirp
        // broadens each half's peak by its own 0.005, whose centre the
        // parabolic fit finds to a fraction of the 0.0025 zero-padded bin
        assert!(
            (fa - 0.1275).abs() < 1e-3 && (fb - 0.1325).abs() < 1e-3,
            "{fa} {fb}"
        );
        // a stationary sine: both halves agree to the peak fit's bias
        let st: Vec<(f64, f64)> = s
            .iter()
            .map(|&(t, _)| (t, (2.0 * PI * 0.13 * t).sin()))
            .collect();
        let [a, b] = window_halves(&st).unwrap();
        let (ga, gb) = (dominant_frequency(a), dominant_frequency(b));
        // 2e-4 (0.15 %): the parabola through log magnitudes of a Hann peak
        // has a bias ≪ the 0.0025 bin
        assert!((ga.unwrap() - gb.unwrap()).abs() < 2e-4, "{ga:?} {gb:?}");
        assert!(window_halves(&s[..15]).is_none());
    }

    #[test]
    fn harmonic_amplitude_ignores_per_step_noise() {
        // a 0.6 sine at f0 with a mean, a second harmonic, a drift and
        // spiky noise of rms ≈ 0.9 (the shape of a coarse body's C_L),
        // unevenly sampled over 10.4 cycles
        let f0 = 0.13;
        let (mut t, mut s, mut k) = (0.0, vec![], 0u64);
        while t < 80.0 {
            k += 1;
            // deterministic pseudo-random noise in [−1, 1), spikes ×3 every 7th sample
            let r = ((k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407)
                >> 11) as f64
                / (1u64 << 53) as f64)
                * 2.0
                - 1.0;
            let noise = if k % 7 == 0 { 3.0 * r } else { 0.6 * r };
            let y = 0.1
                + 0.6 * (2.0 * PI * f0 * t + 0.4).sin()
                + 0.08 * (4.0 * PI * f0 * t).cos()
                + 0.001 * t
                + noise;
            s.push((t, y));
            t += 0.012 + 0.004 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let a = harmonic_amplitude(&s, f0).unwrap();
        // ≈ 6000 samples of noise rms ≈ 0.9: the fit's standard error is
        // ≈ 0.9·√(2/6000) ≈ 0.016, so 5 % (0.03) is two standard errors
        assert!((a - 0.6).abs() < 0.03, "a = {a}");
        // the clean sine alone is fitted to rounding
        let clean: Vec<(f64, f64)> = s
            .iter()
            .map(|&(t, _)| (t, 0.6 * (2.0 * PI * f0 * t + 0.4).sin()))
            .collect();
        // 1e-3: the fit of a sampled sine over a non-integer number of
        // cycles is exact for the continuous piecewise-linear signal, not
        // the sine (linear interpolation error ~ (ωΔt)²/8 ≈ 5e-6)
        let ac = harmonic_amplitude(&clean, f0).unwrap();
        assert!((ac - 0.6).abs() < 1e-3, "clean a = {ac}");
        assert!(harmonic_amplitude(&s[..2], f0).is_none());
    }
}
