// The task's inner loop fused into one call: for k substeps, controller -> PositionVerlet substep of the
// Cosserat rod on its friction plane -> destruction and target checks, for a range of rods.
//
// This is a transcription of the torch reference, operation for operation and in the same order:
//   spikingsoft/task.py            control_substep (freezing, reach, active/silent counts)
//   spikingsoft/physics/stepper.py substep, is_destroyed
//   spikingsoft/physics/internal.py, friction.py, damping.py, forcing.py, linalg.py
//   spikingsoft/controllers/dts.py + dts_neuron.py, torque.py, cpg.py
// The torch code is the readable reference; the tests check that this kernel gives its states to round-off
// (and PyElastica's). What differs: one call runs many substeps, each group of SIMD-width rods keeps its state in
// a small local buffer (L1-resident) for all of them, transcendental functions are ATen's Sleef-vectorised
// ones, and the rotational damping factor b^e (damping.py) is exp(e log b), a few ulp from pow (fused/build.py
// ARITHMETIC). The plane is the x-y plane with normal +z and no static friction (what SnakeConfig builds);
// anything else runs on the torch path.
//
// Layout (batch last, as in torch): a field of 3-vectors over K nodes/elements is (3, K, B), directors are
// (3, 3, N, B), controller fields (m, B). Rods [b_lo, b_hi) are advanced; the arrays are updated in place.

#include <ATen/cpu/vec/vec.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace {

struct Params {
  int64_t N;           // elements
  int64_t m;           // segments
  int64_t n;           // elements per segment
  int64_t B;           // batch size (row stride of every batch-last array)
  int64_t substeps;    // substeps in this call
  int64_t controller;  // 0 torque (gamma = prep[0]), 1 dts, 2 cpg
  int64_t has_plane;   // 0: no ground
  int64_t freeze_reached;  // 1: a snake that touched its target stays put (TaskConfig.end_at_touch)
  double dt, damp_v;
  double plane_k, plane_nu, mu_f, mu_b, mu_s, slip_tol, surface_tol, origin_z;
  double dil_lo, dil_hi;
  double success_r2;   // success_radius ** 2
  double c[8];         // controller constants (see controller_* below)
  const void* rod;     // packed rod parameters of the dtype, see RodView
};

struct Buffers {
  void* x;             // (3, N+1, B)
  void* v;             // (3, N+1, B)
  void* Q;             // (3, 3, N, B)
  void* w;             // (3, N, B)
  void* ctrl[4];       // controller state, (m, B) each (dts: u, o; cpg: x_e, x_f, y_e, y_f)
  const void* prep[2]; // per-env-step constants, (m, B) each (dts: u_n, u_p; torque: gamma; cpg: u_e, u_f)
  const void* target;  // (2, B)
  uint8_t* destroyed;  // (B,) bool
  uint8_t* reached;    // (B,) bool
  void* active;        // (B,) substeps played
  void* silent;        // (B,) silent (substep, segment) pairs
  void* torque;        // (m, B) last torques
  void* effort;        // (B,) sum of |gamma| over the (substep, segment) pairs played
  void* work;          // (B,) sum over played substeps of sum_s |gamma_s (w_first - w_last) . z| dt
};

template <typename T>
struct Loop {
  using V = at::vec::Vectorized<T>;
  static constexpr int L = V::size();

  const Params& p;
  const Buffers& io;
  const int64_t N, m, B;
  // packed rod parameters (each a plain array over nodes/elements, broadcast over rods)
  const T *mass, *volume, *l0, *rvl, *inertia, *inv_inertia, *shear, *bend, *damp_w, *grav;
  std::vector<T> log_damp_w;  // log of damp_w, (3, N)

  // per-group state, two copies (current and next): x, v (3, N+1), Q (3, 3, N), w (3, N)
  std::vector<V> mem;
  V *x0, *v0, *Q0, *w0, *x1, *v1, *Q1, *w1;
  // controller state (4, m) x2, prep (2, m), torque (m)
  V *c0, *c1, *pr, *tq;
  // scratch
  V *len, *tan, *rad, *dil, *icube, *Qt, *stress, *kap, *cpl, *rdv, *drate, *fint, *tint, *fext, *text, *gam, *F;

