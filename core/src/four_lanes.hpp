#pragma once
// What the kernels' explicit four-lane loops share (private to core/src): a vector of four doubles
// (GCC/Clang vector extensions; OTM_FOUR_LANES is defined where they exist, and each loop has a
// scalar fallback in the same order) and the attribute that compiles a function a second time for
// AVX2, chosen once when the module loads (function multi-versioning on x86-64 ELF targets). No FMA
// in the clone: a fused multiply-add rounds once where the baseline rounds twice, and the two builds
// must give the same bits.
#if defined(__GNUC__) || defined(__clang__)
#define OTM_FOUR_LANES 1
namespace otm::lanes {
typedef double Four __attribute__((vector_size(32)));
typedef long long FourBits __attribute__((vector_size(32)));  // the same lanes as integers (masks, exponents)
}  // namespace otm::lanes
#endif

#if defined(OTM_FOUR_LANES) && defined(__x86_64__) && defined(__ELF__) && defined(__has_attribute)
#if __has_attribute(target_clones)
#define OTM_AVX2_CLONES __attribute__((target_clones("avx2", "default")))
#endif
#endif
#ifndef OTM_AVX2_CLONES
#define OTM_AVX2_CLONES
#endif
