//! Zero-lag Butterworth low-passes (kinematics behind the heel-strike speeds, simulated GRF) and the cubic spline behind the spline heel-strike speeds.

use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, SQRT_2};

/// Cutoff periods of reflected signal added before and after a series, so that the
/// filter's start-up transient has died away where the data begin.
pub const PAD_PERIODS: f64 = 3.0;

/// The usual range, for messages.
const USUAL: &str = "6-15 Hz is usual for running and cutting";

/// Winter's (2009, *Biomechanics and Motor Control of Human Movement*, sec. 3.4.4)
/// correction of the cutoff of a 2nd-order Butterworth low-pass applied `passes` times:
/// C = (2^(1/passes) - 1)^(1/4), 0.802 for the forward and backward pass. Each pass is
/// designed for the warped cutoff divided by C, so that the whole filter, not each pass,
/// is -3 dB at the requested cutoff.
pub fn cutoff_correction(passes: u32) -> f64 {
    (2f64.powf(1.0 / f64::from(passes)) - 1.0).powf(0.25)
}

/// A 2nd-order low-pass y[n] = a0 (x[n] + 2 x[n-1] + x[n-2]) + b1 y[n-1] + b2 y[n-2].
#[derive(Debug, Clone, Copy)]
struct Biquad {
    a0: f64,
    b1: f64,
    b2: f64,
}

impl Biquad {
    /// One pass of the double-pass Butterworth of `cutoff_hz` (bilinear transform with a
    /// prewarped cutoff, corrected by [`cutoff_correction`] for 2 passes).
    fn double_pass_butterworth(cutoff_hz: f64, sample_hz: f64) -> Biquad {
        let w = (PI * cutoff_hz / sample_hz).tan() / cutoff_correction(2);
        Biquad::low_pass(w, SQRT_2)
    }

    /// The bilinear transform of w^2 / (s^2 + k w s + w^2), `w` the prewarped cutoff
    /// (tan of pi f / f_s) and `k` = 1/Q (sqrt 2 for a 2nd-order Butterworth).
    fn low_pass(w: f64, k: f64) -> Biquad {
        let d = 1.0 + k * w + w * w;
        Biquad {
            a0: w * w / d,
            b1: 2.0 * (1.0 - w * w) / d,
            b2: -(1.0 - k * w + w * w) / d,
        }
    }

    /// Delay at zero frequency, samples: a ramp comes out this much late.
    fn delay(&self) -> f64 {
        (4.0 * self.a0 + self.b1 + 2.0 * self.b2) / (4.0 * self.a0)
    }

    /// One causal pass over `x` (at least 2 samples), started in the steady state of the
    /// line through its first two samples, so that a constant or a ramp has no transient.
    fn pass(&self, x: &[f64]) -> Vec<f64> {
        let slope = x[1] - x[0];
        let lag = slope * self.delay();
        let (mut x1, mut x2) = (x[0] - slope, x[0] - 2.0 * slope);
        let (mut y1, mut y2) = (x1 - lag, x2 - lag);
        x.iter()
            .map(|&v| {
                let y = self.a0 * (v + 2.0 * x1 + x2) + self.b1 * y1 + self.b2 * y2;
                (x2, x1, y2, y1) = (x1, v, y1, y);
                y
            })
            .collect()
    }
}

/// `x` (at least 2 samples) with `pad` samples put before it by odd reflection about its
/// first sample (2 x[0] - x[k]), repeated when `x` is shorter than `pad`; a line
/// continues unchanged.
fn reflect_start(x: Vec<f64>, pad: usize) -> Vec<f64> {
    let mut v = x;
    let mut added = 0;
    while added < pad {
        let k = (pad - added).min(v.len() - 1);
        let head: Vec<f64> = (1..=k).rev().map(|i| 2.0 * v[0] - v[i]).collect();
        v = head.into_iter().chain(v).collect();
        added += k;
    }
    v
}

/// `x` with `pad` reflected samples at each end (see [`reflect_start`]).
fn reflect_ends(x: &[f64], pad: usize) -> Vec<f64> {
    let mut v = x.to_vec();
    for _ in 0..2 {
        v.reverse();
        v = reflect_start(v, pad);
    }
    v
}

