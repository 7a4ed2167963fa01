/* Fused LSTM cell step of the decoder (gp3_ros.prediction.graph.native).
 *
 * One pass over the rows instead of PyTorch's five element-wise kernels per step. Gates are in
 * the fast path's order (i, f, o, g): per row `gates` holds 4 * hid pre-activations (the input
 * projection and the recurrent product already summed), `c` the cell state (updated in place).
 * `gates_bf16`, when not NULL, holds bfloat16 values added to `gates` (the recurrent product in
 * bf16). Writes h = o * tanh(c) to `h_out` (row stride `h_stride` floats) unless it is NULL,
 * and, when `h_bf16` is not NULL, the same h rounded to bfloat16 (round to nearest even; row
 * stride `hb_stride`) for the next step's bf16 product and the head.
 * Plain C, no PyTorch headers: built by gcc in about a second; AVX-512 intrinsics where the
 * compiler targets them (-march=native), else AVX2 + FMA intrinsics (8 lanes), else a scalar
 * loop.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

/* exp(x) as Cephes' expf (about 1 ulp), inline so that the loops vectorise without calls.
 * Clamped to [-80, 80]: results stay normal numbers (a denormal exp near -87 made every add of a
 * saturated gate a slow microcode assist: 13.6 ms instead of 1.2 for 7 steps, measured), and
 * the sigmoid / tanh built on it are exact to float32 there anyway. */
static inline float fexp(float x) {
    x = fminf(fmaxf(x, -80.0f), 80.0f);
    float n = rintf(x * 1.44269504088896341f);
    float r = fmaf(n, -0.693359375f, x);
    r = fmaf(n, 2.12194440e-4f, r);
    float p = 1.9875691500e-4f;
    p = fmaf(p, r, 1.3981999507e-3f);
    p = fmaf(p, r, 8.3334519073e-3f);
    p = fmaf(p, r, 4.1665795894e-2f);
    p = fmaf(p, r, 1.6666665459e-1f);
    p = fmaf(p, r, 5.0000001201e-1f);
    p = fmaf(p, r * r, r) + 1.0f;
    int32_t e = (int32_t)n;
    uint32_t u;
    memcpy(&u, &p, 4);
    u += (uint32_t)e << 23;
    memcpy(&p, &u, 4);
    return p;
}
static inline float sigm(float x) { return 1.0f / (1.0f + fexp(-x)); }
static inline float tanh_(float x) { return 2.0f / (1.0f + fexp(-2.0f * x)) - 1.0f; }

static inline uint16_t to_bf16(float x) {
    uint32_t u;
    memcpy(&u, &x, 4);
    u += 0x7fffu + ((u >> 16) & 1u);
    return (uint16_t)(u >> 16);
}

#if defined(__AVX512F__)
#include <immintrin.h>
/* 16 lanes: exp by the same polynomial with scalef for 2^n, 1/y by rcp14 and one Newton step */
static inline __m512 vexp(__m512 x) {
    x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-80.0f)), _mm512_set1_ps(80.0f));
    __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                    _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m512 r = _mm512_fmadd_ps(n, _mm512_set1_ps(-0.693359375f), x);
    r = _mm512_fmadd_ps(n, _mm512_set1_ps(2.12194440e-4f), r);
    __m512 p = _mm512_set1_ps(1.9875691500e-4f);
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
    p = _mm512_add_ps(_mm512_fmadd_ps(p, _mm512_mul_ps(r, r), r), _mm512_set1_ps(1.0f));
    return _mm512_scalef_ps(p, n);
}
static inline __m512 vrcp(__m512 y) {
    __m512 r = _mm512_rcp14_ps(y);
    return _mm512_mul_ps(r, _mm512_fnmadd_ps(y, r, _mm512_set1_ps(2.0f)));
}
static inline __m512 vsigm(__m512 x) {
    return vrcp(_mm512_add_ps(_mm512_set1_ps(1.0f), vexp(_mm512_sub_ps(_mm512_setzero_ps(), x))));
}
static inline __m512 vtanh(__m512 x) {
    __m512 s = vrcp(_mm512_add_ps(_mm512_set1_ps(1.0f), vexp(_mm512_mul_ps(_mm512_set1_ps(-2.0f), x))));
    return _mm512_fmsub_ps(_mm512_set1_ps(2.0f), s, _mm512_set1_ps(1.0f));
}
#elif defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#define GP3_AVX2 1
/* 8 lanes (AVX2 + FMA, e.g. AMD EPYC): the same polynomial, 2^n by adding n to the exponent
 * bits (n in [-116, 116] after the clamp, so the result stays normal), 1/y by rcp and one
 * Newton step (relative error about 1e-7) */
