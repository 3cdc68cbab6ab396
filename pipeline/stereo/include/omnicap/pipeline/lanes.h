#pragma once
// Four lanes of floats as one value, and the same code for one float or four: the renderer's
// per-vertex arithmetic is written once as a template on V = float or F4 (its strips' last
// vertices, and its other steps, take the float one). Any thread.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace omnicap::pipeline::lanes {

// Four lanes of floats or of int masks (GCC's vector extensions: SSE2 on the x86-64 baseline,
// whatever the target has elsewhere). Lane-wise comparisons give -1 / 0 masks.
using F4 = float __attribute__((vector_size(16)));
using I4 = std::int32_t __attribute__((vector_size(16)));

inline F4 load4(const float* p) {
  F4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline I4 load4(const std::int32_t* p) {
  I4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline F4 select4(I4 mask, F4 a, F4 b) {
  return reinterpret_cast<F4>((reinterpret_cast<I4>(a) & mask) | (reinterpret_cast<I4>(b) & ~mask));
}
// std::min(a, b) is b < a ? b : a, which is exactly SSE's minps(b, a) (and std::max(a, b),
// a < b ? b : a, maxps(b, a)): one instruction instead of a compare and a select.
inline F4 min4(F4 a, F4 b) {
#if defined(__SSE2__)
  return _mm_min_ps(b, a);
#else
  return select4(b < a, b, a);
#endif
}
inline F4 max4(F4 a, F4 b) {
#if defined(__SSE2__)
  return _mm_max_ps(b, a);
#else
  return select4(a < b, b, a);
#endif
}
inline F4 splat4(float v) {
  return F4{v, v, v, v};
}
// Bit k set where lane k's mask is set (its sign bit: masks are -1 or 0). One instruction
// with SSE, where the OR of the lanes took four extractions.
inline int lane_bits(I4 m) {
#if defined(__SSE2__)
  return _mm_movemask_ps(reinterpret_cast<__m128>(m));
#else
  return (m[0] < 0 ? 1 : 0) | (m[1] < 0 ? 2 : 0) | (m[2] < 0 ? 4 : 0) | (m[3] < 0 ? 8 : 0);
#endif
}
inline bool any4(I4 m) {
  return lane_bits(m) != 0;
}

// The same code for one float or four (F4): selects, square roots, minima and maxima.
inline float pick(bool m, float a, float b) {
  return m ? a : b;
}
inline F4 pick(I4 m, F4 a, F4 b) {
  return select4(m, a, b);
}
// 1 / sqrt(v), v > 0: for four lanes SSE's estimate and one Newton step (relative error about
// 5e-7, against 2.4e-4 for the estimate alone), four times cheaper than sqrtps and divps.
inline float inverse_root(float v) {
  return 1 / std::sqrt(v);
}
inline F4 inverse_root(F4 v) {
#if defined(__SSE2__)
  const F4 e = _mm_rsqrt_ps(v);
  return e * (1.5F - 0.5F * v * e * e);
#else
  return 1 / F4{std::sqrt(v[0]), std::sqrt(v[1]), std::sqrt(v[2]), std::sqrt(v[3])};
#endif
}
inline float lower(float a, float b) {
  return std::min(a, b);
}
inline F4 lower(F4 a, F4 b) {
  return min4(a, b);
}
inline float higher(float a, float b) {
  return std::max(a, b);
}
inline F4 higher(F4 a, F4 b) {
  return max4(a, b);
}
inline bool both(bool a, bool b) {
  return a && b;
}
inline I4 both(I4 a, I4 b) {
  return a & b;
}
inline bool any_of(bool m) {
  return m;
}
inline bool any_of(I4 m) {
  return any4(m);
}
template <typename V>
inline V load_lanes(const float* p) {
  if constexpr (std::is_same_v<V, float>) {
    return *p;
  } else {
    return load4(p);
  }
}
template <typename V>
inline void store_lanes(float* p, V v) {
  if constexpr (std::is_same_v<V, float>) {
    *p = v;
  } else {
    std::memcpy(p, &v, sizeof v);
  }
}
// Four values of four interleaved fields (p[4 k + f], lane k) as one vector per field.
inline void deinterleave4(const float* p, F4& f0, F4& f1, F4& f2, F4& f3) {
  f0 = load4(p);
  f1 = load4(p + 4);
  f2 = load4(p + 8);
  f3 = load4(p + 12);
#if defined(__SSE2__)
  _MM_TRANSPOSE4_PS(f0, f1, f2, f3);
#else
  const F4 a = f0, b = f1, c = f2, e = f3;
  f0 = F4{a[0], b[0], c[0], e[0]};
  f1 = F4{a[1], b[1], c[1], e[1]};
  f2 = F4{a[2], b[2], c[2], e[2]};
  f3 = F4{a[3], b[3], c[3], e[3]};
#endif
}

// atan(z) to float precision (about 1e-7 rad), several times faster than libm's: the polynomial
// and range reduction of Cephes' atanf.c (S. L. Moshier, netlib.org/cephes), with the reduction
// only where a lane needs it. The point placement calls it once or twice per vertex.
template <typename V>
inline V fast_atan(V z) {
  const V zero = z - z;
  const V a = pick(z < zero, -z, z);
  const auto mid = a > 0.4142135623730950F;  // tan(pi / 8)
  V x = a;
  V offset = zero;
  // The placement's angles are nearly all below pi / 8: no reduction, and no division, then.
  if (any_of(mid)) [[unlikely]] {
    const auto big = a > 2.414213562373095F;  // tan(3 pi / 8)
    // The other branches' quotients (a = 0 included) are discarded.
    x = pick(big, -1 / a, pick(mid, (a - 1) / (a + 1), a));
    offset = pick(big, zero + 1.570796326794897F, pick(mid, zero + 0.7853981633974483F, zero));
  }
  const V x2 = x * x;
  const V poly = (((8.05374449538e-2F * x2 - 1.38776856032e-1F) * x2 + 1.99777106478e-1F) * x2 -
                  3.33329491539e-1F) *
                     x2 * x +
                 x;
  const V r = offset + poly;
  return pick(z < zero, -r, r);
}

}  // namespace omnicap::pipeline::lanes