  Loop(const Params& p_, const Buffers& io_) : p(p_), io(io_), N(p_.N), m(p_.m), B(p_.B) {
    const T* r = static_cast<const T*>(p.rod);
    mass = r; r += N + 1;
    volume = r; r += N;
    l0 = r; r += N;
    rvl = r; r += N - 1;
    inertia = r; r += 3 * N;
    inv_inertia = r; r += 3 * N;
    shear = r; r += 3 * N;
    bend = r; r += 3 * (N - 1);
    damp_w = r; r += 3 * N;
    grav = r;
    log_damp_w.resize(3 * N);  // b^e below as exp(e log b): one exp instead of a pow, a third of the substep's time
    for (int64_t i = 0; i < 3 * N; ++i) log_damp_w[i] = std::log(damp_w[i]);
    const int64_t nx = 3 * (N + 1), nQ = 9 * N, nw = 3 * N;
    const int64_t sizes[] = {nx, nx, nQ, nw, nx, nx, nQ, nw, 4 * m, 4 * m, 2 * m, m,
                             N, 3 * N, N, N, N, 3 * N, 3 * N, 3 * N, 3 * N, N + 1, N, nx, nw, nx, nw, m, 3 * N};
    int64_t total = 0;
    for (int64_t s : sizes) total += s;
    mem.resize(total);
    V* q = mem.data();
    V** ptrs[] = {&x0, &v0, &Q0, &w0, &x1, &v1, &Q1, &w1, &c0, &c1, &pr, &tq,
                  &len, &tan, &rad, &dil, &icube, &Qt, &stress, &kap, &cpl, &rdv, &drate, &fint, &tint, &fext, &text,
                  &gam, &F};
    for (int i = 0; i < int(sizeof(sizes) / sizeof(sizes[0])); ++i) {
      *ptrs[i] = q;
      q += sizes[i];
    }
  }

  // --- moving a group of rods between the batch-last arrays and the local buffer --------------------------------
  static V load(const T* src, int cnt) {
    if (cnt == L) return V::loadu(src);
    alignas(64) T tmp[L];
    for (int i = 0; i < L; ++i) tmp[i] = src[i < cnt ? i : 0];  // pad with the group's first rod
    return V::loadu(tmp);
  }
  static void store(const V& a, T* dst, int cnt) {
    if (cnt == L) a.store(dst);
    else a.store(dst, cnt);
  }
  void gather(V* dst, const void* src, int64_t rows, int64_t b0, int cnt) const {
    const T* s = static_cast<const T*>(src);
    for (int64_t r = 0; r < rows; ++r) dst[r] = load(s + r * B + b0, cnt);
  }
  void scatter(const V* src, void* dst, int64_t rows, int64_t b0, int cnt) const {
    T* d = static_cast<T*>(dst);
    for (int64_t r = 0; r < rows; ++r) store(src[r], d + r * B + b0, cnt);
  }
  static V mask_of(const uint8_t* flags, int64_t b0, int cnt) {
    alignas(64) T tmp[L];
    for (int i = 0; i < L; ++i) tmp[i] = (i < cnt && flags[b0 + i] != 0) ? T(1) : T(0);
    return V::loadu(tmp) > V(T(0.5));
  }
  static V lane_index() {
    alignas(64) T tmp[L];
    for (int i = 0; i < L; ++i) tmp[i] = T(i);
    return V::loadu(tmp);
  }

  // index helpers: vector field (3, K) component c at k; directors (3, 3, N) row i column j at k
  static int64_t I3(int64_t c, int64_t k, int64_t K) { return c * K + k; }
  int64_t IQ(int64_t i, int64_t j, int64_t k) const { return (i * 3 + j) * N + k; }

  // --- linalg (linalg.py) --------------------------------------------------------------------------------------
  // Q <- R(scale·ω) Q in place (Rodrigues, `rotate`)
  void rotate(V* Q, const V* w, T scale) const {
    const V eps(T(1e-14)), one(T(1)), sc(scale);
    for (int64_t k = 0; k < N; ++k) {
      V o0 = w[I3(0, k, N)], o1 = w[I3(1, k, N)], o2 = w[I3(2, k, N)];
      V theta = (o0 * o0 + o1 * o1 + o2 * o2).sqrt();
      V den = theta + eps;
      V u0 = o0 / den, u1 = o1 / den, u2 = o2 / den;
      theta = theta * sc;
      V s = theta.sin();
      V c = one - theta.cos();
      V R00 = one - c * (u1 * u1 + u2 * u2);
      V R11 = one - c * (u0 * u0 + u2 * u2);
      V R22 = one - c * (u0 * u0 + u1 * u1);
      V R01 = s * u2 + c * u0 * u1;
      V R10 = V(T(0)) - s * u2 + c * u0 * u1;
      V R02 = V(T(0)) - s * u1 + c * u0 * u2;
      V R20 = s * u1 + c * u0 * u2;
      V R12 = s * u0 + c * u1 * u2;
      V R21 = V(T(0)) - s * u0 + c * u1 * u2;
      for (int j = 0; j < 3; ++j) {
        V q0 = Q[IQ(0, j, k)], q1 = Q[IQ(1, j, k)], q2 = Q[IQ(2, j, k)];
        Q[IQ(0, j, k)] = R00 * q0 + R01 * q1 + R02 * q2;
        Q[IQ(1, j, k)] = R10 * q0 + R11 * q1 + R12 * q2;
        Q[IQ(2, j, k)] = R20 * q0 + R21 * q1 + R22 * q2;
      }
    }
  }

