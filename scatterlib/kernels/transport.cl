/* scatterlib transport kernel (OpenCL C 1.2, double precision).
 *
 * The mirror image of the numba tracer: scatterlib/rng.py, phase.py, frame.py and
 * tracer_numba.py, function for function, under the same names and in the same order
 * (table: docs/opencl.md, "Function table"; the one list of mirrored names is
 * scatterlib/mirror.py, and tests/unit/test_mirror.py fails when a name is missing on either
 * side). Where numba returns the advanced random state, `state, x = f(state, gamma, ...)`,
 * the twin takes `ulong *state`; results that numba returns as a tuple come back through
 * pointers. Expressions are written in the same order as the numba code and contraction
 * into fused multiply-adds is off, so a photon's path is the numba path to the last bit
 * except where log/acos/atan2 differ by an ulp between the two math libraries.
 *
 * Code that only the OpenCL side has (build settings, parameters, fixed-point tallies, the
 * kernel entry points) sits between two fence lines, an opening "==== OPENCL ONLY >>>" and a
 * closing "==== <<< OPENCL ONLY", as MCX-CL's mcx_core.cl keeps its API-specific code
 * apart, so that everything outside them reads as the numba code does; single OpenCL-only
 * statements inside a mirrored function (the overflow bound) end in "OpenCL only: ...".
 *
 * The host prepends:
 *   - the index constants of scatterlib/kernel_params.py (opencl_defines()): P_*, I_*, T_*,
 *     SC_*, SCENE_*, PATH_*, NSC, NTAL;
 *   - FIXED_SCALE (tally units per unit weight), PH_BOUND, PH_EVENTS, PH_LEN (layout of the
 *     per-photon record), RECORD_PATH (0 in production; > 0 records the first collisions of
 *     each photon, as the numba tracer's `path` argument does), optionally FREE_PATH_LOG.
 *
 * Tallies are int64 fixed point, added atomically (cl_khr_int64_base_atomics) into one tally
 * or, where the host chooses private tallies, plainly into each work-item's own copy: integer
 * addition is associative, so the sums do not depend on the work-group size, the copies or
 * the order in which work-items run. The kernels `sum_copies`, `fold` and `fold_orders` add
 * each launch's integer sums to the batch's float64 sums, element by element in launch
 * order (also deterministic); with the order tallies on, `fold_orders` forms the totals
 * (total_add). Per-photon scalars
 * go to a per-photon record that the kernel `reduce_photons` sums in photon order. Work-items
 * loop over photons (persistent threads): work-item k of a launch of
 * G work-items traces photons first + k, first + k + G, ...
 */

/* ============================ OPENCL ONLY >>> build settings ============================ */
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL FP_CONTRACT OFF

#ifndef RECORD_PATH
#define RECORD_PATH 0
#endif
/* FREE_PATH_LOG: the host defines it as __builtin_log on PoCL's CPU device, where that is
 * the C library's log (the one numba calls), about 4x faster there than PoCL's own log. */
#ifndef FREE_PATH_LOG
#define FREE_PATH_LOG log
#endif
/* On x86 with clang (PoCL's CPU device), OpenCL's sqrt, rint, fmin, fmax and copysign are
 * out-of-line library calls (every call spills the live floating-point registers); clang's
 * builtins are the instructions (vsqrtsd, vroundsd, vminsd/vmaxsd with the NaN fix-up,
 * sign-bit logic) with the same results. Other compilers get the OpenCL built-ins. MIN,
 * MAX and ABS of integers (PoCL calls out of line for min, max and abs too) are numba's
 * min(a, b), max(a, b) (the first argument unless the second is smaller, larger) and abs. */
#if defined(__x86_64__) && defined(__clang__)
#define SQRT __builtin_sqrt
#define RINT __builtin_rint
#define FMIN __builtin_fmin
#define FMAX __builtin_fmax
#define COPYSIGN __builtin_copysign
#else
#define SQRT sqrt
#define RINT rint
#define FMIN fmin
#define FMAX fmax
#define COPYSIGN copysign
#endif
/* atom_add is an out-of-line call on PoCL too; clang's __atomic_fetch_add is the one
 * instruction (lock add). Relaxed order suffices: only the final sums are read, after the
 * launch. */
#if defined(__x86_64__) && defined(__clang__)
#define ATOMIC_ADD(p, v) __atomic_fetch_add(p, v, __ATOMIC_RELAXED)
#else
#define ATOMIC_ADD(p, v) atom_add(p, v)
#endif
#define MIN(a, b) ((b) < (a) ? (b) : (a))
#define MAX(a, b) ((b) > (a) ? (b) : (a))
#define ABS(a) ((a) < 0 ? -(a) : (a))
/* On x86 CPUs, clang's SLP vectoriser packs the two independent draws of random_azimuth
 * into one vector 64-bit multiply chain (vpmullq, 15 cycles latency against 3 for a scalar
 * imul), which made the whole kernel 18 % slower on PoCL. An empty asm that makes the second
 * draw appear to depend on the first keeps them scalar; it changes no value. */
#if defined(__x86_64__) && defined(__clang__)
#define SERIAL_AFTER(v, dep) __asm__("" : "+r"(v) : "r"(dep))
#else
#define SERIAL_AFTER(v, dep)
#endif

