//! The instruction set of the SIMD loops (the stencil's sums, the noise's Philox rounds):
//! found at run time by [`pulp`], so that one binary runs AVX-512 on the nodes that have
//! it, AVX2 on those that do not, and scalar code elsewhere.
//!
//! The loops' lanes are particles (or noise sites), never terms of one sum, and Rust does
//! not contract `a * b + c` into a fused multiply-add, so every instruction set gives the
//! same bits: a run's results do not depend on the node it ran on. The tests hold each set
//! the processor has to the scalar code's bits ([`InstructionSet::available`]).

use serde::{Deserialize, Serialize};

/// An instruction set the SIMD loops can be compiled for (`summary.json` writes it in
/// lower case: `scalar`, `avx2`, `avx512`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InstructionSet {
    /// One value at a time.
    Scalar,
    /// x86-64-v3: AVX2 and FMA (4 doubles a vector).
    Avx2,
    /// x86-64-v4: AVX-512 F, BW, CD, DQ and VL (8 doubles a vector).
    Avx512,
}

impl InstructionSet {
    /// The widest set this processor has.
    pub fn detect() -> Self {
        Self::of(pulp::Arch::new())
    }

    /// Every set this processor can run, the narrowest first.
    pub fn available() -> Vec<Self> {
        [Self::Scalar, Self::Avx2, Self::Avx512]
            .into_iter()
            .filter(|s| s.arch().is_some())
            .collect()
    }

    /// `pulp`'s dispatcher for this set, if the processor has it.
    pub(crate) fn arch(self) -> Option<pulp::Arch> {
        match self {
            Self::Scalar => Some(pulp::Arch::Scalar),
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => pulp::x86::V3::try_new().map(pulp::Arch::V3),
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => pulp::x86::V4::try_new().map(pulp::Arch::V4),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The set of a dispatcher.
    pub(crate) fn of(arch: pulp::Arch) -> Self {
        match arch {
            #[cfg(target_arch = "x86_64")]
            pulp::Arch::V4(_) => Self::Avx512,
            #[cfg(target_arch = "x86_64")]
            pulp::Arch::V3(_) => Self::Avx2,
            _ => Self::Scalar,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detected_set_is_the_widest_available_and_scalar_always_is() {
        let all = InstructionSet::available();
        assert_eq!(all.first(), Some(&InstructionSet::Scalar));
        assert_eq!(all.last(), Some(&InstructionSet::detect()));
        for s in all {
            assert_eq!(InstructionSet::of(s.arch().expect("available")), s);
        }
    }
}
