// The CPU backend's evaluation of a batch of Verlet pairs (verlet_pairs.h, pass 1): each pair's
// two sides in the two halves of an SSE2 register, so that one instruction does what
// evaluate_pair and contact_law do for grain i and for grain j. Every operation is the scalar
// one of those functions, in their order, on that side's own inputs (IEEE arithmetic is the same
// in a vector half: the same bits; the selects replace the branches on the same conditions). The
// batch's pairs go through each stage together, so that the chains of roots and quotients of
// several pairs overlap, and the roots and quotients of |d|, |d_t old|, |t| and |f_t| are taken
// for two pairs in one instruction: the two sides' vectors are negatives of each other in value
// (every operation on them is sign-symmetric, and a pair's two history rows stay negatives, as
// contact_gather.h says), so their sums of squares are the same bits in both halves (a signed
// zero squares to +0 either way). The test PairPassesGiveThePerGrainGathersBits holds this path
// to the per-grain gather's bits. Without SSE2, or in single precision, the batch runs lane by
// lane (VerletPairLanes).
#pragma once
#include "tillsim/physics/verlet_pairs.h"

#if defined(__SSE2__) && !defined(TILLSIM_SINGLE_PRECISION)
#include <emmintrin.h>
#define TILLSIM_CPU_PAIRS_SSE2 1
#endif

namespace tillsim {

#if defined(TILLSIM_CPU_PAIRS_SSE2)

namespace sse2_pairs {

using V = __m128d;  // (side of grain i, side of grain j)
struct V3 {
  V x, y, z;
};
inline V add(V a, V b) { return _mm_add_pd(a, b); }
inline V sub(V a, V b) { return _mm_sub_pd(a, b); }
inline V mul(V a, V b) { return _mm_mul_pd(a, b); }
inline V3 add(V3 a, V3 b) { return {add(a.x, b.x), add(a.y, b.y), add(a.z, b.z)}; }
inline V3 sub(V3 a, V3 b) { return {sub(a.x, b.x), sub(a.y, b.y), sub(a.z, b.z)}; }
inline V3 mul(V s, V3 a) { return {mul(s, a.x), mul(s, a.y), mul(s, a.z)}; }  // s * a (real.h)
inline V dot(V3 a, V3 b) { return add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z)); }
inline V3 cross(V3 a, V3 b) {
  return {sub(mul(a.y, b.z), mul(a.z, b.y)), sub(mul(a.z, b.x), mul(a.x, b.z)), sub(mul(a.x, b.y), mul(a.y, b.x))};
}
inline V neg(V a) { return _mm_xor_pd(a, _mm_set1_pd(-0.0)); }  // unary minus: the sign bit
inline V select(V mask, V a) { return _mm_and_pd(mask, a); }   // a where mask, else +0
inline V3 select(V mask, V3 a) { return {select(mask, a.x), select(mask, a.y), select(mask, a.z)}; }
inline V blend(V mask, V a, V b) { return _mm_or_pd(_mm_and_pd(mask, a), _mm_andnot_pd(mask, b)); }
inline V3 blend(V mask, V3 a, V3 b) { return {blend(mask, a.x, b.x), blend(mask, a.y, b.y), blend(mask, a.z, b.z)}; }
inline V pair(Real a, Real b) { return _mm_set_pd(b, a); }  // half 0 = a
inline V swap(V a) { return _mm_shuffle_pd(a, a, 1); }       // the halves exchanged
inline V3 swap(V3 a) { return {swap(a.x), swap(a.y), swap(a.z)}; }
inline V3 pair(Vec3 a, Vec3 b) { return {pair(a.x, b.x), pair(a.y, b.y), pair(a.z, b.z)}; }
inline Vec3 half0(V3 a) { return {_mm_cvtsd_f64(a.x), _mm_cvtsd_f64(a.y), _mm_cvtsd_f64(a.z)}; }
inline Vec3 half1(V3 a) {
  return {_mm_cvtsd_f64(_mm_unpackhi_pd(a.x, a.x)), _mm_cvtsd_f64(_mm_unpackhi_pd(a.y, a.y)),
          _mm_cvtsd_f64(_mm_unpackhi_pd(a.z, a.z))};
}

// Half 0 of a and of b in one register, the operation once, the results back in both halves of
// each: for roots and quotients whose inputs are the same bits in both halves (sums of squares of
// the two sides' vectors, which are negatives of each other in value), one instruction for two
// pairs.
template <class Op>
inline void shared2(V a, V b, V* ra, V* rb, Op op) {
  const V r = op(_mm_unpacklo_pd(a, b));
  *ra = _mm_unpacklo_pd(r, r);
  *rb = _mm_unpackhi_pd(r, r);
}
inline V sqrt2(V a) { return _mm_sqrt_pd(a); }

// The values of a pair between the stages.
struct Lane {
  V r_own, r_other, dist2, dist, inv, delta, k, len_old2, len_new2, len_old, len_new;
  V3 d, v_rel, w_own, w_other, d_old;
  V fn, ratio, rotate;
  V3 n, vt, t, dt_new, ft;
  V ft_len2, ft_len;
};

}  // namespace sse2_pairs