/* INLINE: PoCL's clang left scatter() and trace_photon() as calls, which cost 5-9 % of the
 * collision rate (the direction and the random state then go through memory); forced
 * inlining gives the code of one monolithic loop. score_collision, direction_bin and
 * score_track stay plain `inline` (the compiler keeps them out of line, as it always did). */
#if defined(__clang__)
#define INLINE inline __attribute__((always_inline))
#else
#define INLINE inline
#endif

#define GOLDEN 0x9E3779B97F4A7C15UL
#define INV53 (1.0 / 9007199254740992.0)
#define TWO_PI (2.0 * M_PI)

/* The numba side reads par[P_*] and ipar[I_*]; here they are copied once per work-item
 * into private memory, under the lower-case names of the P_* and I_* constants. */
typedef struct {
    double g, alb, cut2, rthr, rsurv, max1, zmin, d1, d2, dth, dph, phi0;
    int scene, n1, n2, nth, nph, analog, track, unc, orders, split;
    int own_tally; /* the work-item owns its copy of the tally: plain adds, no atomics */
    long n_space; /* rows of the spatial tally are n_space apart (numba: a 2-d array) */
    long n_rad;   /* blocks of the radiance tally are n_rad apart */
} Params;

/* A flight of the track-length estimator, numba's `flight` tuple (same order). */
typedef struct {
    double x, y, z, ux, uy, uz, free_path;
    int space_index, space_index_end;
    double weight;
    long scatterings;
} Flight;

INLINE Params load_params(__global const double *par, __global const long *ipar)
{
    Params P;
    P.g = par[P_G];
    P.alb = par[P_ALB];
    P.cut2 = par[P_CUT2];
    P.rthr = par[P_RTHR];
    P.rsurv = par[P_RSURV];
    P.max1 = par[P_MAX1];
    P.zmin = par[P_ZMIN];
    P.d1 = par[P_D1];
    P.d2 = par[P_D2];
    P.dth = par[P_DTH];
    P.dph = par[P_DPH];
    P.phi0 = par[P_PHI0];
    P.scene = (int)ipar[I_SCENE];
    P.n1 = (int)ipar[I_N1];
    P.n2 = (int)ipar[I_N2];
    P.nth = (int)ipar[I_NTH];
    P.nph = (int)ipar[I_NPH];
    P.analog = ipar[I_ANALOG] != 0;
    P.track = ipar[I_TRACK] != 0;
    P.unc = ipar[I_UNC] != 0;
    P.orders = ipar[I_ORDERS] != 0;
    P.split = (int)ipar[I_SPLIT];
    P.own_tally = 0; /* set by the kernel transport */
    P.n_space = (long)P.n1 * P.n2;
    P.n_rad = P.n_space * (P.nth * P.nph);
    return P;
}

/* Fixed-point tallies: where numba writes `tally[row, i] += v`, the twin calls
 * fixed_point_add(tally + row * n_space + i, v, P), which adds round(v * FIXED_SCALE) to an
 * int64 bin (round to nearest; zeros cost nothing): with atom_add into the launch's one
 * shared tally, or with a plain add when the work-item owns its copy (P->own_tally; the
 * host's choice, "Private tallies" in docs/opencl.md; fold sums the copies). Overflow
 * bound: every value added to any bin of any row (totals, uncollided, once and multiply
 * scattered, fluence by order, each radiance block) is one of a photon's contributions w
 * (collision; |w u.e| <= w for the irradiance rows) or w x length (track), and a bin gets
 * each contribution at most once, so the photon's sum of them (PH_BOUND, reduce_photons)
 * bounds every bin of every row, a copy's or the sum of the copies, and a total formed by
 * the fold (total_add) as well. */
inline void fixed_point_add(__global long *bin, double value, const Params *P)
{
    long q = (long)RINT(value * FIXED_SCALE);
    if (q != 0) {
        if (P->own_tally)
            *bin += q;
        else
            ATOMIC_ADD((volatile __global long *)bin, q);
    }
}

/* The add into a bin of the totals (rows T_FLUENCE, T_IRR1, T_IRR2 and radiance block 0).
 * With the order tallies on, scattered light (order_row >= 0) goes to its order's row only,
 * and the fold forms each total as its own row (the light that has not scattered) + single +
 * multiple (kernel fold_orders): the same integer sum of the same rounded contributions as
 * adding each one to the total as well (integer addition is exact and associative), one
 * atomic add fewer per scored value. */
inline void total_add(__global long *bin, double value, int order_row, const Params *P)
{
    if (order_row < 0)
        fixed_point_add(bin, value, P);
}
/* ============================ <<< OPENCL ONLY ============================ */

/* ---------------- random streams (scatterlib/rng.py) ---------------- */

INLINE ulong mix64(ulong z)
{
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9UL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBUL;
    return z ^ (z >> 31);
}

INLINE ulong mix_gamma(ulong z)
{
    z = (z ^ (z >> 33)) * 0xFF51AFD7ED558CCDUL;
    z = (z ^ (z >> 33)) * 0xC4CEB9FE1A85EC53UL;
    return (z ^ (z >> 33)) | 1UL;
}

