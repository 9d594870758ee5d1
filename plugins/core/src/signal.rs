//! Deterministic test signals: a seeded generator, Gaussian noise and PRBS.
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