  // --- the controllers (controllers/*.py) ----------------------------------------------------------------------
  // gam (m) and c1 (controller state after this substep) from c0, pr and the positions x0
  void controller_step() {
    const int64_t n = p.n, i1 = n / 3, i2 = (2 * n) / 3, K = N + 1;
    if (p.controller == 0) {  // torque: the action itself
      for (int64_t s = 0; s < m; ++s) gam[s] = pr[s];
    } else if (p.controller == 1) {  // DTS neuron on the segment deformation (Snake.deformation, dts_step)
      const V a1(T(p.c[0])), a2(T(p.c[1])), ct(T(p.c[2])), one(T(1)), zero(T(0)), mone(T(-1));
      for (int64_t s = 0; s < m; ++s) {
        const int64_t j0 = s * n, j1 = s * n + i1, j2 = s * n + i2;
        V u1x = x0[I3(0, j1, K)] - x0[I3(0, j0, K)], u1y = x0[I3(1, j1, K)] - x0[I3(1, j0, K)];
        V u2x = x0[I3(0, j2, K)] - x0[I3(0, j1, K)], u2y = x0[I3(1, j2, K)] - x0[I3(1, j1, K)];
        V cz = u1x * u2y - u1y * u2x;
        V d = zero - cz.atan2(u1x * u2x + u1y * u2y);
        V u = c0[s], o = c0[m + s];
        V un = pr[s], up = pr[m + s];
        u = (one - o.abs()) * a1 * u + a2 * d;
        o = V::blendv(V::blendv(zero, one, u < un), mone, u > up);
        c1[s] = u;
        c1[m + s] = o;
        gam[s] = ct * o;
      }
    } else {  // Matsuoka CPG, explicit Euler (cpg.py)
      const V amp_ct(T(p.c[0])), a(T(p.c[1])), b(T(p.c[2])), tr(T(p.c[3])), ta(T(p.c[4])), wa(T(p.c[5])),
          wb(T(p.c[6])), h(T(p.c[7])), zero(T(0));
      const V *xe = c0, *xf = c0 + m, *ye = c0 + 2 * m, *yf = c0 + 3 * m;
      for (int64_t s = 0; s < m; ++s) {
        V ze = at::vec::maximum(xe[s], zero), zf = at::vec::maximum(xf[s], zero);
        V ze_a = s > 0 ? at::vec::maximum(xe[s - 1], zero) : zero;
        V zf_a = s > 0 ? at::vec::maximum(xf[s - 1], zero) : zero;
        V ze_b = s + 1 < m ? at::vec::maximum(xe[s + 1], zero) : zero;
        V zf_b = s + 1 < m ? at::vec::maximum(xf[s + 1], zero) : zero;
        V chain_e = wa * ze_a + wb * ze_b, chain_f = wa * zf_a + wb * zf_b;
        V dxe = (zero - xe[s] - a * zf - b * ye[s] - chain_e + pr[s]) / tr;
        V dxf = (zero - xf[s] - a * ze - b * yf[s] - chain_f + pr[m + s]) / tr;
        V dye = (ze - ye[s]) / ta, dyf = (zf - yf[s]) / ta;
        gam[s] = amp_ct * (ze - zf);
        c1[s] = xe[s] + h * dxe;
        c1[m + s] = xf[s] + h * dxf;
        c1[2 * m + s] = ye[s] + h * dye;
        c1[3 * m + s] = yf[s] + h * dyf;
      }
    }
  }

