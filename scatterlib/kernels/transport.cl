/* scatterlib transport kernel (OpenCL C 1.2, double precision).
 *
 * The OpenCL twin of scatterlib/tracer_numba.py: same random streams (SplitMix64, rng.py),
 * same cancellation-free Henyey-Greenstein sampler (phase.py), same azimuth and rotation
 * (frame.py), same implicit capture / roulette / analog absorption, estimators, cut-off
 * escape and per-photon scalars. Expressions are written in the same order as the numba code
 * and contraction into fused multiply-adds is off, so a photon's path is the numba path to
 * the last bit except where log/acos/atan2 differ by an ulp between the two math libraries.
 *
 * The host prepends:
 *   - the index constants of scatterlib/kernel_params.py (opencl_defines()): P_*, I_*, T_*,
 *     SC_*, SCENE_*, NSC, NTAL;
 *   - FIXED_SCALE (tally units per unit weight), PH_BOUND, PH_EVENTS, PH_LEN (layout of the
 *     per-photon record), RECORD_PATH (0 in production; > 0 records the first collisions of
 *     each photon for the same-stream test), optionally FREE_PATH_LOG (see below).
 *
 * Tallies are int64 fixed point, added with atom_add (cl_khr_int64_base_atomics): integer
 * addition is associative, so the sums do not depend on the work-group size or on the order
 * in which work-items run. The kernel `fold` adds each launch's integer sums to the batch's
 * float64 sums, element by element in launch order (also deterministic). Per-photon scalars
 * go to a per-photon record that the kernel `reduce_photons` sums in photon order. Work-items
 * loop over photons (persistent threads): work-item k of a launch of
 * G work-items traces photons first + k, first + k + G, ...
 */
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
/* On x86 with clang (PoCL's CPU device), OpenCL's sqrt and rint are out-of-line library
 * calls; clang's builtins are the single instructions (vsqrtsd, vroundsd) with the same
 * correctly rounded results. Other compilers get the OpenCL built-ins. */
#if defined(__x86_64__) && defined(__clang__)
#define SQRT __builtin_sqrt
#define RINT __builtin_rint
#else
#define SQRT sqrt
#define RINT rint
#endif
#define REC_LEN 8 /* x, y, z, ux, uy, uz (incoming), w (pre-collision), isp */

#define GOLDEN 0x9E3779B97F4A7C15UL
#define INV53 (1.0 / 9007199254740992.0)
#define TWO_PI (2.0 * M_PI)

/* Parameters copied once per work-item from par/ipar into private memory. */
typedef struct {
    double g, alb, cut2, rthr, rsurv, max1, zmin, d1, d2, dth, dph;
    int scene, n1, n2, nth, nph, analog, track, unc;
} Params;

/* ---------------- random numbers (scatterlib/rng.py) ---------------- */

inline ulong mix64(ulong z)
{
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9UL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBUL;
    return z ^ (z >> 31);
}

inline ulong mix_gamma(ulong z)
{
    z = (z ^ (z >> 33)) * 0xFF51AFD7ED558CCDUL;
    z = (z ^ (z >> 33)) * 0xC4CEB9FE1A85EC53UL;
    return (z ^ (z >> 33)) | 1UL;
}

/* Uniform double in the open interval (0, 1); advances the stream. */
inline double next_uniform(ulong *state, ulong gamma)
{
    *state += gamma;
    ulong x = mix64(*state);
    return ((double)(x >> 11) + 0.5) * INV53;
}

/* ---------------- Henyey-Greenstein (scatterlib/phase.py) ---------------- */

inline void hg_cos_sin(double xi, double g, double *cos_t, double *sin_t)
{
    double d = (1.0 - g) * (1.0 - xi) + (1.0 + g) * xi;
    double inv_d2 = 1.0 / (d * d);
    double omm = 2.0 * (1.0 - g) * (1.0 - g) * (1.0 - xi) * ((1.0 + g) * xi + (1.0 - xi)) * inv_d2;
    double opm = 2.0 * (1.0 + g) * (1.0 + g) * xi * ((1.0 - g) * (1.0 - xi) + xi) * inv_d2;
    *cos_t = omm < opm ? 1.0 - omm : opm - 1.0;
    *sin_t = SQRT(omm * opm);
}

/* ---------------- azimuth and rotation (scatterlib/frame.py) ---------------- */

/* On x86 CPUs, clang's SLP vectoriser packs the two independent draws below into one
 * vector 64-bit multiply chain (vpmullq, 15 cycles latency against 3 for a scalar imul),
 * which made the whole kernel 18 % slower on PoCL. An empty asm that makes the second draw
 * appear to depend on the first keeps them scalar; it changes no value. */
#if defined(__x86_64__) && defined(__clang__)
#define SERIAL_AFTER(v, dep) __asm__("" : "+r"(v) : "r"(dep))
#else
#define SERIAL_AFTER(v, dep)
#endif