/* The (state, gamma) of photon number `photon` of the run with `key`. */
INLINE void photon_stream(ulong key, ulong photon, ulong *state, ulong *gamma)
{
    ulong base = key + photon * GOLDEN;
    *state = mix64(base);
    *gamma = mix_gamma(base + GOLDEN);
}

/* Uniform double in the open interval (0, 1); advances the stream. */
INLINE double next_uniform(ulong *state, ulong gamma)
{
    *state += gamma;
    ulong x = mix64(*state);
    return ((double)(x >> 11) + 0.5) * INV53;
}

/* ---------------- Henyey-Greenstein sampler (scatterlib/phase.py) ---------------- */

/* (1 - mu, 1 + mu) of a Henyey-Greenstein cosine from a uniform xi (cancellation-free). */
INLINE void hg_sample(double xi, double g, double *one_minus_mu, double *one_plus_mu)
{
    double d = (1.0 - g) * (1.0 - xi) + (1.0 + g) * xi;
    double inv_d2 = 1.0 / (d * d);
    *one_minus_mu = 2.0 * (1.0 - g) * (1.0 - g) * (1.0 - xi) * ((1.0 + g) * xi + (1.0 - xi)) * inv_d2;
    *one_plus_mu = 2.0 * (1.0 + g) * (1.0 + g) * xi * ((1.0 - g) * (1.0 - xi) + xi) * inv_d2;
}

/* (cos theta, sin theta) of a sampled HG deflection, each from its accurate side. */
INLINE void hg_cos_sin(double xi, double g, double *cos_t, double *sin_t)
{
    double omm, opm;
    hg_sample(xi, g, &omm, &opm);
    *cos_t = omm < opm ? 1.0 - omm : opm - 1.0;
    *sin_t = SQRT(omm * opm);
}

/* ---------------- azimuth and rotation (scatterlib/frame.py) ---------------- */

/* (cos phi, sin phi) of a uniform azimuth from a point uniform in the unit disk. */
INLINE void random_azimuth(ulong *state, ulong gamma, double *cos_p, double *sin_p)
{
    for (;;) {
        /* a = next_uniform(state, gamma); b = next_uniform(state, gamma), written out so
         * that SERIAL_AFTER can hold the second draw back (OpenCL only: speed, see above) */
        ulong s1 = *state + gamma;
        ulong x1 = mix64(s1);
        ulong s2 = s1 + gamma;
        SERIAL_AFTER(s2, x1);
        *state = s2;
        double a = ((double)(x1 >> 11) + 0.5) * INV53;
        double b = ((double)(mix64(s2) >> 11) + 0.5) * INV53;
        a = 2.0 * a - 1.0;
        b = 2.0 * b - 1.0;
        double q = a * a + b * b;
        if (q < 1.0) {
            *cos_p = (a * a - b * b) / q;
            *sin_p = 2.0 * a * b / q;
            return;
        }
    }
}

/* Turn unit vector u by polar angle (cos_t, sin_t) and azimuth (cos_p, sin_p) about itself. */
INLINE void rotate(double *ux, double *uy, double *uz,
                   double cos_t, double sin_t, double cos_p, double sin_p)
{
    double x = *ux, y = *uy, z = *uz;
    double sign = COPYSIGN(1.0, z);
    double a = -1.0 / (sign + z);
    double b = x * y * a;
    double t1x = 1.0 + sign * x * x * a, t1y = sign * b, t1z = -sign * x;
    double t2x = b, t2y = sign + y * y * a, t2z = -y;
    double cp = cos_p * sin_t;
    double sp = sin_p * sin_t;
    double vx = cp * t1x + sp * t2x + cos_t * x;
    double vy = cp * t1y + sp * t2y + cos_t * y;
    double vz = cp * t1z + sp * t2z + cos_t * z;
    double inv = 1.0 / SQRT(vx * vx + vy * vy + vz * vz);
    *ux = vx * inv;
    *uy = vy * inv;
    *uz = vz * inv;
}

/* ---------------- the tracer (scatterlib/tracer_numba.py) ---------------- */

/* Flat spatial bin of a position (-1 outside the grid); *radius = rho (pencil; 0 outside
 * the grid) or r (point). */
INLINE int space_bin(double x, double y, double z, const Params *P, double *radius)
{
    if (P->scene == SCENE_PENCIL) {
        double zz = z - P->zmin;
        double rho2 = x * x + y * y;
        *radius = 0.0;
        if (zz < 0.0 || rho2 >= P->max1 * P->max1)
            return -1;
        double fz = zz / P->d2;
        if (fz >= (double)P->n2) /* OpenCL only: (int) of a huge double is undefined */
            return -1;
        int iz = (int)fz;
        if (iz >= P->n2)
            return -1;
        double rho = SQRT(rho2);
        int ir = (int)(rho / P->d1);
        if (ir >= P->n1)
            ir = P->n1 - 1;
        *radius = rho;
        return ir * P->n2 + iz;
    }
    double r = SQRT(x * x + y * y + z * z);
    *radius = r;
    if (r >= P->max1)
        return -1;
    int ir = (int)(r / P->d1);
    if (ir >= P->n1)
        ir = P->n1 - 1;
    return ir;
}