  // --- one substep (stepper.py `substep`): state 0 -> state 1 ---------------------------------------------------
  void substep() {
    const int64_t K = N + 1;
    const T half = T(0.5) * T(p.dt);
    const V hv(half), dtv(T(p.dt)), eps(T(1e-14)), one(T(1)), zero(T(0)), halfv(T(0.5));
    // 1. half drift
    for (int64_t i = 0; i < 3 * K; ++i) x1[i] = x0[i] + hv * v0[i];
    for (int64_t i = 0; i < 9 * N; ++i) Q1[i] = Q0[i];
    rotate(Q1, w0, half);
    const V* x = x1;
    const V* v = v0;
    const V* Q = Q1;
    const V* w = w0;
    // 2. geometry (internal.py `geometry`)
    const V pi(T(3.141592653589793));
    for (int64_t k = 0; k < N; ++k) {
      V d0 = x[I3(0, k + 1, K)] - x[I3(0, k, K)], d1 = x[I3(1, k + 1, K)] - x[I3(1, k, K)],
        d2 = x[I3(2, k + 1, K)] - x[I3(2, k, K)];
      V l = (d0 * d0 + d1 * d1 + d2 * d2).sqrt() + eps;
      len[k] = l;
      tan[I3(0, k, N)] = d0 / l;
      tan[I3(1, k, N)] = d1 / l;
      tan[I3(2, k, N)] = d2 / l;
      rad[k] = (V(volume[k]) / l / pi).sqrt();
      dil[k] = l / V(l0[k]);
    }
    // internal forces (internal_forces_and_torques): shear / stretch
    // 1 / (Voronoi dilatation)³, used by both bend/twist terms below
    for (int64_t k = 0; k + 1 < N; ++k) {
      V vd = halfv * (len[k + 1] + len[k]) / V(rvl[k]);
      icube[k] = one / (vd * vd * vd);
    }
    for (int64_t k = 0; k < N; ++k) {
      V t0 = tan[I3(0, k, N)], t1 = tan[I3(1, k, N)], t2 = tan[I3(2, k, N)];
      for (int i = 0; i < 3; ++i) {
        V qt = Q[IQ(i, 0, k)] * t0 + Q[IQ(i, 1, k)] * t1 + Q[IQ(i, 2, k)] * t2;
        Qt[I3(i, k, N)] = qt;
        V sg = dil[k] * qt;
        if (i == 2) sg = sg - one;
        stress[I3(i, k, N)] = V(shear[i * N + k]) * sg;
      }
    }
    // lab-frame stress / e on elements, then the two-point difference onto nodes
    for (int64_t k = 0; k < N; ++k) {
      V s0 = stress[I3(0, k, N)], s1 = stress[I3(1, k, N)], s2 = stress[I3(2, k, N)];
      for (int j = 0; j < 3; ++j) F[I3(j, k, N)] = (Q[IQ(0, j, k)] * s0 + Q[IQ(1, j, k)] * s1 + Q[IQ(2, j, k)] * s2) / dil[k];
    }
    for (int j = 0; j < 3; ++j) {
      fint[I3(j, 0, K)] = F[I3(j, 0, N)];
      for (int64_t k = 1; k < N; ++k) fint[I3(j, k, K)] = F[I3(j, k, N)] - F[I3(j, k - 1, N)];
      fint[I3(j, N, K)] = zero - F[I3(j, N - 1, N)];
    }
    // bend / twist: curvature from consecutive directors (`inv_rotate`)
    const int64_t M = N - 1;
    for (int64_t k = 0; k < M; ++k) {
      auto rd = [&](int i, int j) {
        return Q[IQ(i, 0, k + 1)] * Q[IQ(j, 0, k)] + Q[IQ(i, 1, k + 1)] * Q[IQ(j, 1, k)] +
               Q[IQ(i, 2, k + 1)] * Q[IQ(j, 2, k)];
      };
      V vec0 = rd(2, 1) - rd(1, 2), vec1 = rd(0, 2) - rd(2, 0), vec2 = rd(1, 0) - rd(0, 1);
      V tr = (rd(0, 0) + rd(1, 1)) + rd(2, 2);
      tr = at::vec::clamp(tr, V(T(-1)), V(T(3)));
      V theta = (halfv * tr - halfv).acos() + eps;
      V f = V(T(-0.5)) * theta / theta.sin();
      V r = V(rvl[k]);
      kap[I3(0, k, M)] = vec0 * f / r;
      kap[I3(1, k, M)] = vec1 * f / r;
      kap[I3(2, k, M)] = vec2 * f / r;
      for (int i = 0; i < 3; ++i) cpl[I3(i, k, M)] = V(bend[i * M + k]) * kap[I3(i, k, M)];
    }
    for (int64_t k = 0; k < K; ++k)
      rdv[k] = x[I3(0, k, K)] * v[I3(0, k, K)] + x[I3(1, k, K)] * v[I3(1, k, K)] + x[I3(2, k, K)] * v[I3(2, k, K)];
    for (int64_t k = 0; k < N; ++k) {
      V rp1 = x[I3(0, k + 1, K)] * v[I3(0, k, K)] + x[I3(1, k + 1, K)] * v[I3(1, k, K)] +
              x[I3(2, k + 1, K)] * v[I3(2, k, K)];
      V rvp1 = x[I3(0, k, K)] * v[I3(0, k + 1, K)] + x[I3(1, k, K)] * v[I3(1, k + 1, K)] +
               x[I3(2, k, K)] * v[I3(2, k + 1, K)];
      drate[k] = (rdv[k] + rdv[k + 1] - rvp1 - rp1) / len[k] / V(l0[k]);
    }
    // torques: bend_twist_2d + bend_twist_3d + shear_stretch + lagrangian_transport + unsteady_dilatation
    // (bt2d and the quadrature of bt3d are built in F (3, M) scratch rows: a = couple/vd³, b = κ×couple·rvl/vd³)
    V* A = F;  // (3, M) scratch: first couple / vd³, then (κ × couple) rvl / vd³
    for (int64_t k = 0; k < M; ++k) {
      V ic = icube[k];
      for (int i = 0; i < 3; ++i) A[I3(i, k, M)] = cpl[I3(i, k, M)] * ic;
    }
    for (int i = 0; i < 3; ++i) {
      tint[I3(i, 0, N)] = A[I3(i, 0, M)];
      for (int64_t k = 1; k < N - 1; ++k) tint[I3(i, k, N)] = A[I3(i, k, M)] - A[I3(i, k - 1, M)];
      tint[I3(i, N - 1, N)] = zero - A[I3(i, M - 1, M)];
    }
    // bt3d
    for (int64_t k = 0; k < M; ++k) {
      V ic = icube[k];
      V k0 = kap[I3(0, k, M)], k1 = kap[I3(1, k, M)], k2 = kap[I3(2, k, M)];
      V p0 = cpl[I3(0, k, M)], p1 = cpl[I3(1, k, M)], p2 = cpl[I3(2, k, M)];
      V r = V(rvl[k]);
      A[I3(0, k, M)] = (k1 * p2 - k2 * p1) * r * ic;
      A[I3(1, k, M)] = (k2 * p0 - k0 * p2) * r * ic;
      A[I3(2, k, M)] = (k0 * p1 - k1 * p0) * r * ic;
    }
    for (int i = 0; i < 3; ++i) {
      tint[I3(i, 0, N)] = tint[I3(i, 0, N)] + halfv * A[I3(i, 0, M)];
      for (int64_t k = 1; k < N - 1; ++k)
        tint[I3(i, k, N)] = tint[I3(i, k, N)] + halfv * (A[I3(i, k, M)] + A[I3(i, k - 1, M)]);
      tint[I3(i, N - 1, N)] = tint[I3(i, N - 1, N)] + halfv * A[I3(i, M - 1, M)];
    }
    for (int64_t k = 0; k < N; ++k) {
      V q0 = Qt[I3(0, k, N)], q1 = Qt[I3(1, k, N)], q2 = Qt[I3(2, k, N)];
      V s0 = stress[I3(0, k, N)], s1 = stress[I3(1, k, N)], s2 = stress[I3(2, k, N)];
      V r = V(l0[k]);
      V ss0 = (q1 * s2 - q2 * s1) * r, ss1 = (q2 * s0 - q0 * s2) * r, ss2 = (q0 * s1 - q1 * s0) * r;
      V om0 = w[I3(0, k, N)], om1 = w[I3(1, k, N)], om2 = w[I3(2, k, N)];
      V e = dil[k];
      V j0 = V(inertia[0 * N + k]) * om0 / e, j1 = V(inertia[1 * N + k]) * om1 / e, j2 = V(inertia[2 * N + k]) * om2 / e;
      V lt0 = j1 * om2 - j2 * om1, lt1 = j2 * om0 - j0 * om2, lt2 = j0 * om1 - j1 * om0;
      V dr = drate[k];
      tint[I3(0, k, N)] = tint[I3(0, k, N)] + ss0 + lt0 + j0 * dr / e;
      tint[I3(1, k, N)] = tint[I3(1, k, N)] + ss1 + lt1 + j1 * dr / e;
      tint[I3(2, k, N)] = tint[I3(2, k, N)] + ss2 + lt2 + j2 * dr / e;
    }
    // 3. external forcings: gravity, segment torques (forcing.py), then the plane (friction.py)
    for (int64_t i = 0; i < 3 * K; ++i) fext[i] = V(grav[i]);
    for (int64_t i = 0; i < 3 * N; ++i) text[i] = zero;
    for (int64_t s = 0; s < m; ++s) {
      const int64_t kf = s * p.n, kl = s * p.n + p.n - 1;
      V g = gam[s];
      for (int i = 0; i < 3; ++i) {
        text[I3(i, kf, N)] = Q[IQ(i, 2, kf)] * g;
        text[I3(i, kl, N)] = Q[IQ(i, 2, kl)] * (zero - g);
      }
    }
    if (p.has_plane) plane(x, v, Q, w);
    // 4. kick, 5. damping, 6. half drift
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t k = 0; k < K; ++k) {
        const int64_t i = I3(c, k, K);
        V a = (fint[i] + fext[i]) / V(mass[k]);
        v1[i] = (v[i] + dtv * a) * V(T(p.damp_v));
      }
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t k = 0; k < N; ++k) {
        const int64_t i = I3(c, k, N);
        V alpha = (V(inv_inertia[c * N + k]) * (tint[i] + text[i])) * dil[k];
        w1[i] = (w[i] + dtv * alpha) * (V(log_damp_w[c * N + k]) * dil[k]).exp();
      }
    for (int64_t i = 0; i < 3 * K; ++i) x1[i] = x1[i] + hv * v1[i];
    rotate(Q1, w1, half);
  }

  // rod-plane contact with anisotropic kinetic friction, plane normal +z (friction.py `friction_plane`)
  void plane(const V* x, const V* v, const V* Q, const V* w) {
    const int64_t K = N + 1;
    const V zero(T(0)), one(T(1)), halfv(T(0.5)), eps(T(1e-14));
    const V kk(T(p.plane_k)), nu(T(p.plane_nu)), oz(T(p.origin_z)), stol(T(p.surface_tol));
    const V muf(T(p.mu_f)), mub(T(p.mu_b)), mus(T(p.mu_s)), tol(T(p.slip_tol));
    auto slip = [&](V speed) {
      V r = (one - at::vec::minimum(speed / tol - one, one)).abs();
      return V::blendv(one, r, speed > tol);
    };
    auto fsum_z = [&](int64_t k) { return fint[I3(2, k, K)] + fext[I3(2, k, K)]; };
    for (int64_t k = 0; k < N; ++k) {
      // (a) normal response
      V efz = halfv * (fsum_z(k) + fsum_z(k + 1));
      if (k == 0) efz = efz + halfv * fsum_z(0);
      if (k == N - 1) efz = efz + halfv * fsum_z(N);
      V resp = V::blendv(zero - efz, zero, efz > zero);  // z component of the response
      V exz = halfv * (x[I3(2, k, K)] + x[I3(2, k + 1, K)]);
      V ma(mass[k + 1]), mb(mass[k]);
      V msum = ma + mb;
      V ev0 = (ma * v[I3(0, k + 1, K)] + mb * v[I3(0, k, K)]) / msum;
      V ev1 = (ma * v[I3(1, k + 1, K)] + mb * v[I3(1, k, K)]) / msum;
      V ev2 = (ma * v[I3(2, k + 1, K)] + mb * v[I3(2, k, K)]) / msum;
      V dist = (exz - oz) - rad[k];
      V pen = at::vec::minimum(dist, zero);
      V contact = dist <= stol;
      V total_z = V::blendv(zero, resp - kk * pen - nu * ev2, contact);
      V Nn = V::blendv(zero, resp.abs(), contact);
      // (b) kinetic friction along the in-plane axial direction and the rolling direction
      V t0 = tan[I3(0, k, N)], t1 = tan[I3(1, k, N)];
      V inv = one / ((t0 * t0 + t1 * t1).sqrt() + eps);
      V a0 = inv * t0, a1 = inv * t1;
      V vax = ev0 * a0 + ev1 * a1;
      V va0 = vax * a0, va1 = vax * a1;
      V sgn = V::blendv(V::blendv(zero, one, vax > zero), V(T(-1)), vax < zero);
      V kmu = halfv * (muf * (one + sgn) + mub * (one - sgn));
      V slip_a = slip((va0 * va0 + va1 * va1).sqrt());
      V r0 = a1, r1 = zero - a0;  // rolling = axial x n
      V r = rad[k];
      V nr = zero - r;
      // spin = Q^T (ω x Q arm), arm = -n r
      V qa0 = Q[IQ(0, 2, k)] * nr, qa1 = Q[IQ(1, 2, k)] * nr, qa2 = Q[IQ(2, 2, k)] * nr;
      V om0 = w[I3(0, k, N)], om1 = w[I3(1, k, N)], om2 = w[I3(2, k, N)];
      V c0_ = om1 * qa2 - om2 * qa1, c1_ = om2 * qa0 - om0 * qa2, c2_ = om0 * qa1 - om1 * qa0;
      V sp0 = Q[IQ(0, 0, k)] * c0_ + Q[IQ(1, 0, k)] * c1_ + Q[IQ(2, 0, k)] * c2_;
      V sp1 = Q[IQ(0, 1, k)] * c0_ + Q[IQ(1, 1, k)] * c1_ + Q[IQ(2, 1, k)] * c2_;
      V vroll = (ev0 * r0 + ev1 * r1) + (sp0 * r0 + sp1 * r1);
      V vr0 = vroll * r0, vr1 = vroll * r1;
      V slip_r = slip((vr0 * vr0 + vr1 * vr1).sqrt());
      V u0 = vr0 + va0, u1 = vr1 + va1;
      V un0 = u0 + eps, un1 = u1 + eps;
      V unorm = (un0 * un0 + un1 * un1 + eps * eps).sqrt();
      u0 = u0 / unorm;
      u1 = u1 / unorm;
      V fa = (one - slip_a) * kmu * Nn * (u0 * a0 + u1 * a1);
      V fr = (one - slip_r) * mus * Nn * (u0 * r0 + u1 * r1);
      V fa0 = V::blendv(zero, zero - fa * a0, contact), fa1 = V::blendv(zero, zero - fa * a1, contact);
      V fr0 = V::blendv(zero, zero - fr * r0, contact), fr1 = V::blendv(zero, zero - fr * r1, contact);
      // element force F = total + f_axial + f_roll, spread half to each node below
      F[I3(0, k, N)] = fa0 + fr0;
      F[I3(1, k, N)] = fa1 + fr1;
      F[I3(2, k, N)] = total_z;
      // torque of the rolling friction: Q (arm x f_roll), arm x f_roll = (r fr1, -r fr0, 0)
      V cr0 = r * fr1, cr1 = nr * fr0;
      for (int i = 0; i < 3; ++i) text[I3(i, k, N)] = text[I3(i, k, N)] + (Q[IQ(i, 0, k)] * cr0 + Q[IQ(i, 1, k)] * cr1);
    }
    for (int c = 0; c < 3; ++c) {
      fext[I3(c, 0, K)] = fext[I3(c, 0, K)] + halfv * F[I3(c, 0, N)];
      for (int64_t k = 1; k < N; ++k)
        fext[I3(c, k, K)] = fext[I3(c, k, K)] + (halfv * F[I3(c, k - 1, N)] + halfv * F[I3(c, k, N)]);
      fext[I3(c, N, K)] = fext[I3(c, N, K)] + halfv * F[I3(c, N - 1, N)];
    }
  }

  // stepper.py `is_destroyed` on state 1: a mask of destroyed lanes
  V destroyed_now() const {
    const int64_t K = N + 1;
    const V eps(T(1e-14)), lo(T(p.dil_lo)), hi(T(p.dil_hi)), zero(T(0));
    V ok = zero == zero;  // all true
    for (int64_t k = 0; k < N; ++k) {
      V d0 = x1[I3(0, k + 1, K)] - x1[I3(0, k, K)], d1 = x1[I3(1, k + 1, K)] - x1[I3(1, k, K)],
        d2 = x1[I3(2, k + 1, K)] - x1[I3(2, k, K)];
      V e = ((d0 * d0 + d1 * d1 + d2 * d2).sqrt() + eps) / V(l0[k]);
      ok = ok & (e >= lo) & (e <= hi);  // NaN compares false
    }
    V total = zero;
    for (int64_t i = 0; i < 3 * K; ++i) total = total + v1[i];
    for (int64_t i = 0; i < 3 * N; ++i) total = total + w1[i];
    for (int64_t i = 0; i < 9 * N; ++i) total = total + Q1[i];
    ok = ok & ((total - total) == zero);  // finite: inf - inf and NaN are NaN
    return ok ^ (zero == zero);
  }

  // --- a group of up to L rods for all substeps ------------------------------------------------------------
  void group(int64_t b0, int cnt) {
    const int64_t K = N + 1;
    const int nc = p.controller == 1 ? 2 : (p.controller == 2 ? 4 : 0);
    const int np = p.controller == 0 ? 1 : 2;
    gather(x0, io.x, 3 * K, b0, cnt);
    gather(v0, io.v, 3 * K, b0, cnt);
    gather(Q0, io.Q, 9 * N, b0, cnt);
    gather(w0, io.w, 3 * N, b0, cnt);
    for (int i = 0; i < nc; ++i) gather(c0 + i * m, io.ctrl[i], m, b0, cnt);
    for (int i = 0; i < np; ++i) gather(pr + i * m, io.prep[i], m, b0, cnt);
    gather(tq, io.torque, m, b0, cnt);
    V tx, ty, act, sil, eff, wrk;
    gather(&tx, io.target, 1, b0, cnt);
    gather(&ty, static_cast<const T*>(io.target) + B, 1, b0, cnt);
    gather(&act, io.active, 1, b0, cnt);
    gather(&sil, io.silent, 1, b0, cnt);
    gather(&eff, io.effort, 1, b0, cnt);
    gather(&wrk, io.work, 1, b0, cnt);
    V destroyed = mask_of(io.destroyed, b0, cnt);
    V reached = mask_of(io.reached, b0, cnt);
    const V pad = V(T(cnt)) <= lane_index();  // lanes beyond the batch: kept frozen
    const V zero(T(0)), one(T(1)), r2(T(p.success_r2)), dtv(T(p.dt));
    const V all = zero == zero;
    const V hold = p.freeze_reached ? all : zero;  // reached lanes freeze only when the touch ends the episode
    const int64_t nstate = 6 * K + 12 * N;  // x, v, Q, w are contiguous in mem: x0 v0 Q0 w0
    for (int64_t step = 0; step < p.substeps; ++step) {
      V frozen = destroyed | (reached & hold) | pad;
      if (frozen.zero_mask() == 0) break;  // every lane frozen (a set mask is NaN, never == 0)
      controller_step();
      substep();
      V bad = destroyed_now() & (frozen ^ all);
      V hx = x1[I3(0, 0, K)] - tx, hy = x1[I3(1, 0, K)] - ty;
      V reach = (frozen ^ all) & (bad ^ all) & ((hx * hx + hy * hy) < r2);
      V keep = frozen | bad;
      // keep: the old state and controller state stay; else the new one becomes current
      for (int64_t i = 0; i < nstate; ++i) x0[i] = V::blendv(x1[i], x0[i], keep);
      for (int64_t i = 0; i < nc * m; ++i) c0[i] = V::blendv(c1[i], c0[i], keep);
      V live = (frozen ^ all) & one;
      V nz = zero, ab = zero, pw = zero;
      for (int64_t s = 0; s < m; ++s) {
        nz = nz + ((gam[s] == zero) & one);
        ab = ab + gam[s].abs();
        tq[s] = V::blendv(gam[s], tq[s], frozen);
        // the couple's power (forcing.py `segment_power`) in the state after this substep (x0 ... w0 above)
        const int64_t kf = s * p.n, kl = s * p.n + p.n - 1;
        V spin_f = Q0[IQ(0, 2, kf)] * w0[I3(0, kf, N)] + Q0[IQ(1, 2, kf)] * w0[I3(1, kf, N)] +
                   Q0[IQ(2, 2, kf)] * w0[I3(2, kf, N)];
        V spin_l = Q0[IQ(0, 2, kl)] * w0[I3(0, kl, N)] + Q0[IQ(1, 2, kl)] * w0[I3(1, kl, N)] +
                   Q0[IQ(2, 2, kl)] * w0[I3(2, kl, N)];
        pw = pw + (gam[s] * (spin_f - spin_l)).abs();
      }
      eff = eff + V::blendv(ab, zero, frozen);
      wrk = wrk + V::blendv(pw * dtv, zero, frozen);
      destroyed = destroyed | bad;
      reached = reached | reach;
      act = act + live;
      sil = sil + nz * live;
    }
    scatter(x0, io.x, 3 * K, b0, cnt);
    scatter(v0, io.v, 3 * K, b0, cnt);
    scatter(Q0, io.Q, 9 * N, b0, cnt);
    scatter(w0, io.w, 3 * N, b0, cnt);
    for (int i = 0; i < nc; ++i) scatter(c0 + i * m, io.ctrl[i], m, b0, cnt);
    scatter(tq, io.torque, m, b0, cnt);
    scatter(&act, io.active, 1, b0, cnt);
    scatter(&sil, io.silent, 1, b0, cnt);
    scatter(&eff, io.effort, 1, b0, cnt);
    scatter(&wrk, io.work, 1, b0, cnt);
    alignas(64) T fd[L], fr[L];
    (destroyed & one).store(fd);
    (reached & one).store(fr);
    for (int i = 0; i < cnt; ++i) {
      io.destroyed[b0 + i] = fd[i] != T(0);
      io.reached[b0 + i] = fr[i] != T(0);
    }
  }

  void run(int64_t b_lo, int64_t b_hi) {
    for (int64_t b0 = b_lo; b0 < b_hi; b0 += L) group(b0, int(std::min<int64_t>(L, b_hi - b0)));
  }
};

template <typename T>
int run(const Params* p, const Buffers* io, int64_t b_lo, int64_t b_hi) {
  if (p->N < 3 || p->m < 1 || p->n * p->m != p->N || b_lo < 0 || b_hi > p->B || b_lo > b_hi) return 1;
  Loop<T> loop(*p, *io);
  // the local buffer must be contiguous x0 v0 Q0 w0 | x1 v1 Q1 w1 for the state blend in `group`
  if (loop.v0 != loop.x0 + 3 * (p->N + 1) || loop.Q0 != loop.v0 + 3 * (p->N + 1) || loop.w0 != loop.Q0 + 9 * p->N ||
      loop.x1 != loop.w0 + 3 * p->N)
    return 2;
  loop.run(b_lo, b_hi);
  return 0;
}

}  // namespace

extern "C" {
int spikingsoft_loop_f32(const Params* p, const Buffers* io, int64_t b_lo, int64_t b_hi) {
  return run<float>(p, io, b_lo, b_hi);
}
int spikingsoft_loop_f64(const Params* p, const Buffers* io, int64_t b_lo, int64_t b_hi) {
  return run<double>(p, io, b_lo, b_hi);
}
int spikingsoft_lanes_f32() { return at::vec::Vectorized<float>::size(); }
}