/// `x`, sampled at `sample_hz`, low-passed by a 2nd-order Butterworth forward and then
/// backward (4th order, zero phase, the biomechanics convention), -3 dB at `cutoff_hz`
/// thanks to Winter's correction ([`cutoff_correction`]). The ends are padded by
/// [`PAD_PERIODS`] cutoff periods of odd reflection, so that a ramp passes unchanged.
/// Needs 0 < `cutoff_hz` < `sample_hz` / 2 (see [`SpeedFilter`]).
pub fn filtfilt(x: &[f64], cutoff_hz: f64, sample_hz: f64) -> Vec<f64> {
    if x.len() < 2 {
        return x.to_vec();
    }
    let f = Biquad::double_pass_butterworth(cutoff_hz, sample_hz);
    let pad = (PAD_PERIODS * sample_hz / cutoff_hz).ceil() as usize;
    let mut y = f.pass(&reflect_ends(x, pad));
    y.reverse();
    let mut y = f.pass(&y);
    y.reverse();
    y[pad..pad + x.len()].to_vec()
}

/// A low-pass cutoff for the kinematics the initial speeds are differenced from, with
/// where it was given.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedFilter {
    pub cutoff_hz: f64,
    /// How messages name the value: `FILE: speed_filter_hz` or `--speed-filter-hz`.
    pub source: String,
}

/// Shortest text of a frequency to 3 decimals ("100", "33.333").
fn hz(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

impl SpeedFilter {
    /// Checks that the cutoff is a finite number of Hz above 0.
    pub fn new(cutoff_hz: f64, source: impl Into<String>) -> Result<SpeedFilter, String> {
        let source = source.into();
        let fix = format!("give a cutoff in Hz below the Nyquist frequency of the kinematics ({USUAL}), or leave it out for no filtering");
        if !cutoff_hz.is_finite() {
            return Err(format!(
                "{source} {cutoff_hz} is not a finite number; {fix}"
            ));
        }
        if cutoff_hz <= 0.0 {
            return Err(format!("{source} {cutoff_hz} must be above 0 Hz; {fix}"));
        }
        Ok(SpeedFilter { cutoff_hz, source })
    }

    /// Column `x` of kinematics file `file`, sampled at `sample_hz`, filtered; an error
    /// when the cutoff is at or above the file's Nyquist frequency.
    pub fn apply(&self, x: &[f64], sample_hz: f64, file: &str) -> Result<Vec<f64>, String> {
        self.check(sample_hz, file)?;
        Ok(filtfilt(x, self.cutoff_hz, sample_hz))
    }

    /// An error when the cutoff is at or above the Nyquist frequency of `file`.
    pub fn check(&self, sample_hz: f64, file: &str) -> Result<(), String> {
        let nyquist = 0.5 * sample_hz;
        if self.cutoff_hz >= nyquist {
            return Err(format!(
                "{} {} is at or above the Nyquist frequency {} Hz of {file} ({} Hz); choose a cutoff below it ({USUAL})",
                self.source,
                self.cutoff_hz,
                hz(nyquist),
                hz(sample_hz)
            ));
        }
        Ok(())
    }
}

/// The `--speed-filter-hz` flag of fit, validate and montecarlo, checked.
pub fn speed_filter_flag(hz: Option<f64>) -> Result<Option<SpeedFilter>, String> {
    hz.map(|hz| SpeedFilter::new(hz, "--speed-filter-hz"))
        .transpose()
}

/// How a report names the initial speeds' filter ("none" when unfiltered).
pub fn speed_filter_text(hz: Option<f64>) -> String {
    hz.map_or("none".into(), |hz| format!("{hz} Hz"))
}

/// A 1st-order low-pass y[n] = a0 (x[n] + x[n-1]) + b1 y[n-1]: the bilinear transform of
/// w / (s + w), `w` the prewarped cutoff.
#[derive(Debug, Clone, Copy)]
struct FirstOrder {
    a0: f64,
    b1: f64,
}

impl FirstOrder {
    fn low_pass(w: f64) -> FirstOrder {
        FirstOrder {
            a0: w / (1.0 + w),
            b1: (1.0 - w) / (1.0 + w),
        }
    }

    /// One causal pass, started in the steady state of the line through the first two
    /// samples (delay at zero frequency (a0 + b1) / (2 a0) samples), as [`Biquad::pass`].
    fn pass(&self, x: &[f64]) -> Vec<f64> {
        let slope = x[1] - x[0];
        let lag = slope * (self.a0 + self.b1) / (2.0 * self.a0);
        let mut x1 = x[0] - slope;
        let mut y1 = x1 - lag;
        x.iter()
            .map(|&v| {
                let y = self.a0 * (v + x1) + self.b1 * y1;
                (x1, y1) = (v, y);
                y
            })
            .collect()
    }
}

/// One section of a Butterworth cascade.
#[derive(Debug, Clone, Copy)]
enum Section {
    First(FirstOrder),
    Second(Biquad),
}

impl Section {
    fn pass(&self, x: &[f64]) -> Vec<f64> {
        match self {
            Section::First(f) => f.pass(x),
            Section::Second(b) => b.pass(x),
        }
    }
}

/// Orders that [`GrfFilter`] supports: the order of the whole forward-backward filter's
/// magnitude response, twice the order of the Butterworth run in each direction.
pub const GRF_FILTER_ORDERS: [u32; 3] = [2, 4, 8];

/// What comes before the first sample of a series that [`GrfFilter::apply`] filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Before {
    /// Zeros: the series starts at rest (a simulated ground reaction force starts at heel
    /// strike, and the foot was in the air before it).
    Rest,
    /// Odd reflection about the first sample, as [`filtfilt`] pads (a line continues).
    Reflection,
}