/* Flat (theta, phi) bin of a direction; phi measured from the local radial direction,
 * counted from the first phi edge P_PHI0 (0 legacy, -dphi/2 centred; x - 0.0 is x). */
inline int direction_bin(double x, double y, double rho, double ux, double uy, double uz,
                         const Params *P)
{
    int it = (int)(acos(FMIN(1.0, FMAX(-1.0, uz))) / P->dth);
    if (it >= P->nth)
        it = P->nth - 1;
    double phi = 0.0 - P->phi0;
    if (rho > 0.0) {
        phi = atan2((uy * x - ux * y) / rho, (ux * x + uy * y) / rho) - P->phi0;
        if (phi < 0.0)
            phi += TWO_PI;
    }
    int ip = (int)(phi / P->dph);
    if (ip >= P->nph)
        ip = P->nph - 1;
    return it * P->nph + ip;
}

/* Rows of light that has scattered `scatterings` times: *order_row, the first of the spatial
 * rows of its order (T_SINGLE or T_MULTIPLE; -1 when uncollided or with the order tallies
 * off), and *split_row, its row of the fluence by order (T_ORDER + min(n, K) - 1 for
 * order_split K; -1 when uncollided or off). */
INLINE void order_rows(long scatterings, const Params *P, int *order_row, int *split_row)
{
    *order_row = -1;
    if (P->orders != 0 && scatterings > 0)
        *order_row = scatterings == 1 ? T_SINGLE : T_MULTIPLE;
    *split_row = -1;
    if (P->split > 0 && scatterings > 0)
        *split_row = T_ORDER + (int)MIN(scatterings, (long)P->split) - 1;
}

/* Collision estimator (sigma_t = 1): add the weight arriving at a collision to fluence,
 * weight u.n to irradiance and weight to the radiance bin of the incoming direction; the
 * same to the rows of the light's scattering order (`scatterings` before this collision:
 * 0 uncollided, 1 once scattered, ...). */
inline void score_collision(double x, double y, double z, double ux, double uy, double uz,
                            double weight, long scatterings, int space_index, double rho,
                            const Params *P, __global long *spatial_tally,
                            __global long *radiance_tally)
{
    const long ns = P->n_space;
    int pencil = P->scene == SCENE_PENCIL;
    int order_row, split_row;
    order_rows(scatterings, P, &order_row, &split_row);
    if (P->track == 0) {
        total_add(spatial_tally + T_FLUENCE * ns + space_index, weight, order_row, P);
        if (scatterings == 0)
            fixed_point_add(spatial_tally + T_UNCOLLIDED * ns + space_index, weight, P);
        if (order_row >= 0)
            fixed_point_add(spatial_tally + (order_row + T_FLUENCE) * ns + space_index, weight,
                            P);
        if (split_row >= 0)
            fixed_point_add(spatial_tally + split_row * ns + space_index, weight, P);
    }
    if (pencil) {
        if (rho > 0.0) {
            double e_rho = weight * (ux * x + uy * y) / rho;
            total_add(spatial_tally + T_IRR1 * ns + space_index, e_rho, order_row, P);
            if (order_row >= 0)
                fixed_point_add(spatial_tally + (order_row + T_IRR1) * ns + space_index, e_rho,
                                P);
        }
        total_add(spatial_tally + T_IRR2 * ns + space_index, weight * uz, order_row, P);
        if (order_row >= 0)
            fixed_point_add(spatial_tally + (order_row + T_IRR2) * ns + space_index,
                            weight * uz, P);
        if (scatterings > 0 || P->unc != 0) {
            int direction_index = direction_bin(x, y, rho, ux, uy, uz, P);
            long bin_index = (long)space_index * (P->nth * P->nph) + direction_index;
            total_add(radiance_tally + bin_index, weight, order_row, P);
            if (order_row >= 0) {
                long block = scatterings == 1 ? R_SINGLE : R_MULTIPLE;
                long n_rad = P->n_rad;
                fixed_point_add(radiance_tally + block * n_rad + bin_index, weight, P);
            }
        }
    } else {
        double e_r = weight * (ux * x + uy * y + uz * z) / rho;
        total_add(spatial_tally + T_IRR1 * ns + space_index, e_r, order_row, P);
        if (order_row >= 0)
            fixed_point_add(spatial_tally + (order_row + T_IRR1) * ns + space_index, e_r,
                            P);
    }
}

/* Radial bin of a distance from the axis (pencil) or the origin (point), as space_bin bins
 * it; n1 outside the grid. */
INLINE int radial_bin(double radius, const Params *P)
{
    if (radius >= P->max1)
        return P->n1;
    return MIN((int)(radius / P->d1), P->n1 - 1);
}

/* z slab of a height (pencil), as space_bin bins it; -1 below the grid, n2 above it. */
INLINE int z_bin(double z, const Params *P)
{
    double zz = (z - P->zmin) / P->d2;
    if (zz < 0.0)
        return -1;
    if (zz >= (double)P->n2)
        return P->n2;
    return (int)zz;
}

/* Track-length estimator, one piece of a flight inside one bin: add weight x length to the
 * fluence, to the uncollided fluence before the first scattering and to the rows of the
 * flight's scattering order (order_row, split_row from order_rows; -1: none). */