static inline __m256 vexp8(__m256 x) {
    x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-80.0f)), _mm256_set1_ps(80.0f));
    __m256 n = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(1.44269504088896341f)),
                               _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m256 r = _mm256_fmadd_ps(n, _mm256_set1_ps(-0.693359375f), x);
    r = _mm256_fmadd_ps(n, _mm256_set1_ps(2.12194440e-4f), r);
    __m256 p = _mm256_set1_ps(1.9875691500e-4f);
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.3981999507e-3f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(8.3334519073e-3f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(4.1665795894e-2f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.6666665459e-1f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(5.0000001201e-1f));
    p = _mm256_add_ps(_mm256_fmadd_ps(p, _mm256_mul_ps(r, r), r), _mm256_set1_ps(1.0f));
    __m256i e = _mm256_slli_epi32(_mm256_cvtps_epi32(n), 23);
    return _mm256_castsi256_ps(_mm256_add_epi32(_mm256_castps_si256(p), e));
}
static inline __m256 vrcp8(__m256 y) {
    __m256 r = _mm256_rcp_ps(y);
    return _mm256_mul_ps(r, _mm256_fnmadd_ps(y, r, _mm256_set1_ps(2.0f)));
}
static inline __m256 vsigm8(__m256 x) {
    return vrcp8(_mm256_add_ps(_mm256_set1_ps(1.0f), vexp8(_mm256_sub_ps(_mm256_setzero_ps(), x))));
}
static inline __m256 vtanh8(__m256 x) {
    __m256 s = vrcp8(_mm256_add_ps(_mm256_set1_ps(1.0f), vexp8(_mm256_mul_ps(_mm256_set1_ps(-2.0f), x))));
    return _mm256_fmsub_ps(_mm256_set1_ps(2.0f), s, _mm256_set1_ps(1.0f));
}
/* 8 gate pre-activations: float32 `a`, plus the bfloat16 `b` when given */
static inline __m256 vpre8(const float *a, const uint16_t *b) {
    __m256 x = _mm256_loadu_ps(a);
    if (b) {
        __m128i v = _mm_loadu_si128((const __m128i *)b);
        x = _mm256_add_ps(x, _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_cvtepu16_epi32(v), 16)));
    }
    return x;
}
#endif

static inline float from_bf16(uint16_t b) {
    uint32_t u = (uint32_t)b << 16;
    float x;
    memcpy(&x, &u, 4);
    return x;
}

#if defined(__AVX512F__)
/* 16 gate pre-activations: float32 `a`, plus the bfloat16 `b` when given */
static inline __m512 vpre(const float *a, const uint16_t *b) {
    __m512 x = _mm512_loadu_ps(a);
    if (b) {
        __m256i v = _mm256_loadu_si256((const __m256i *)b);
        x = _mm512_add_ps(x, _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(v), 16)));
    }
    return x;
}
#endif