/// A data set's `grf_filter: {order, cutoff_hz}`: the zero-lag Butterworth low-pass that
/// the measured ground reaction force went through, applied to the simulated force before
/// it is compared with the data (fit cost, validation), so that both are smoothed alike.
///
/// `order` is the order of the whole forward-backward filter's magnitude response, as
/// Winter (2009) and most laboratories state it: 4 is one 2nd-order Butterworth pass
/// forward and one backward (the biquad of [`filtfilt`]); 2 is a 1st-order pass each way;
/// 8 a 4th-order pass each way (two biquads), which is what scipy's
/// `filtfilt(*butter(4, ...))` is, and so what `analysis/REPORT.md` section 1 calls
/// "BW4". `cutoff_hz` is where the whole filter is -3 dB (amplitude 1/sqrt 2): each pass
/// is designed for the cutoff divided by [`butterworth_correction`] (Winter's correction,
/// 0.802 for order 4). REPORT.md's cutoffs are scipy's, -6 dB for the forward-backward
/// filter: scipy's fc is this cutoff / (sqrt 2 - 1)^(1/order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrfFilter {
    pub order: u32,
    pub cutoff_hz: f64,
}

/// The cutoff correction of a Butterworth of order `pass_order` run `passes` times:
/// (2^(1/passes) - 1)^(1 / (2 pass_order)); [`cutoff_correction`] is the 2nd-order case.
/// With it, the whole filter's amplitude at the cutoff is exactly 1/sqrt 2 (the bilinear
/// transform keeps the Butterworth shape in prewarped frequency).
pub fn butterworth_correction(pass_order: u32, passes: u32) -> f64 {
    (2f64.powf(1.0 / f64::from(passes)) - 1.0).powf(1.0 / f64::from(2 * pass_order))
}

impl GrfFilter {
    /// Checks the order and that the cutoff is a finite number of Hz between 0 and the
    /// Nyquist frequency of `sample_hz`; `source` names the key (`FILE: grf_filter`).
    pub fn check(&self, source: &str, sample_hz: f64) -> Result<(), String> {
        if !GRF_FILTER_ORDERS.contains(&self.order) {
            return Err(format!(
                "{source}: order {} is not supported; give 2, 4 or 8, the order of the whole forward-backward filter (4: a 2nd-order Butterworth forward and backward)",
                self.order
            ));
        }
        let nyquist = 0.5 * sample_hz;
        let c = self.cutoff_hz;
        if !(c.is_finite() && c > 0.0 && c < nyquist) {
            return Err(format!(
                "{source}: cutoff_hz {c} must be a number of Hz above 0 and below {} Hz, the Nyquist frequency of the simulated force's {} Hz samples (the Hamner GRF fits 26-38 Hz, analysis/REPORT.md section 1)",
                hz(nyquist),
                hz(sample_hz)
            ));
        }
        Ok(())
    }