INLINE void score_segment(int space_index, double length, double weight, long scatterings,
                          int order_row, int split_row, const Params *P,
                          __global long *spatial_tally)
{
    const long ns = P->n_space;
    total_add(spatial_tally + T_FLUENCE * ns + space_index, weight * length, order_row, P);
    if (scatterings == 0)
        fixed_point_add(spatial_tally + T_UNCOLLIDED * ns + space_index, weight * length,
                        P);
    if (order_row >= 0)
        fixed_point_add(spatial_tally + (order_row + T_FLUENCE) * ns + space_index,
                        weight * length, P);
    if (split_row >= 0)
        fixed_point_add(spatial_tally + split_row * ns + space_index, weight * length, P);
}

/* Track-length estimator of the piece [t0, t1] of a flight that stays in z slab iz (the
 * point scene: its one slab), its ends in radial bins ir0 and ir1 (n1: outside): radial
 * bin b holds L_{b+1} - L_b, L_k the piece's length inside the surface of radius k d1,
 * walked from the outside in (see the numba docstring). OpenCL only: returns the length
 * scored (the overflow bound). */
INLINE double score_radial(double t0, double t1, int ir0, int ir1, int iz, double tc,
                           double h2, double inv_a, double weight, long scatterings,
                           int order_row, int split_row, const Params *P,
                           __global long *spatial_tally)
{
    const int n1 = P->n1;
    const int n2 = P->n2;
    const double d1 = P->d1;
    int inner = MIN(ir0, ir1);
    int outer = MAX(ir0, ir1);
    int passes = t0 < tc && tc < t1; /* the closest approach lies on the piece */
    /* Start: the outer end's bin (or the grid's outer surface) */
    int b = outer;
    double l_hi = t1 - t0; /* L_{b+1}: the whole piece lies inside surface b + 1 */
    if (outer >= n1) {
        double r_k = n1 * d1;
        if (!(inner < n1 || (passes && r_k * r_k > h2)))
            return 0.0;
        double s = SQRT(FMAX((r_k * r_k - h2) * inv_a, 0.0));
        l_hi = FMAX(FMIN(tc + s, t1) - FMAX(tc - s, t0), 0.0);
        b = n1 - 1;
    }
    double scored = l_hi; /* OpenCL only: overflow bound */
    /* Inward: bin b holds L_{b+1} - L_b while the piece reaches inside surface b */
    while (b > 0) {
        double r_k = b * d1;
        if (!(b > inner || (passes && r_k * r_k > h2)))
            break;
        double s = SQRT(FMAX((r_k * r_k - h2) * inv_a, 0.0));
        double l_lo = FMIN(FMAX(FMIN(tc + s, t1) - FMAX(tc - s, t0), 0.0), l_hi);
        score_segment(b * n2 + iz, l_hi - l_lo, weight, scatterings, order_row, split_row, P,
                      spatial_tally);
        l_hi = l_lo;
        b -= 1;
    }
    /* The innermost bin reached holds the rest */
    score_segment(b * n2 + iz, l_hi, weight, scatterings, order_row, split_row, P,
                  spatial_tally);
    return scored;
}

/* Track-length estimator of fluence: add weight x (length of the flight inside each bin).
 * The flight (numba: a tuple) starts at (x, y, z) and ends free_path further along u, its
 * ends in spatial bins space_index and space_index_end; the pencil's flight crosses the z
 * planes in order, each piece between two of them (the point scene: the whole flight)
 * scored by score_radial. OpenCL only: returns the sum of weight x length it scored (the
 * overflow bound). */
INLINE double score_track(const Flight *flight, const Params *P,
                          __global long *spatial_tally)
{
    double x = flight->x, y = flight->y, z = flight->z;
    double ux = flight->ux, uy = flight->uy, uz = flight->uz;
    double free_path = flight->free_path, weight = flight->weight;
    int space_index = flight->space_index, space_index_end = flight->space_index_end;
    long scatterings = flight->scatterings;
    int order_row, split_row;
    order_rows(scatterings, P, &order_row, &split_row);
    int pencil = P->scene == SCENE_PENCIL;
    const int n1 = P->n1;
    const int n2 = P->n2;
    double a, bh, c0;
    int iz = 0, iz_end = 0;
    /* The flight's quadratic: closest approach tc to the axis or origin, h2 there */
    if (pencil) {
        iz = z_bin(z, P);
        iz_end = z_bin(z + free_path * uz, P);
        if ((iz < 0 && iz_end < 0) || (iz >= n2 && iz_end >= n2))
            return 0.0;
        a = ux * ux + uy * uy;
        bh = x * ux + y * uy;
        c0 = x * x + y * y;
    } else {
        a = 1.0;
        bh = x * ux + y * uy + z * uz;
        c0 = x * x + y * y + z * z;
    }
    double tc = 0.0;
    double h2 = c0;
    double inv_a = 1.0;
    if (a > 0.0) {
        if (pencil)
            inv_a = 1.0 / a;
        tc = -bh * inv_a;
        h2 = FMAX(c0 + bh * tc, 0.0);
    }
    if (!pencil) { /* one slab: the whole flight, radial bins from the spatial bins */
        int ir = space_index >= 0 ? space_index : n1;
        int ir_end = space_index_end >= 0 ? space_index_end : n1;
        return weight * score_radial(0.0, free_path, ir, ir_end, 0, tc, h2, inv_a, weight,
                                     scatterings, order_row, split_row, P, spatial_tally);
    }
    /* Pencil: the pieces between the z planes the flight crosses, in order */
    double scored = 0.0; /* OpenCL only: overflow bound */
    int ir = radial_bin(SQRT(c0), P);
    int step = iz_end > iz ? 1 : -1;
    double t0 = 0.0;
    const int n_pieces = ABS(iz_end - iz) + 1; /* iz moves in the loop */
    for (int j = 0; j < n_pieces; j++) {
        double t1;
        if (iz != iz_end) { /* the piece ends on the next plane */
            int k = step > 0 ? iz + 1 : iz;
            t1 = FMIN(FMAX((P->zmin + k * P->d2 - z) / uz, t0), free_path);
        } else { /* the last piece ends with the flight */
            t1 = free_path;
        }
        double x1 = x + t1 * ux;
        double y1 = y + t1 * uy;
        int ir1 = radial_bin(SQRT(x1 * x1 + y1 * y1), P);
        if (0 <= iz && iz < n2)
            scored += weight * score_radial(t0, t1, ir, ir1, iz, tc, h2, inv_a, weight,
                                            scatterings, order_row, split_row, P,
                                            spatial_tally);
        t0 = t1;
        ir = ir1;
        iz += step;
    }
    return scored;
}

