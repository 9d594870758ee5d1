//! Deterministic test signals: a seeded generator, Gaussian noise and PRBS, and a simulated
//! closed rate loop ([`ClosedLoop`]) with known truth for closed-loop identification tests.
//!
//! Written by hand rather than taken from `rand` on purpose: fixed-seed tests across every
//! plugin crate must produce the same numbers forever, and a `rand` release may change its
//! streams or API. xoshiro256** seeded through SplitMix64 is the published reference algorithm.

/// xoshiro256** (Blackman and Vigna), seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
            spare: None,
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box-Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = loop {
            let u = self.uniform();
            if u > 0.0 {
                break u;
            }
        };
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        self.spare = Some(r * th.sin());
        r * th.cos()
    }

    /// `n` values of white Gaussian noise with standard deviation `std`.
    pub fn white(&mut self, n: usize, std: f64) -> Vec<f64> {
        (0..n).map(|_| std * self.normal()).collect()
    }

    /// A random binary signal of +-`amp`, switching with probability 1/`clock` per sample
    /// (`clock = 1` is white binary noise).
    pub fn prbs(&mut self, n: usize, amp: f64, clock: usize) -> Vec<f64> {
        let clock = clock.max(1);
        let mut v = if self.next_u64() & 1 == 0 { amp } else { -amp };
        (0..n)
            .map(|k| {
                if k % clock == 0 && self.next_u64() & 1 == 0 {
                    v = -v;
                }
                v
            })
            .collect()
    }
}

/// A simulated closed attitude-rate loop with a known plant, for closed-loop identification
/// tests and examples: the plant `p' = -pole p + gain (u(t - delay) + d(t))` (first order with a
/// pure delay, `d` a turbulence torque at the plant input), a discrete PID on the measured rate
/// `y = p + n` (`n` gyro noise), and a reference made of pilot doublets plus a multisine.
///
/// The loop runs at `ts` with the plant discretised exactly (zero-order hold); the delay is
/// rounded to whole periods, so the discrete plant is `y(k) = F y(k-1) + B u(k - 1 - D)` with
/// `F = exp(-pole ts)`, `B = gain (1 - F) / pole`, `D = round(delay / ts)`. Because the
/// controller feeds the noise and the turbulence back into `u`, a fit of `u -> y` alone is
/// biased (towards the inverse of the controller); the reference is independent of both.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    /// Control and logging period (s).
    pub ts: f64,
    /// Samples.
    pub n: usize,
    /// Plant numerator `b` (rad/s^2 per input unit).
    pub gain: f64,
    /// Plant pole `a` (1/s): the plant is `b / (s + a)`.
    pub pole: f64,
    /// Pure delay (s), rounded to whole periods.
    pub delay: f64,
    /// Proportional gain of the rate PID.
    pub kp: f64,
    /// Integral gain.
    pub ki: f64,
    /// Derivative gain (on the measurement, low-passed at `d_cutoff`).
    pub kd: f64,
    /// Cut-off of the derivative's first-order filter (rad/s).
    pub d_cutoff: f64,
    /// Amplitude of the pilot doublets in the reference (rad/s).
    pub doublet: f64,
    /// Amplitude of each sine of the reference's multisine (rad/s).
    pub multisine: f64,
    /// Lowest and highest multisine frequency (rad/s).
    pub band: (f64, f64),
    /// Standard deviation of the turbulence torque at the plant input (input units).
    pub turbulence: f64,
    /// Correlation time of the turbulence (s).
    pub turbulence_time: f64,
    /// Standard deviation of the gyro noise on the measured rate (rad/s).
    pub sensor_noise: f64,
    /// Seed of every random part.
    pub seed: u64,
}

/// One run of a [`ClosedLoop`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// The reference (rate target).
    pub reference: Vec<f64>,
    /// The plant input the controller commanded (what a log records as the actuator command).
    pub input: Vec<f64>,
    /// The measured rate (with gyro noise).
    pub output: Vec<f64>,
    /// The true rate (without gyro noise).
    pub truth: Vec<f64>,
}