    /// The Butterworth sections of one pass at `sample_hz`.
    fn sections(&self, sample_hz: f64) -> Vec<Section> {
        let n = self.order / 2;
        let w = (PI * self.cutoff_hz / sample_hz).tan() / butterworth_correction(n, 2);
        if n == 1 {
            return vec![Section::First(FirstOrder::low_pass(w))];
        }
        // The pole pairs of an even-order Butterworth: s^2 + 2 cos(theta) s + 1.
        (0..n / 2)
            .map(|i| {
                let theta = f64::from(2 * i + 1) * PI / f64::from(2 * n);
                Section::Second(Biquad::low_pass(w, 2.0 * theta.cos()))
            })
            .collect()
    }

    /// The whole filter's amplitude at `f_hz` (closed form): 1 / (1 + (tan(pi f / f_s) /
    /// w)^order), `w` the prewarped, corrected cutoff of one pass.
    pub fn amplitude(&self, f_hz: f64, sample_hz: f64) -> f64 {
        let n = self.order / 2;
        let w = (PI * self.cutoff_hz / sample_hz).tan() / butterworth_correction(n, 2);
        let r = (PI * f_hz / sample_hz).tan() / w;
        1.0 / (1.0 + r.powi(self.order as i32))
    }

    /// `x`, sampled at `sample_hz`, low-passed forward and backward (zero phase). Before the
    /// first sample come [`PAD_PERIODS`] cutoff periods of `before`; after the last, as many
    /// of odd reflection about it (a series cut while it still changes, as a simulation
    /// 200 ms into stance is). Needs a checked filter ([`GrfFilter::check`]).
    pub fn apply(&self, x: &[f64], sample_hz: f64, before: Before) -> Vec<f64> {
        if x.len() < 2 {
            return x.to_vec();
        }
        let pad = (PAD_PERIODS * sample_hz / self.cutoff_hz).ceil() as usize;
        let mut v = reflect_start(x.iter().rev().copied().collect(), pad);
        v.reverse();
        let v = match before {
            Before::Rest => [vec![0.0; pad], v].concat(),
            Before::Reflection => reflect_start(v, pad),
        };
        let sections = self.sections(sample_hz);
        let mut y = v;
        for s in &sections {
            y = s.pass(&y);
        }
        y.reverse();
        for s in &sections {
            y = s.pass(&y);
        }
        y.reverse();
        y[pad..pad + x.len()].to_vec()
    }

    /// How reports name it.
    pub fn text(&self) -> String {
        format!(
            "zero-lag Butterworth of order {} ({} order forward and backward), -3 dB at {} Hz",
            self.order,
            match self.order {
                2 => "1st",
                4 => "2nd",
                _ => "4th",
            },
            hz(self.cutoff_hz)
        )
    }
}

/// How a report names a data set's GRF filter ("none" when there is none).
pub fn grf_filter_text(f: Option<&GrfFilter>) -> String {
    f.map_or("none".into(), GrfFilter::text)
}

/// A not-a-knot cubic spline through samples (t_i, y_i), for derivatives between them.
///
/// Not-a-knot (the third derivative is continuous at the second and the last but one
/// sample), not natural: a natural spline forces y'' = 0 at the ends, which a joint angle
/// in mid-swing or stance does not have, so its derivative errs by O(h) within a few
/// samples of them; not-a-knot reproduces any cubic exactly and its derivative errs by
/// O(h^3) everywhere (scipy's `CubicSpline` default, which `analysis/REPORT.md` section
/// 4 used).
#[derive(Debug, Clone)]
pub struct CubicSpline {
    t: Vec<f64>,
    y: Vec<f64>,
    /// dy/dt at each sample.
    slope: Vec<f64>,
}