/* Weight absorbed at a collision: analog absorption takes all the weight with probability
 * 1 - albedo (one draw); implicit capture takes (1 - albedo) x weight. */
INLINE double absorbed_weight(ulong *state, ulong gamma, double weight, int analog,
                              double albedo)
{
    if (analog) {
        double xi = next_uniform(state, gamma);
        return xi >= albedo ? weight : 0.0;
    }
    return (1.0 - albedo) * weight;
}

/* Below the threshold a photon survives with probability p_surv and weight w / p_surv, else
 * its weight becomes 0 (unbiased); returns the new weight. Weight 0 (albedo 0) stays 0. */
INLINE double russian_roulette(ulong *state, ulong gamma, double weight, const Params *P)
{
    if (weight < P->rthr && weight > 0.0) {
        double xi = next_uniform(state, gamma);
        weight = xi < P->rsurv ? weight / P->rsurv : 0.0;
    }
    return weight;
}

/* Direction of a new photon: +z for the pencil beam, isotropic for the point source. */
INLINE void source_direction(ulong *state, ulong gamma, int pencil,
                             double *ux, double *uy, double *uz)
{
    if (pencil) {
        *ux = 0.0;
        *uy = 0.0;
        *uz = 1.0;
        return;
    }
    double xi = next_uniform(state, gamma);
    double z = 2.0 * xi - 1.0;
    double cos_p, sin_p;
    random_azimuth(state, gamma, &cos_p, &sin_p);
    double s = SQRT((1.0 - z) * (1.0 + z));
    *ux = s * cos_p;
    *uy = s * sin_p;
    *uz = z;
}

/* Direction after a scattering: HG polar angle, uniform azimuth, rotation. */
INLINE void scatter(ulong *state, ulong gamma, double *ux, double *uy, double *uz, double g)
{
    double xi = next_uniform(state, gamma);
    double cos_t, sin_t;
    hg_cos_sin(xi, g, &cos_t, &sin_t);
    double cos_p, sin_p;
    random_azimuth(state, gamma, &cos_p, &sin_p);
    rotate(ux, uy, uz, cos_t, sin_t, cos_p, sin_p);
}

/* Write collision number `events` (from 1) into row events - 1 of `path` (RECORD_PATH rows;
 * later ones are dropped): position, incoming direction and weight, spatial bin, direction
 * bin (pencil inside the grid; else -1). Called only when RECORD_PATH > 0. */
INLINE void record_collision(__global double *path, long events, double x, double y,
                             double z, double ux, double uy, double uz, double weight,
                             int space_index, double rho, const Params *P)
{
    if (events > RECORD_PATH)
        return;
    __global double *row = path + (events - 1) * PATH_LEN;
    row[PATH_X] = x;
    row[PATH_Y] = y;
    row[PATH_Z] = z;
    row[PATH_UX] = ux;
    row[PATH_UY] = uy;
    row[PATH_UZ] = uz;
    row[PATH_W] = weight;
    row[PATH_SPACE] = (double)space_index;
    int direction_index = -1;
    if (P->scene == SCENE_PENCIL && space_index >= 0)
        direction_index = direction_bin(x, y, rho, ux, uy, uz, P);
    row[PATH_DIRECTION] = (double)direction_index;
}

/* Follow one photon to absorption, roulette or escape, scoring into the tallies. Writes the
 * photon's scalars (SC_*; OpenCL only: and its overflow bound, PH_BOUND) into
 * photon_scalars and returns its number of collisions. */