// pass 1's batch evaluation on the CPU (verlet_pair_pass's Eval).
struct CpuPairBatch {
  template <int B>
  void operator()(const PairBatch<B>& q, const GrainView& g, const VerletPairsView& pv, const SimParams& p) const {
    using namespace sse2_pairs;
    const Material& mat = p.material;
    const int nb = q.n;
    const int ne = nb + (nb & 1);  // lanes in twos (an odd batch's last lane repeated, not stored)
    Lane L[B + 1];
    for (int l = 0; l < nb; ++l) {  // the inputs of both sides
      const uint32_t s = q.s[l], t = q.t[l];
      Lane& x = L[l];
      x.r_own = pair(g.r[s], g.r[t]);
      x.r_other = swap(x.r_own);
      x.d = pair(q.da[l], q.db[l]);
      x.dist2 = dot(x.d, x.d);
      const V3 v = pair(Vec3{g.vx[s], g.vy[s], g.vz[s]}, Vec3{g.vx[t], g.vy[t], g.vz[t]});
      x.v_rel = sub(v, swap(v));  // vi - vj, vj - vi
      x.w_own = pair(Vec3{g.wx[s], g.wy[s], g.wz[s]}, Vec3{g.wx[t], g.wy[t], g.wz[t]});
      x.w_other = swap(x.w_own);
      x.d_old = pair(pv.d[q.k[l]], pv.d[pv.mirror[q.k[l]]]);
    }
    if (ne > nb) L[nb] = L[nb - 1];
    const V one = _mm_set1_pd(1), half = _mm_set1_pd(0.5), zero = _mm_setzero_pd();
    const V e_pi = _mm_set1_pd(mat.E * kPi), gamma_n = _mm_set1_pd(mat.gamma_n), mu = _mm_set1_pd(mat.mu);
    const V dt = _mm_set1_pd(p.dt);
    for (int l = 0; l < ne; l += 2) {  // evaluate_pair: |d| and 1/|d|
      shared2(L[l].dist2, L[l + 1].dist2, &L[l].dist, &L[l + 1].dist, sqrt2);
      shared2(L[l].dist, L[l + 1].dist, &L[l].inv, &L[l + 1].inv, [&](V a) { return _mm_div_pd(one, a); });
    }
    for (int l = 0; l < ne; ++l) {  // evaluate_pair: n, delta, vc; contact_stiffness; contact_law: vn,
      Lane& x = L[l];               // fn, vt; rotate_history: t
      const V rsum = add(x.r_own, x.r_other);
      x.delta = sub(rsum, x.dist);
      x.k = mul(mul(e_pi, rsum), half);  // / 2: the same bits
      x.n = mul(x.inv, x.d);
      const V3 spin = add(mul(x.r_own, x.w_own), mul(x.r_other, x.w_other));
      const V3 vc = sub(x.v_rel, cross(spin, x.n));
      const V vn = dot(vc, x.n);
      const V fn = sub(mul(x.k, x.delta), mul(gamma_n, vn));
      x.fn = _mm_andnot_pd(_mm_cmplt_pd(fn, zero), fn);  // fn < 0: +0
      x.vt = sub(vc, mul(vn, x.n));
      x.len_old2 = dot(x.d_old, x.d_old);
      x.t = sub(x.d_old, mul(dot(x.d_old, x.n), x.n));
      x.len_new2 = dot(x.t, x.t);
    }
    for (int l = 0; l < ne; l += 2) {  // rotate_history: |d_t old|, |t| and their ratio
      Lane &x = L[l], &y = L[l + 1];
      shared2(x.len_old2, y.len_old2, &x.len_old, &y.len_old, sqrt2);
      shared2(x.len_new2, y.len_new2, &x.len_new, &y.len_new, sqrt2);
      const V ratio = _mm_div_pd(_mm_unpacklo_pd(x.len_old, y.len_old), _mm_unpacklo_pd(x.len_new, y.len_new));
      x.ratio = _mm_unpacklo_pd(ratio, ratio);
      y.ratio = _mm_unpackhi_pd(ratio, ratio);
    }
    for (int l = 0; l < ne; ++l) {  // d = rotated + dt vt, ft = -k d
      Lane& x = L[l];
      x.rotate = _mm_cmpgt_pd(x.len_new, zero);
      x.dt_new = add(select(x.rotate, mul(x.ratio, x.t)), mul(dt, x.vt));
      x.ft = mul(neg(x.k), x.dt_new);
      x.ft_len2 = dot(x.ft, x.ft);
    }
    for (int l = 0; l < ne; l += 2) shared2(L[l].ft_len2, L[l + 1].ft_len2, &L[l].ft_len, &L[l + 1].ft_len, sqrt2);
    for (int l = 0; l < nb; ++l) {  // the Coulomb cap; force, torque; the entries
      Lane& x = L[l];
      const V ft_max = mul(mu, x.fn);
      const V slip = _mm_cmpgt_pd(x.ft_len, ft_max);
      V3 ft = x.ft, d = x.dt_new;
      if (_mm_movemask_pd(slip)) {
        const V d_len = _mm_sqrt_pd(dot(d, d));
        const V3 ft_cap = mul(_mm_div_pd(neg(ft_max), d_len), d);
        const V3 d_cap = mul(_mm_div_pd(ft_max, mul(x.k, d_len)), d);
        ft = blend(slip, ft_cap, ft);
        d = blend(slip, d_cap, d);
      }
      const V lever = sub(x.r_own, mul(half, x.delta));
      const V3 force = add(mul(x.fn, x.n), ft);
      const V3 torque = cross(mul(neg(lever), x.n), ft);
      const uint32_t ka = q.k[l], kb = pv.mirror[ka];
      pv.f[ka] = half0(force), pv.tq[ka] = half0(torque), pv.d[ka] = half0(d);
      pv.f[kb] = half1(force), pv.tq[kb] = half1(torque), pv.d[kb] = half1(d);
    }
  }
};

#else

using CpuPairBatch = VerletPairLanes;

#endif

}  // namespace tillsim