void gp3_lstm_cell(long rows, long hid, const float *gates, const uint16_t *gates_bf16,
                   float *c, float *h_out, long h_stride, uint16_t *h_bf16, long hb_stride) {
    float tmp[hid];
    for (long r = 0; r < rows; ++r) {
        const float *g = gates + r * 4 * hid;
        const uint16_t *gb = gates_bf16 ? gates_bf16 + r * 4 * hid : 0;
        float *cr = c + r * hid;
        float *hr = h_out ? h_out + r * h_stride : tmp;
        long j = 0;
#if defined(__AVX512F__)
        for (; j + 16 <= hid; j += 16) {
            __m512 i = vsigm(vpre(g + j, gb ? gb + j : 0));
            __m512 f = vsigm(vpre(g + hid + j, gb ? gb + hid + j : 0));
            __m512 o = vsigm(vpre(g + 2 * hid + j, gb ? gb + 2 * hid + j : 0));
            __m512 gg = vtanh(vpre(g + 3 * hid + j, gb ? gb + 3 * hid + j : 0));
            __m512 cn = _mm512_fmadd_ps(f, _mm512_loadu_ps(cr + j), _mm512_mul_ps(i, gg));
            _mm512_storeu_ps(cr + j, cn);
            _mm512_storeu_ps(hr + j, _mm512_mul_ps(o, vtanh(cn)));
        }
        if (j < hid && !gb) { /* float32 tail (e.g. the encoders' 40 = 2 x 16 + 8): masked */
            __mmask16 m = (__mmask16)((1u << (hid - j)) - 1u);
            __m512 i = vsigm(_mm512_maskz_loadu_ps(m, g + j));
            __m512 f = vsigm(_mm512_maskz_loadu_ps(m, g + hid + j));
            __m512 o = vsigm(_mm512_maskz_loadu_ps(m, g + 2 * hid + j));
            __m512 gg = vtanh(_mm512_maskz_loadu_ps(m, g + 3 * hid + j));
            __m512 cn = _mm512_fmadd_ps(f, _mm512_maskz_loadu_ps(m, cr + j), _mm512_mul_ps(i, gg));
            _mm512_mask_storeu_ps(cr + j, m, cn);
            _mm512_mask_storeu_ps(hr + j, m, _mm512_mul_ps(o, vtanh(cn)));
            j = hid;
        }
#elif defined(GP3_AVX2)
        for (; j + 8 <= hid; j += 8) {
            __m256 i = vsigm8(vpre8(g + j, gb ? gb + j : 0));
            __m256 f = vsigm8(vpre8(g + hid + j, gb ? gb + hid + j : 0));
            __m256 o = vsigm8(vpre8(g + 2 * hid + j, gb ? gb + 2 * hid + j : 0));
            __m256 gg = vtanh8(vpre8(g + 3 * hid + j, gb ? gb + 3 * hid + j : 0));
            __m256 cn = _mm256_fmadd_ps(f, _mm256_loadu_ps(cr + j), _mm256_mul_ps(i, gg));
            _mm256_storeu_ps(cr + j, cn);
            _mm256_storeu_ps(hr + j, _mm256_mul_ps(o, vtanh8(cn)));
        }
#endif
        for (; j < hid; ++j) {
            float pre[4];
            for (int q = 0; q < 4; ++q)
                pre[q] = g[q * hid + j] + (gb ? from_bf16(gb[q * hid + j]) : 0.0f);
            float i = sigm(pre[0]);
            float f = sigm(pre[1]);
            float o = sigm(pre[2]);
            float gg = tanh_(pre[3]);
            float cn = f * cr[j] + i * gg;
            cr[j] = cn;
            hr[j] = o * tanh_(cn);
        }
        if (h_bf16) {
            uint16_t *b = h_bf16 + r * hb_stride;
            for (long k = 0; k < hid; ++k) b[k] = to_bf16(hr[k]);
        }
    }
}

/* Decoder start of one model (rows r = i * k + j: target i, mode j; rows up to n_pad zeroed):
 * the input gates gin[r] = a[i][0:4h] + wz[idx[r]][0:4h], h0 = tanh(a[i][4h:5h] + wz[..][4h:5h]),
 * c0 = a[i][5h:6h] + wz[..][5h:6h] (a = x W_x + b, wz = the one-hot z's columns), and the
 * last velocity v0[r] = v_now[i]. Writes straight into the stacked decoder's buffers. */
void gp3_dec_start(long b, long k, long hid, long n_pad, const float *a, const float *wz,
                   const long *idx, const float *v_now, float *gin, float *h, float *c,
                   float *v0) {
    long w = 6 * hid, rows = b * k;
    for (long r = 0; r < rows; ++r) {
        const float *ar = a + (r / k) * w;
        const float *zr = wz + idx[r] * w;
        float *gr = gin + r * 4 * hid, *hr = h + r * hid, *cr = c + r * hid;
        for (long q = 0; q < 4 * hid; ++q) gr[q] = ar[q] + zr[q];
        long q = 0;
#if defined(__AVX512F__)
        for (; q + 16 <= hid; q += 16)
            _mm512_storeu_ps(hr + q, vtanh(_mm512_add_ps(_mm512_loadu_ps(ar + 4 * hid + q),
                                                         _mm512_loadu_ps(zr + 4 * hid + q))));
#elif defined(GP3_AVX2)
        for (; q + 8 <= hid; q += 8)
            _mm256_storeu_ps(hr + q, vtanh8(_mm256_add_ps(_mm256_loadu_ps(ar + 4 * hid + q),
                                                          _mm256_loadu_ps(zr + 4 * hid + q))));
#endif
        for (; q < hid; ++q) hr[q] = tanh_(ar[4 * hid + q] + zr[4 * hid + q]);
        for (long q = 0; q < hid; ++q) cr[q] = ar[5 * hid + q] + zr[5 * hid + q];
        v0[2 * r] = v_now[2 * (r / k)];
        v0[2 * r + 1] = v_now[2 * (r / k) + 1];
    }
    if (n_pad > rows) {
        memset(gin + rows * 4 * hid, 0, (size_t)(n_pad - rows) * 4 * hid * sizeof(float));
        memset(h + rows * hid, 0, (size_t)(n_pad - rows) * hid * sizeof(float));
        memset(c + rows * hid, 0, (size_t)(n_pad - rows) * hid * sizeof(float));
        memset(v0 + 2 * rows, 0, (size_t)(n_pad - rows) * 2 * sizeof(float));
    }
}