INLINE long trace_photon(ulong key, ulong photon, const Params *P,
                         __global long *spatial_tally, __global long *radiance_tally,
                         __global double *photon_scalars, __global double *path)
{
    /* Start the photon: its own random stream, at the origin, source direction */
    ulong state, gamma;
    photon_stream(key, photon, &state, &gamma);
    const double g = P->g;
    const double albedo = P->alb;
    const int analog = P->analog;
    const int track = P->track;
    double x = 0.0, y = 0.0, z = 0.0, ux, uy, uz;
    source_direction(&state, gamma, P->scene == SCENE_PENCIL, &ux, &uy, &uz);
    double radius;
    int space_index = space_bin(x, y, z, P, &radius);
    double weight = 1.0;
    long scatterings = 0;
    double a_abs = 0.0, a_esc = 0.0, a_out = 0.0, a_z = 0.0, a_z2 = 0.0;
    double a_rho2 = 0.0, a_r2 = 0.0, a_nscat = 0.0;
    double bound = 0.0; /* OpenCL only: overflow bound */
    long events = 0;
    /* The track-length estimator scores each flight one step later, once its ends and bins
     * are long computed: its branches then resolve off the photon's chain of dependent
     * steps (scored at once, it cost 1.5x the time; docs/opencl.md, "Speed") */
    Flight flight = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, space_index, space_index, 0.0, 0};
    int flight_pending = 0;
    for (;;) {
        /* Sample the free path: d = -ln(xi), exponential in mean free paths (sigma_t = 1) */
        double free_path = -FREE_PATH_LOG(next_uniform(&state, gamma));
        /* Track-length estimator: score the previous flight */
        if (flight_pending)
            bound += score_track(&flight, P, spatial_tally);
        /* Move to the next collision, find its spatial bin; the flight made */
        double x0 = x, y0 = y, z0 = z;
        int space_index0 = space_index;
        x += free_path * ux;
        y += free_path * uy;
        z += free_path * uz;
        space_index = space_bin(x, y, z, P, &radius);
        flight = (Flight){x0, y0, z0, ux, uy, uz, free_path, space_index0, space_index,
                          weight, scatterings};
        flight_pending = track;
        /* Escape test at the cut-off sphere */
        double r2 = x * x + y * y + z * z;
        if (r2 >= P->cut2) {
            a_esc += weight;
            break;
        }
        events++;
        /* Collision: record it (tests only: RECORD_PATH is 0 otherwise) */
#if RECORD_PATH > 0
        record_collision(path, events, x, y, z, ux, uy, uz, weight, space_index, radius, P);
#endif
        /* Collision estimator: score the weight arriving at the collision */
        if (space_index >= 0) {
            score_collision(x, y, z, ux, uy, uz, weight, scatterings, space_index, radius, P,
                            spatial_tally, radiance_tally);
            bound += weight; /* OpenCL only: overflow bound */
        }
        /* Absorption: analog (all or nothing) or implicit capture; score its moments */
        double absorbed = absorbed_weight(&state, gamma, weight, analog, albedo);
        if (absorbed > 0.0) {
            a_abs += absorbed;
            if (space_index < 0)
                a_out += absorbed;
            a_z += absorbed * z;
            a_z2 += absorbed * z * z;
            a_rho2 += absorbed * (x * x + y * y);
            a_r2 += absorbed * r2;
            a_nscat += absorbed * (double)scatterings;
            if (analog)
                break;
            weight -= absorbed;
        }
        /* Russian roulette below the weight threshold (ends the photon at weight 0) */
        weight = russian_roulette(&state, gamma, weight, P);
        if (weight <= 0.0)
            break;
        /* Scatter: sample the HG deflection and a uniform azimuth, rotate the direction */
        scatter(&state, gamma, &ux, &uy, &uz, g);
        scatterings++;
    }
    /* Track-length estimator: score the last flight */
    if (flight_pending)
        bound += score_track(&flight, P, spatial_tally);
    /* The photon's scalars */
    photon_scalars[SC_ABS] = a_abs;
    photon_scalars[SC_ESC] = a_esc;
    photon_scalars[SC_OUT] = a_out;
    photon_scalars[SC_Z] = a_z;
    photon_scalars[SC_Z2] = a_z2;
    photon_scalars[SC_RHO2] = a_rho2;
    photon_scalars[SC_R2] = a_r2;
    photon_scalars[SC_NSCAT] = a_nscat;
    photon_scalars[PH_BOUND] = bound; /* OpenCL only: overflow bound */
    return events;
}

/* ============================ OPENCL ONLY >>> kernel entry points ============================ */

/* Trace photons first_photon .. first_photon + n_photons - 1 (numba: trace_batches). Photon
 * i of the launch writes its scalars, overflow bound and collisions to photon_records[i]
 * (PH_LEN doubles) and, when RECORD_PATH > 0, its first collisions to paths[i]
 * (RECORD_PATH x PATH_LEN doubles). A tally holds the NTAL + order_split spatial rows, then
 * the radiance blocks (all scattered light; with orders on, once and multiply scattered).
 * copy_stride 0: fixed_tally is the one tally of all work-items (atomic adds); > 0: work-item
 * k owns the tally at fixed_tally + k * copy_stride (plain adds; global size copies). */