impl CubicSpline {
    /// The spline through `y` at strictly increasing times `t` (at least 2 samples; with
    /// 2 it is the line, with 3 the parabola through them).
    pub fn new(t: &[f64], y: &[f64]) -> Result<CubicSpline, String> {
        let n = t.len();
        if n != y.len() || n < 2 {
            return Err(format!(
                "a spline needs at least 2 samples and a value per time ({} times, {} values)",
                n,
                y.len()
            ));
        }
        if let Some(w) = t
            .windows(2)
            .find(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        {
            return Err(format!(
                "a spline needs increasing times: {} then {}",
                w[0], w[1]
            ));
        }
        let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let d: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
        let slope = match n {
            2 => vec![d[0]; 2],
            3 => {
                let c = (d[1] - d[0]) / (t[2] - t[0]);
                t.iter()
                    .map(|&x| d[0] + c * (2.0 * x - t[0] - t[1]))
                    .collect()
            }
            _ => not_a_knot_slopes(&h, &d),
        };
        Ok(CubicSpline {
            t: t.to_vec(),
            y: y.to_vec(),
            slope,
        })
    }

    /// dy/dt at `at` (the end pieces extended beyond the samples).
    pub fn derivative(&self, at: f64) -> f64 {
        let n = self.t.len();
        let k = self.t.partition_point(|&x| x <= at).clamp(1, n - 1) - 1;
        let h = self.t[k + 1] - self.t[k];
        let s = (at - self.t[k]) / h;
        // Derivatives of the cubic Hermite basis on [t_k, t_k+1].
        let dy = 6.0 * s * (1.0 - s) / h * (self.y[k + 1] - self.y[k]);
        dy + (1.0 - 4.0 * s + 3.0 * s * s) * self.slope[k] + s * (3.0 * s - 2.0) * self.slope[k + 1]
    }
}

/// The slopes of the not-a-knot spline (4 samples or more) from the steps `h` and the
/// secant slopes `d`: the tridiagonal system of C2 continuity, its first and last rows
/// the not-a-knot conditions (as scipy's `CubicSpline`), solved by elimination (the
/// system is diagonally dominant but for the end rows, whose pivots stay well away from 0
/// for steps of similar size).
fn not_a_knot_slopes(h: &[f64], d: &[f64]) -> Vec<f64> {
    let n = h.len() + 1;
    let (mut sub, mut diag, mut sup, mut rhs) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let first = h[0] + h[1];
    diag[0] = h[1];
    sup[0] = first;
    rhs[0] = ((h[0] + 2.0 * first) * h[1] * d[0] + h[0] * h[0] * d[1]) / first;
    for i in 1..n - 1 {
        sub[i] = h[i];
        diag[i] = 2.0 * (h[i - 1] + h[i]);
        sup[i] = h[i - 1];
        rhs[i] = 3.0 * (h[i] * d[i - 1] + h[i - 1] * d[i]);
    }
    let last = h[n - 3] + h[n - 2];
    sub[n - 1] = last;
    diag[n - 1] = h[n - 3];
    rhs[n - 1] =
        (h[n - 2] * h[n - 2] * d[n - 3] + (2.0 * last + h[n - 2]) * h[n - 3] * d[n - 2]) / last;
    for i in 1..n {
        let f = sub[i] / diag[i - 1];
        diag[i] -= f * sup[i - 1];
        rhs[i] -= f * rhs[i - 1];
    }
    let mut m = vec![0.0; n];
    m[n - 1] = rhs[n - 1] / diag[n - 1];
    for i in (0..n - 1).rev() {
        m[i] = (rhs[i] - sup[i] * m[i + 1]) / diag[i];
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Amplitude and phase (rad, + lead) of `y` at `f_hz`, fitted over whole periods of
    /// the middle half of the series.
    fn amplitude_phase(y: &[f64], f_hz: f64, sample_hz: f64) -> (f64, f64) {
        let per = sample_hz / f_hz;
        let periods = ((y.len() / 2) as f64 / per).floor();
        let (start, n) = (y.len() / 4, (periods * per).round() as usize);
        let (mut s, mut c) = (0.0, 0.0);
        for (i, v) in y.iter().enumerate().skip(start).take(n) {
            let arg = 2.0 * PI * f_hz * i as f64 / sample_hz;
            s += v * arg.sin();
            c += v * arg.cos();
        }
        let (s, c) = (2.0 * s / n as f64, 2.0 * c / n as f64);
        (s.hypot(c), c.atan2(s))
    }

    fn sine(f_hz: f64, sample_hz: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| (2.0 * PI * f_hz * i as f64 / sample_hz).sin())
            .collect()
    }

    #[test]
    fn winter_correction_for_two_passes_is_0_802() {
        assert!((cutoff_correction(2) - 0.802).abs() < 5e-4);
        assert!((cutoff_correction(1) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn constant_and_ramp_pass_unchanged_to_the_ends() {
        for (n, sample_hz, cutoff) in [(500, 100.0, 6.0), (26, 100.0, 12.0), (40, 1000.0, 3.0)] {
            let constant = vec![-2.5; n];
            let ramp: Vec<f64> = (0..n).map(|i| 0.3 + 0.017 * i as f64).collect();
            for x in [constant, ramp] {
                let y = filtfilt(&x, cutoff, sample_hz);
                assert_eq!(y.len(), n);
                let worst = x
                    .iter()
                    .zip(&y)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(worst < 1e-9, "n {n}, {cutoff} Hz: off by {worst:e}");
            }
        }
    }

    #[test]
    fn reflection_continues_a_line_even_past_the_series_length() {
        let x = [1.0, 1.5, 2.0, 2.5];
        let v = reflect_ends(&x, 7);
        assert_eq!(v.len(), 4 + 2 * 7);
        for (i, y) in v.iter().enumerate() {
            assert!((y - (1.0 + 0.5 * (i as f64 - 7.0))).abs() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn slow_curve_is_kept_up_to_the_ends() {
        let (sample_hz, cutoff) = (100.0, 10.0);
        let x: Vec<f64> = (0..300)
            .map(|i| (2.0 * PI * 2.0 * i as f64 / sample_hz + 0.7).sin())
            .collect();
        let y = filtfilt(&x, cutoff, sample_hz);
        let worst = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.008, "off by {worst}");
    }

    #[test]
    fn double_pass_is_minus_3_db_at_the_cutoff_with_zero_phase() {
        let (sample_hz, cutoff) = (1000.0, 10.0);
        let y = filtfilt(&sine(cutoff, sample_hz, 20_000), cutoff, sample_hz);
        let (a, phase) = amplitude_phase(&y, cutoff, sample_hz);
        let rel = a * SQRT_2 - 1.0;
        assert!(
            rel.abs() < 0.02,
            "amplitude {a} at the cutoff, {rel:+.4} off 1/sqrt(2)"
        );
        assert!(phase.abs() < 1e-3, "phase {phase} rad");
    }

    #[test]
    fn pass_band_is_kept_and_stop_band_attenuated() {
        let (sample_hz, cutoff) = (1000.0, 10.0);
        for (f, ok) in [(cutoff / 5.0, 0.99..=1.01), (cutoff * 5.0, 0.0..=0.02)] {
            let y = filtfilt(&sine(f, sample_hz, 20_000), cutoff, sample_hz);
            let (a, _) = amplitude_phase(&y, f, sample_hz);
            assert!(ok.contains(&a), "{f} Hz: amplitude {a}");
        }
    }

    #[test]
    fn bad_cutoffs_are_refused_with_the_source_and_value() {
        for v in [f64::NAN, f64::INFINITY] {
            let e = SpeedFilter::new(v, "x.yaml: speed_filter_hz").unwrap_err();
            assert!(
                e.starts_with(&format!("x.yaml: speed_filter_hz {v} is not a finite")),
                "{e}"
            );
        }
        for v in [0.0, -3.0] {
            let e = SpeedFilter::new(v, "--speed-filter-hz").unwrap_err();
            assert!(
                e.starts_with(&format!("--speed-filter-hz {v} must be above 0 Hz")),
                "{e}"
            );
        }
        let f = SpeedFilter::new(80.0, "d.yaml: speed_filter_hz").unwrap();
        assert_eq!(
            f.check(100.0, "kin.mot").unwrap_err(),
            "d.yaml: speed_filter_hz 80 is at or above the Nyquist frequency 50 Hz of kin.mot (100 Hz); choose a cutoff below it (6-15 Hz is usual for running and cutting)"
        );
        assert!(f.check(200.0, "kin.mot").is_ok());
    }
}
