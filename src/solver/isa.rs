//! Which build of the pair loops and of the candidate scan runs: portable,
//! AVX2 or AVX-512, chosen once at run time.

/// Which build of the loops runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Portable code (any CPU).
    Portable,
    /// x86-64 AVX2.
    Avx2,
    /// x86-64 AVX-512 (F).
    Avx512,
}

impl Isa {
    /// The widest build this CPU runs. `ADAPTIVE_SPH_SIMD` = `0` or
    /// `portable` forbids SIMD, `avx2` caps it at AVX2.
    pub fn detect() -> Isa {
        let cap = std::env::var("ADAPTIVE_SPH_SIMD").unwrap_or_default();
        let best = Isa::best();
        match cap.as_str() {
            "0" | "portable" => Isa::Portable,
            "avx2" if best == Isa::Avx512 => Isa::Avx2,
            _ => best,
        }
    }

    /// The widest build this CPU supports. (The SIMD scans count their
    /// hits with POPCNT, which every AVX2 CPU has; it is checked anyway.)
    pub fn best() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::is_x86_feature_detected!("popcnt") {
                return Isa::Portable;
            }
            if std::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// Every build this CPU can run (for tests comparing them).
    pub fn available() -> Vec<Isa> {
        let best = Isa::best();
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|&i| i as u8 <= best as u8)
            .collect()
    }
}