inline void random_azimuth(ulong *state, ulong gamma, double *cos_p, double *sin_p)
{
    for (;;) {
        ulong s1 = *state + gamma;
        ulong x1 = mix64(s1);
        ulong s2 = s1 + gamma;
        SERIAL_AFTER(s2, x1);
        *state = s2;
        double a = ((double)(x1 >> 11) + 0.5) * INV53; /* = next_uniform(state, gamma) */
        double b = ((double)(mix64(s2) >> 11) + 0.5) * INV53; /* and once more */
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

inline void rotate(double *ux, double *uy, double *uz,
                   double cos_t, double sin_t, double cos_p, double sin_p)
{
    double x = *ux, y = *uy, z = *uz;
    double sign = copysign(1.0, z);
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

/* ---------------- tallies ---------------- */

/* Add a value to an int64 fixed-point tally (round to nearest; zeros cost nothing). */
inline void fx_add(__global long *p, double v)
{
    long q = (long)RINT(v * FIXED_SCALE);
    if (q != 0)
        atom_add((volatile __global long *)p, q);
}

/* Flat spatial bin of a position (-1 outside the grid) and its radius rho (pencil) or r. */
inline int space_bin(double x, double y, double z, const Params *P, double *rad1)
{
    if (P->scene == SCENE_PENCIL) {
        double zz = z - P->zmin;
        double rho2 = x * x + y * y;
        *rad1 = 0.0;
        if (zz < 0.0 || rho2 >= P->max1 * P->max1)
            return -1;
        double fz = zz / P->d2;
        if (fz >= (double)P->n2)
            return -1;
        int iz = (int)fz;
        if (iz >= P->n2)
            return -1;
        double rho = SQRT(rho2);
        int ir = (int)(rho / P->d1);
        if (ir >= P->n1)
            ir = P->n1 - 1;
        *rad1 = rho;
        return ir * P->n2 + iz;
    }
    double r = SQRT(x * x + y * y + z * z);
    *rad1 = r;
    if (r >= P->max1)
        return -1;
    int ir = (int)(r / P->d1);
    if (ir >= P->n1)
        ir = P->n1 - 1;
    return ir;
}

inline int direction_bin(double x, double y, double rho, double ux, double uy, double uz,
                         const Params *P)
{
    int it = (int)(acos(fmin(1.0, fmax(-1.0, uz))) / P->dth);
    if (it >= P->nth)
        it = P->nth - 1;
    double phi = 0.0;
    if (rho > 0.0) {
        phi = atan2((uy * x - ux * y) / rho, (ux * x + uy * y) / rho);
        if (phi < 0.0)
            phi += TWO_PI;
    }
    int ip = (int)(phi / P->dph);
    if (ip >= P->nph)
        ip = P->nph - 1;
    return it * P->nph + ip;
}

/* Collision estimator (sigma_t = 1): w to fluence, w u.n to irradiance, w to radiance. */
inline void score_collision(double x, double y, double z, double ux, double uy, double uz,
                            double w, int first, int isp, double rho, const Params *P,
                            long nspace, __global long *tal, __global long *rad)
{
    int pencil = P->scene == SCENE_PENCIL;
    if (P->track == 0) {
        fx_add(tal + T_FLUENCE * nspace + isp, w);
        if (first && pencil)
            fx_add(tal + T_UNCOLLIDED * nspace + isp, w);
    }
    if (pencil) {
        if (rho > 0.0)
            fx_add(tal + T_IRR1 * nspace + isp, w * (ux * x + uy * y) / rho);
        fx_add(tal + T_IRR2 * nspace + isp, w * uz);
        if ((!first) || P->unc != 0) {
            int idir = direction_bin(x, y, rho, ux, uy, uz, P);
            fx_add(rad + (long)isp * (P->nth * P->nph) + idir, w);
        }
    } else {
        fx_add(tal + T_IRR1 * nspace + isp, w * (ux * x + uy * y + uz * z) / rho);
    }
}

/* Append the roots of a t^2 + b t + c = 0 lying in (0, tmax) to seg[n:]. */
inline int add_roots(double a, double b, double c, double tmax, __global double *seg, int n)
{
    double disc = b * b - 4.0 * a * c;
    if (disc <= 0.0)
        return n;
    double q = -0.5 * (b + copysign(SQRT(disc), b));
    if (q == 0.0)
        return n;
    double t1 = q / a;
    double t2 = c / q;
    if (0.0 < t1 && t1 < tmax)
        seg[n++] = t1;
    if (0.0 < t2 && t2 < tmax)
        seg[n++] = t2;
    return n;
}

/* Track-length estimator of fluence; returns the sum of w x length it scored (overflow bound). */
inline double score_track(double x, double y, double z, double ux, double uy, double uz,
                          double d, double w, int first, const Params *P, long nspace,
                          __global long *tal, __global double *seg)
{
    int pencil = P->scene == SCENE_PENCIL;
    double rmax = P->max1;
    double a, b, c0, z1 = 0.0;
    if (pencil) {
        z1 = z + d * uz;
        double zmax = P->zmin + P->n2 * P->d2;
        if ((z < P->zmin && z1 < P->zmin) || (z >= zmax && z1 >= zmax))
            return 0.0;
        a = ux * ux + uy * uy;
        b = 2.0 * (x * ux + y * uy);
        c0 = x * x + y * y;
    } else {
        a = 1.0;
        b = 2.0 * (x * ux + y * uy + z * uz);
        c0 = x * x + y * y + z * z;
    }
    double tmin = 0.0;
    if (a > 0.0)
        tmin = fmin(fmax(-b / (2.0 * a), 0.0), d);
    double q_lo = a * tmin * tmin + b * tmin + c0;
    if (q_lo >= rmax * rmax)
        return 0.0;
    double q_hi = fmax(c0, a * d * d + b * d + c0);
    int n = 0;
    seg[n++] = 0.0;
    if (a > 0.0) {
        int k0 = max(1, (int)(SQRT(fmax(q_lo, 0.0)) / P->d1));
        int k1 = min(P->n1, (int)(SQRT(q_hi) / P->d1) + 1);
        for (int k = k0; k <= k1; k++) {
            double re = k * P->d1;
            n = add_roots(a, b, c0 - re * re, d, seg, n);
        }
    }
    if (pencil && uz != 0.0) {
        double zlo = fmin(z, z1) - P->zmin;
        double zhi = fmax(z, z1) - P->zmin;
        int k0 = max(0, (int)(zlo / P->d2));
        int k1 = min(P->n2, (int)(zhi / P->d2) + 1);
        for (int k = k0; k <= k1; k++) {
            double t = (P->zmin + k * P->d2 - z) / uz;
            if (0.0 < t && t < d)
                seg[n++] = t;
        }
    }
    seg[n++] = d;
    for (int i = 1; i < n; i++) { /* insertion sort; n is at most a few hundred */
        double v = seg[i];
        int j = i - 1;
        while (j >= 0 && seg[j] > v) {
            seg[j + 1] = seg[j];
            j--;
        }
        seg[j + 1] = v;
    }
    double scored = 0.0;
    for (int i = 0; i < n - 1; i++) {
        double length = seg[i + 1] - seg[i];
        if (length <= 0.0)
            continue;
        double tm = 0.5 * (seg[i] + seg[i + 1]);
        double unused;
        int isp = space_bin(x + tm * ux, y + tm * uy, z + tm * uz, P, &unused);
        if (isp >= 0) {
            fx_add(tal + T_FLUENCE * nspace + isp, w * length);
            if (first && pencil)
                fx_add(tal + T_UNCOLLIDED * nspace + isp, w * length);
            scored += w * length;
        }
    }
    return scored;
}

/* ---------------- the transport kernel ---------------- */

__kernel void transport(ulong key, long first_photon, long n_photons,
                        __global const double *par, __global const long *ipar,
                        __global long *tal, __global double *phot,
                        __global double *seg_scratch, int seg_len,
                        __global double *path)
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
    P.scene = (int)ipar[I_SCENE];
    P.n1 = (int)ipar[I_N1];
    P.n2 = (int)ipar[I_N2];
    P.nth = (int)ipar[I_NTH];
    P.nph = (int)ipar[I_NPH];
    P.analog = ipar[I_ANALOG] != 0;
    P.track = ipar[I_TRACK] != 0;
    P.unc = ipar[I_UNC] != 0;
    const long nspace = (long)P.n1 * P.n2;
    __global long *rad = tal + NTAL * nspace; /* radiance follows the NTAL spatial rows */
    const int pencil = P.scene == SCENE_PENCIL;
    const double g = P.g, alb = P.alb;
    __global double *seg = seg_scratch + (long)get_global_id(0) * seg_len;

    for (long i = get_global_id(0); i < n_photons; i += get_global_size(0)) {
        ulong base = key + (ulong)(first_photon + i) * GOLDEN;
        ulong st = mix64(base);
        ulong gm = mix_gamma(base + GOLDEN);
        double x = 0.0, y = 0.0, z = 0.0, ux, uy, uz;
        if (pencil) {
            ux = 0.0;
            uy = 0.0;
            uz = 1.0;
        } else {
            double xi = next_uniform(&st, gm);
            uz = 2.0 * xi - 1.0;
            double cp, sp;
            random_azimuth(&st, gm, &cp, &sp);
            double s = SQRT((1.0 - uz) * (1.0 + uz));
            ux = s * cp;
            uy = s * sp;
        }
        double w = 1.0;
        int first = 1;
        double a_abs = 0.0, a_esc = 0.0, a_out = 0.0, a_z = 0.0, a_z2 = 0.0;
        double a_rho2 = 0.0, a_r2 = 0.0, bound = 0.0;
        long events = 0;
        for (;;) {
            double d = -FREE_PATH_LOG(next_uniform(&st, gm));
            if (P.track)
                bound += score_track(x, y, z, ux, uy, uz, d, w, first, &P, nspace, tal, seg);
            x += d * ux;
            y += d * uy;
            z += d * uz;
            double r2 = x * x + y * y + z * z;
            if (r2 >= P.cut2) {
                a_esc += w;
                break;
            }
            events++;
            double rho;
            int isp = space_bin(x, y, z, &P, &rho);
#if RECORD_PATH > 0
            if (events <= RECORD_PATH) {
                __global double *rec = path + ((i * RECORD_PATH) + events - 1) * REC_LEN;
                rec[0] = x; rec[1] = y; rec[2] = z;
                rec[3] = ux; rec[4] = uy; rec[5] = uz;
                rec[6] = w; rec[7] = (double)isp;
            }
#endif
            if (isp >= 0) {
                score_collision(x, y, z, ux, uy, uz, w, first, isp, rho, &P, nspace, tal, rad);
                bound += w;
            }
            double absorbed;
            if (P.analog) {
                double xi = next_uniform(&st, gm);
                absorbed = xi >= alb ? w : 0.0;
            } else {
                absorbed = (1.0 - alb) * w;
            }
            if (absorbed > 0.0) {
                a_abs += absorbed;
                if (isp < 0)
                    a_out += absorbed;
                a_z += absorbed * z;
                a_z2 += absorbed * z * z;
                a_rho2 += absorbed * (x * x + y * y);
                a_r2 += absorbed * r2;
                if (P.analog)
                    break;
                w -= absorbed;
            }
            if (w < P.rthr) { /* Russian roulette (unbiased); w == 0 when albedo == 0 */
                if (w <= 0.0)
                    break;
                if (next_uniform(&st, gm) >= P.rsurv)
                    break;
                w /= P.rsurv;
            }
            double cos_t, sin_t, cp, sp;
            hg_cos_sin(next_uniform(&st, gm), g, &cos_t, &sin_t);
            random_azimuth(&st, gm, &cp, &sp);
            rotate(&ux, &uy, &uz, cos_t, sin_t, cp, sp);
            first = 0;
        }
        __global double *out = phot + i * PH_LEN;
        out[SC_ABS] = a_abs;
        out[SC_ESC] = a_esc;
        out[SC_OUT] = a_out;
        out[SC_Z] = a_z;
        out[SC_Z2] = a_z2;
        out[SC_RHO2] = a_rho2;
        out[SC_R2] = a_r2;
        out[PH_BOUND] = bound;
        out[PH_EVENTS] = (double)events;
    }
}

/* After each launch: add the launch's fixed-point sums to the batch's float64 sums (first
 * launch of a batch: set them) and clear the fixed-point buffer for the next launch. */
__kernel void fold(__global long *acc_i, __global double *acc_f, int first_launch)
{
    size_t j = get_global_id(0);
    double v = (double)acc_i[j] * (1.0 / FIXED_SCALE);
    acc_f[j] = first_launch ? v : acc_f[j] + v;
    acc_i[j] = 0;
}

/* After each launch (one work-item): add the launch's per-photon records to the batch's
 * scalar sums in photon order, as the numba tracer does (sums[q] += v, sums[NSC + q] += v*v;
 * sums[2 NSC] = collisions), and raise *flag if the launch's overflow bound reached
 * bound_limit (the host then traces the batch again in smaller launches). */
__kernel void reduce_photons(__global const double *phot, long n, __global double *sums,
                             int first_launch, double bound_limit, __global int *flag)
{
    if (get_global_id(0) != 0)
        return;
    double s[NSC], q[NSC];
    double events = first_launch ? 0.0 : sums[2 * NSC];
    for (int k = 0; k < NSC; k++) {
        s[k] = first_launch ? 0.0 : sums[k];
        q[k] = first_launch ? 0.0 : sums[NSC + k];
    }
    double bound = 0.0;
    for (long i = 0; i < n; i++) {
        __global const double *r = phot + i * PH_LEN;
        for (int k = 0; k < NSC; k++) {
            double v = r[k];
            s[k] += v;
            q[k] += v * v;
        }
        events += r[PH_EVENTS];
        bound += r[PH_BOUND];
    }
    for (int k = 0; k < NSC; k++) {
        sums[k] = s[k];
        sums[NSC + k] = q[k];
    }
    sums[2 * NSC] = events;
    if (first_launch)
        *flag = 0;
    if (bound >= bound_limit)
        *flag = 1;
}
