//! Deterministic noise: every random number is a hash of (scenario seed, sensor, frame time,
//! sample index, draw), so a frame is the same whatever order or how often it is rendered, and
//! replaying the same times reproduces it byte for byte. No state, no OS randomness.

/// Which sensor a draw belongs to (keeps the streams of different sensors independent).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stream {
    Thermal = 1,
    Depth = 2,
    Lidar = 3,
}

/// SplitMix64's finaliser: a bijective, well-mixing hash of a 64-bit word.
const fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random source of one frame of one sensor.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FrameNoise {
    key: u64,
}

impl FrameNoise {
    pub(crate) fn new(seed: u64, stream: Stream, stamp_ns: u64) -> Self {
        let key = mix(mix(seed ^ 0x9E37_79B9_7F4A_7C15) ^ (stream as u64)) ^ mix(stamp_ns);
        Self { key: mix(key) }
    }

    /// A uniform 64-bit word for sample `index`, draw `draw`.
    fn word(self, index: u64, draw: u64) -> u64 {
        mix(self.key ^ mix(index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ draw))
    }

    /// Uniform in `[0, 1)`.
    pub(crate) fn uniform(self, index: u64, draw: u64) -> f64 {
        (self.word(index, draw) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller on two uniforms).
    pub(crate) fn gaussian(self, index: u64, draw: u64) -> f64 {
        // 1 − u ∈ (0, 1]: the logarithm is finite.
        let u1 = 1.0 - self.uniform(index, draw);
        let u2 = self.uniform(index, draw ^ 0x5555_5555);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_reproducible_and_distributed() {
        let a = FrameNoise::new(7, Stream::Depth, 1_000);
        let b = FrameNoise::new(7, Stream::Depth, 1_000);
        let c = FrameNoise::new(7, Stream::Depth, 1_001);
        assert_eq!(a.uniform(3, 0).to_bits(), b.uniform(3, 0).to_bits());
        assert_ne!(a.uniform(3, 0).to_bits(), c.uniform(3, 0).to_bits());
        let n = 20_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for i in 0..n {
            let u = a.uniform(i, 1);
            assert!((0.0..1.0).contains(&u));
            let g = a.gaussian(i, 2);
            sum += g;
            sum2 += g * g;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
    }
}