/* Point estimate of the decoded mixture ("mode"), per row and step: the output head `p`
 * (rows x T x 5K: component logits, velocity residuals x, y (scaled), log stds x, y) is
 * integrated per component over the steps (velocity residuals summed, variances
 * exp(2 clamp(log std)) summed), the heaviest component (first maximal logit) taken, and
 * mu = (sum of its residuals + (t + 1) v0) dt, sigma = sqrt(max(dt^2 (var_x + var_y) / 2, 0)).
 * `bias` (5K, or NULL) is added to `p` first (the head's product computed without it).
 * The same arithmetic in the same order as the PyTorch fallback in fast.decode_joint. */
void gp3_head_post(long rows, long t_len, long kk, const float *p, const float *bias,
                   const float *v0, float ls_min, float ls_max, float dt, float *mu, float *sig) {
    float acc[4 * kk], pb[5 * kk];
    for (long r = 0; r < rows; ++r) {
        for (long q = 0; q < 4 * kk; ++q) acc[q] = 0.0f;
        for (long t = 0; t < t_len; ++t) {
            const float *pt = p + (r * t_len + t) * 5 * kk;
            if (bias) { /* the head's bias, when the product was computed without it */
                for (long q = 0; q < 5 * kk; ++q) pb[q] = pt[q] + bias[q];
                pt = pb;
            }
            long best = 0;
            float bv = pt[0];
            for (long q = 1; q < kk; ++q)
                if (pt[q] > bv) { bv = pt[q]; best = q; }
            for (long q = 0; q < 2 * kk; ++q) acc[q] += pt[kk + q];
            long q = 2 * kk;
#if defined(__AVX512F__)
            for (; q + 16 <= 4 * kk; q += 16) {
                __m512 ls = _mm512_min_ps(_mm512_max_ps(_mm512_loadu_ps(pt + kk + q),
                                                        _mm512_set1_ps(ls_min)),
                                          _mm512_set1_ps(ls_max));
                __m512 e = vexp(_mm512_mul_ps(ls, _mm512_set1_ps(2.0f)));
                _mm512_storeu_ps(acc + q, _mm512_add_ps(_mm512_loadu_ps(acc + q), e));
            }
#elif defined(GP3_AVX2)
            for (; q + 8 <= 4 * kk; q += 8) {
                __m256 ls = _mm256_min_ps(_mm256_max_ps(_mm256_loadu_ps(pt + kk + q),
                                                        _mm256_set1_ps(ls_min)),
                                          _mm256_set1_ps(ls_max));
                __m256 e = vexp8(_mm256_mul_ps(ls, _mm256_set1_ps(2.0f)));
                _mm256_storeu_ps(acc + q, _mm256_add_ps(_mm256_loadu_ps(acc + q), e));
            }
#endif
            for (; q < 4 * kk; ++q) {
                float ls = fminf(fmaxf(pt[kk + q], ls_min), ls_max);
                acc[q] += fexp(ls * 2.0f);
            }
            float st = (float)(t + 1);
            float *m = mu + (r * t_len + t) * 2;
            m[0] = (acc[best] + st * v0[2 * r]) * dt;
            m[1] = (acc[kk + best] + st * v0[2 * r + 1]) * dt;
            float tr = (acc[2 * kk + best] + acc[3 * kk + best]) * (dt * dt);
            sig[r * t_len + t] = sqrtf(fmaxf(tr / 2.0f, 0.0f));
        }
    }
}