__kernel void transport(ulong key, long first_photon, long n_photons,
                        __global const double *par, __global const long *ipar,
                        __global long *fixed_tally, __global double *photon_records,
                        __global double *paths, long copy_stride)
{
    Params P = load_params(par, ipar);
    P.own_tally = copy_stride > 0;
    __global long *spatial_tally = fixed_tally + get_global_id(0) * copy_stride;
    __global long *radiance_tally = spatial_tally + (NTAL + P.split) * P.n_space;
    for (long i = get_global_id(0); i < n_photons; i += get_global_size(0)) {
        __global double *photon_scalars = photon_records + i * PH_LEN;
        long events = trace_photon(key, (ulong)(first_photon + i), &P, spatial_tally,
                                   radiance_tally, photon_scalars,
                                   paths + i * (RECORD_PATH * PATH_LEN));
        photon_scalars[PH_EVENTS] = (double)events;
    }
}

/* Tests: the track-length estimator of given flights, by one work-item in their order
 * (numba: score_track called on each). flights: n_flights rows of 11 doubles, the fields of
 * Flight in order (the bins and the scatterings as whole numbers). */
__kernel void score_flights(__global const double *par, __global const long *ipar,
                            __global const double *flights, long n_flights,
                            __global long *fixed_tally)
{
    if (get_global_id(0) != 0)
        return;
    const Params P = load_params(par, ipar);
    for (long i = 0; i < n_flights; i++) {
        __global const double *f = flights + i * 11;
        Flight flight = {f[0], f[1], f[2], f[3], f[4], f[5], f[6], (int)f[7], (int)f[8],
                         f[9], (long)f[10]};
        score_track(&flight, &P, fixed_tally);
    }
}

/* Private tallies, after each launch: work-item j adds bin j of copies 1 .. n_copies - 1
 * (copy_stride apart) to copy 0 and clears them, before fold and fold_orders. */
__kernel void sum_copies(__global long *fixed_tally, long n_copies, long copy_stride)
{
    long j = get_global_id(0);
    long sum = fixed_tally[j];
    for (long c = 1; c < n_copies; c++) {
        sum += fixed_tally[c * copy_stride + j];
        fixed_tally[c * copy_stride + j] = 0;
    }
    fixed_tally[j] = sum;
}

/* Add a launch's fixed-point sum of bin j to the batch's float64 sum (first launch of a
 * batch: set it). */
inline void fold_bin(__global double *batch_tally, size_t j, long sum, int first_launch)
{
    double v = (double)sum * (1.0 / FIXED_SCALE);
    batch_tally[j] = first_launch ? v : batch_tally[j] + v;
}

/* After each launch, work-item j for bin j (the host launches it over the bins that fold
 * alone: all of them with the order tallies off): fold_bin, and clear the bin for the next
 * launch. */
__kernel void fold(__global long *fixed_tally, __global double *batch_tally, int first_launch)
{
    size_t j = get_global_id(0);
    fold_bin(batch_tally, j, fixed_tally[j], first_launch);
    fixed_tally[j] = 0;
}

/* fold of a total's bin j with the order tallies on (total_add) and of its once and
 * multiply scattered bins, o1 and o2 further: each of the three to its batch sum, the
 * total's getting the integer sum of all three. */
__kernel void fold_orders(__global long *fixed_tally, __global double *batch_tally,
                          int first_launch, long o1, long o2)
{
    size_t j = get_global_id(0);
    long single = fixed_tally[j + o1];
    long multiple = fixed_tally[j + o2];
    fold_bin(batch_tally, j, fixed_tally[j] + single + multiple, first_launch);
    fold_bin(batch_tally, j + o1, single, first_launch);
    fold_bin(batch_tally, j + o2, multiple, first_launch);
    fixed_tally[j] = 0;
    fixed_tally[j + o1] = 0;
    fixed_tally[j + o2] = 0;
}

/* After each launch (one work-item): add the launch's per-photon records to the batch's
 * scalar sums in photon order, as the numba tracer does (batch_scalars[q] += v,
 * batch_scalars[NSC + q] += v*v; batch_scalars[2 NSC] = collisions), and raise
 * *overflow_flag if the launch's overflow bound reached bound_limit (the host then traces
 * the batch again in smaller launches). */
__kernel void reduce_photons(__global const double *photon_records, long n_photons,
                             __global double *batch_scalars, int first_launch,
                             double bound_limit, __global int *overflow_flag)
{
    if (get_global_id(0) != 0)
        return;
    double s[NSC], q[NSC];
    double events = first_launch ? 0.0 : batch_scalars[2 * NSC];
    for (int k = 0; k < NSC; k++) {
        s[k] = first_launch ? 0.0 : batch_scalars[k];
        q[k] = first_launch ? 0.0 : batch_scalars[NSC + k];
    }
    double bound = 0.0;
    for (long i = 0; i < n_photons; i++) {
        __global const double *r = photon_records + i * PH_LEN;
        for (int k = 0; k < NSC; k++) {
            double v = r[k];
            s[k] += v;
            q[k] += v * v;
        }
        events += r[PH_EVENTS];
        bound += r[PH_BOUND];
    }
    for (int k = 0; k < NSC; k++) {
        batch_scalars[k] = s[k];
        batch_scalars[NSC + k] = q[k];
    }
    batch_scalars[2 * NSC] = events;
    if (first_launch)
        *overflow_flag = 0;
    if (bound >= bound_limit)
        *overflow_flag = 1;
}
/* ============================ <<< OPENCL ONLY ============================ */