impl ClosedLoop {
    /// A roll-rate loop like a small quadrotor's: plant `40 / (s + 4)` with 30 ms delay at
    /// 200 Hz, a PID that gives it a crossover near 15 rad/s, doublets and a 1-20 rad/s
    /// multisine on the reference, turbulence and gyro noise; 60 s.
    pub fn rate_loop(seed: u64) -> Self {
        ClosedLoop {
            ts: 0.005,
            n: 12_000,
            gain: 40.0,
            pole: 4.0,
            delay: 0.03,
            kp: 0.25,
            ki: 0.5,
            kd: 0.004,
            d_cutoff: 60.0,
            doublet: 1.0,
            multisine: 0.15,
            band: (1.0, 20.0),
            turbulence: 0.3,
            turbulence_time: 0.3,
            sensor_noise: 0.05,
            seed,
        }
    }

    /// Delay in whole periods.
    pub fn delay_samples(&self) -> usize {
        (self.delay / self.ts).round().max(0.0) as usize
    }

    /// Runs the loop.
    pub fn run(&self) -> ClosedLoopRun {
        let n = self.n;
        let mut rng = Rng::new(self.seed);
        // Reference: doublets every 4 s (1 s up, 1 s down), plus a multisine of 12 sines
        // log-spaced over the band with random phases.
        let period = (4.0 / self.ts).round().max(1.0) as usize;
        let half = (1.0 / self.ts).round().max(1.0) as usize;
        let sines = 12usize;
        let (w_lo, w_hi) = self.band;
        let freqs: Vec<f64> = (0..sines)
            .map(|i| w_lo * (w_hi / w_lo).powf(i as f64 / (sines - 1) as f64))
            .collect();
        let phases: Vec<f64> = (0..sines)
            .map(|_| std::f64::consts::TAU * rng.uniform())
            .collect();
        let reference: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 * self.ts;
                let m = k % period;
                let d = if m < half {
                    self.doublet
                } else if m < 2 * half {
                    -self.doublet
                } else {
                    0.0
                };
                let ms: f64 = freqs
                    .iter()
                    .zip(&phases)
                    .map(|(w, ph)| (w * t + ph).sin())
                    .sum();
                d + self.multisine * ms
            })
            .collect();
        let f = (-self.pole * self.ts).exp();
        let b = self.gain * (1.0 - f) / self.pole;
        let dly = self.delay_samples();
        let rho = (-self.ts / self.turbulence_time.max(self.ts)).exp();
        let d_std = self.turbulence * (1.0 - rho * rho).sqrt();
        let alpha = (-self.d_cutoff * self.ts).exp();
        let mut input = vec![0.0; n];
        let mut output = vec![0.0; n];
        let mut truth = vec![0.0; n];
        let (mut p, mut dist, mut integ, mut dfilt, mut y_prev) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..n {
            truth[k] = p;
            let y = p + self.sensor_noise * rng.normal();
            output[k] = y;
            let e = reference[k] - y;
            integ += e * self.ts;
            // Derivative of the measurement, first-order filtered (no derivative kick).
            let raw = if k == 0 { 0.0 } else { (y - y_prev) / self.ts };
            dfilt = alpha * dfilt + (1.0 - alpha) * raw;
            y_prev = y;
            let u = self.kp * e + self.ki * integ - self.kd * dfilt;
            input[k] = u;
            let ud = if k >= dly { input[k - dly] } else { 0.0 };
            p = f * p + b * (ud + dist);
            dist = rho * dist + d_std * rng.normal();
        }
        ClosedLoopRun {
            reference,
            input,
            output,
            truth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_gives_same_stream_and_noise_has_unit_variance() {
        let a = Rng::new(7).white(20000, 1.0);
        let b = Rng::new(7).white(20000, 1.0);
        assert_eq!(a, b);
        let m = a.iter().sum::<f64>() / a.len() as f64;
        let v = a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.03, "{m} {v}");
    }

    #[test]
    fn prbs_takes_only_two_values() {
        let u = Rng::new(1).prbs(1000, 2.0, 3);
        assert!(u.iter().all(|x| *x == 2.0 || *x == -2.0));
        assert!(u.contains(&2.0) && u.contains(&-2.0));
    }
}