/* Scene-graph inputs of B targets over K candidate neighbours shared by all targets (one
 * scene, as in inference): what GraphTrajectron.prepare computes, in one pass, for H history
 * steps and E edge types. Inputs: `st` the [p, v, a] states (B + K rows of H x 6: the targets,
 * then the candidates; backward differences), `node_valid` (B x H) and `nb_valid` (K x H)
 * bytes, `mask` (B x K bytes, or NULL: candidate k may be a neighbour of target b), `nb_type`
 * (K, edge type in [0, E], E = none), `lut` (2^H x H) the modulating filter's weight of every
 * edge pattern, `scale` (6) the state scales. Heading frame (when `heading_normalise`): +x =
 * the last velocity, or the displacement over the observed history when slower than
 * `min_speed`, or the world's x axis. Outputs: `rot` (B x 2 x 2, local -> world), `node_in`
 * (B x H x 7: scaled local states and the observed flag), `edges` (B x E x H x 12: the node
 * state and the filter-weighted sum of the neighbours' states, both local and scaled),
 * `edge_any` (B x E), `v_now` (B x 2, local). Neighbour sums are accumulated in double
 * relative to the target's position (the reference sums world coordinates in float32 and
 * subtracts the weight total times the origin: the same value, exact here). */
void gp3_scene_inputs(long b, long k, long h, long e, const float *st, const uint8_t *node_valid,
                      const uint8_t *nb_valid, const uint8_t *mask, const long *nb_type,
                      const float *lut, const float *scale, float radius, int heading_normalise,
                      float min_speed, float dt, float *rot, float *node_in, float *edges,
                      float *edge_any, float *v_now) {
    const float r2 = radius * radius;
    float inv[6];
    for (int q = 0; q < 6; ++q) inv[q] = scale[q];
    double acc[e * h * 6 + 1], wsum[e * h + 1];
    for (long i = 0; i < b; ++i) {
        const float *si = st + i * h * 6;
        const uint8_t *vi = node_valid + i * h;
        float ox = si[(h - 1) * 6], oy = si[(h - 1) * 6 + 1];
        float vx = si[(h - 1) * 6 + 2], vy = si[(h - 1) * 6 + 3];
        float c = 1.0f, s = 0.0f;
        if (heading_normalise) {
            long nv = 0;
            for (long t = 0; t < h; ++t) nv += vi[t] ? 1 : 0;
            if (nv < 1) nv = 1;
            long first = h - nv;
            if (first < 0) first = 0;
            float dx = ox - si[first * 6], dy = oy - si[first * 6 + 1];
            float speed = sqrtf(vx * vx + vy * vy), dn = sqrtf(dx * dx + dy * dy);
            float hx = 1.0f, hy = 0.0f;
            if (speed >= min_speed) { hx = vx; hy = vy; }
            else if (dn >= min_speed * dt) { hx = dx; hy = dy; }
            float nrm = sqrtf(hx * hx + hy * hy);
            if (nrm < 1e-9f) nrm = 1e-9f;
            c = hx / nrm;
            s = hy / nrm;
        }
        float *ri = rot + i * 4;
        ri[0] = c; ri[1] = -s; ri[2] = s; ri[3] = c;
        v_now[2 * i] = c * vx + s * vy;
        v_now[2 * i + 1] = c * vy - s * vx;
        /* node states, local and scaled */
        float *ni = node_in + i * h * 7;
        for (long t = 0; t < h; ++t) {
            const float *x = si + t * 6;
            float *o = ni + t * 7;
            for (int q = 0; q < 3; ++q) {
                float px = x[2 * q] - (q == 0 ? ox : 0.0f), py = x[2 * q + 1] - (q == 0 ? oy : 0.0f);
                o[2 * q] = (px * c + py * s) / inv[2 * q];
                o[2 * q + 1] = (py * c - px * s) / inv[2 * q + 1];
            }
            o[6] = vi[t] ? 1.0f : 0.0f;
        }
        /* edges: raw pattern per candidate -> filter weights -> weighted sums per type */
        for (long q = 0; q < e * h * 6; ++q) acc[q] = 0.0;
        for (long q = 0; q < e * h; ++q) wsum[q] = 0.0;
        for (long j = 0; j < k; ++j) {
            long ty = nb_type[j];
            if (ty < 0 || ty >= e || (mask && !mask[i * k + j])) continue;
            const float *sj = st + (b + j) * h * 6;
            const uint8_t *vj = nb_valid + j * h;
            long code = 0;
            for (long t = 0; t < h; ++t) {
                float ddx = sj[t * 6] - si[t * 6], ddy = sj[t * 6 + 1] - si[t * 6 + 1];
                ddx = ddx * ddx;
                ddy = ddy * ddy;
                if (vi[t] && vj[t] && ddx + ddy <= r2) code |= 1L << t;
            }
            if (!code) continue;
            const float *wl = lut + code * h;
            for (long t = 0; t < h; ++t) {
                float wt = wl[t];
                if (wt == 0.0f) continue;
                double *a = acc + (ty * h + t) * 6;
                const float *x = sj + t * 6;
                a[0] += (double)wt * ((double)x[0] - (double)ox);
                a[1] += (double)wt * ((double)x[1] - (double)oy);
                for (int q = 2; q < 6; ++q) a[q] += (double)wt * (double)x[q];
                wsum[ty * h + t] += wt;
            }
        }
        for (long ty = 0; ty < e; ++ty) {
            double any = 0.0;
            for (long t = 0; t < h; ++t) {
                float *o = edges + ((i * e + ty) * h + t) * 12;
                const float *nn = ni + t * 7;
                for (int q = 0; q < 6; ++q) o[q] = nn[q];
                const double *a = acc + (ty * h + t) * 6;
                for (int q = 0; q < 3; ++q) {
                    float px = (float)a[2 * q], py = (float)a[2 * q + 1];
                    o[6 + 2 * q] = (px * c + py * s) / inv[2 * q];
                    o[6 + 2 * q + 1] = (py * c - px * s) / inv[2 * q + 1];
                }
                any += wsum[ty * h + t];
            }
            edge_any[i * e + ty] = any > 0.0 ? 1.0f : 0.0f;
        }
    }
}

/* Combination of the modes and the world frame, per target b (FastInference.finish): p(z|x)
 * renormalised over its k modes (softmax of `log_p`), the most likely trajectory (mode 0, or
 * with `expected` the probability-weighted mean of the modes with sigma = sqrt(sum_m w_m
 * (sigma_m^2 + |mu_m - mean|^2 / 2))), and the mean and the modes rotated by `rot` (2 x 2,
 * local -> world) and shifted by `origin`. `mu` (b x k x T x 2), `sig` (b x k x T) local;
 * writes `world` (b x (k + 1) x T x 2: the most likely trajectory, then the modes),
 * `ml_sig` (b x T), `prob` (b x k). */
void gp3_finish(long b, long k, long t_len, int expected, const float *mu, const float *sig,
                const float *log_p, const float *origin, const float *rot, float *world,
                float *ml_sig, float *prob) {
    float w[k];
    for (long i = 0; i < b; ++i) {
        const float *lp = log_p + i * k;
        float mx = lp[0], tot = 0.0f;
        for (long m = 1; m < k; ++m) mx = lp[m] > mx ? lp[m] : mx;
        for (long m = 0; m < k; ++m) { w[m] = fexp(lp[m] - mx); tot += w[m]; }
        for (long m = 0; m < k; ++m) { w[m] /= tot; prob[i * k + m] = w[m]; }
        const float *r = rot + i * 4, ox = origin[2 * i], oy = origin[2 * i + 1];
        const float *mi = mu + i * k * t_len * 2, *si = sig + i * k * t_len;
        float *wo = world + i * (k + 1) * t_len * 2;
        for (long t = 0; t < t_len; ++t) {
            float mxl, myl, s;
            if (!expected || k == 1) {
                mxl = mi[t * 2];
                myl = mi[t * 2 + 1];
                s = si[t];
            } else {
                mxl = 0.0f;
                myl = 0.0f;
                for (long m = 0; m < k; ++m) {
                    mxl += w[m] * mi[(m * t_len + t) * 2];
                    myl += w[m] * mi[(m * t_len + t) * 2 + 1];
                }
                float v = 0.0f;
                for (long m = 0; m < k; ++m) {
                    float dx = mi[(m * t_len + t) * 2] - mxl, dy = mi[(m * t_len + t) * 2 + 1] - myl;
                    float sm = si[m * t_len + t];
                    v += w[m] * (sm * sm + (dx * dx + dy * dy) / 2.0f);
                }
                s = sqrtf(v);
            }
            ml_sig[i * t_len + t] = s;
            wo[t * 2] = ox + r[0] * mxl + r[1] * myl;
            wo[t * 2 + 1] = oy + r[2] * mxl + r[3] * myl;
        }
        for (long m = 0; m < k; ++m)
            for (long t = 0; t < t_len; ++t) {
                float lx = mi[(m * t_len + t) * 2], ly = mi[(m * t_len + t) * 2 + 1];
                float *o = wo + ((m + 1) * t_len + t) * 2;
                o[0] = ox + r[0] * lx + r[1] * ly;
                o[1] = oy + r[2] * lx + r[3] * ly;
            }
    }
}

