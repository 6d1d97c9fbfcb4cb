/* The recurrence of a one-layer GRU (PyTorch's gates r, z, n) over a batch of windows, forward and backward,
 * for MQL's context encoders on CPU (sb3_meta/mql/native_gru.py compiles it on first use and calls it through
 * ctypes; the input projections and the weight gradients are single matrix products done by torch).
 *
 * Per step: gh = h W_hh^T + b_hh, r = s(gi_r + gh_r), z = s(gi_z + gh_z), n = tanh(gi_n + r * gh_n),
 * h' = (1 - z) n + z h, with s the logistic function and h_0 = 0 (the equations of torch.nn.GRU).
 * Compiled without -ffast-math (FMA contraction allowed): a NaN in the input comes out as NaN.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

/* exp(x) for float, written so that loops calling it vectorize without -ffast-math: clamp, x = n ln2 + r with
 * |r| <= ln2 / 2, a degree-6 Taylor polynomial for exp(r) (relative error < 2e-7), and 2^n from the exponent
 * bits. The integer n is read from the bits of the rounding sum in unsigned arithmetic (defined for every input,
 * NaN included: NaN fails both clamps, its p is NaN and so is the result). */
static inline float exp_(float x) {
    const float shift = 12582912.0f; /* 1.5 * 2^23: adding it rounds to an integer kept in the low mantissa bits */
    x = x > 88.0f ? 88.0f : x;
    x = x < -87.0f ? -87.0f : x;
    float rounded = x * 1.44269504f + shift;
    float n = rounded - shift;
    float r = x - n * 0.693145752f - n * 1.42860677e-6f;
    float p = 1.0f + r * (1.0f + r * (0.5f + r * (0.166666672f + r * (0.0416666679f + r * (0.00833333377f + r * 0.00138888892f)))));
    uint32_t rounded_bits, shift_bits = 0x4B400000u; /* the bits of shift */
    memcpy(&rounded_bits, &rounded, sizeof rounded_bits);
    uint32_t bits = (rounded_bits - shift_bits + 127u) << 23; /* (n + 127) << 23, n in [-126, 127] after the clamps */
    float scale;
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}

/* Layouts put the batch last so that every inner loop runs over B contiguous floats.
 * gi: (T, 3U, B) input projections x W_ih^T + b_ih; w_hh: (3U, U); b_hh: (3U); gh: (3U, B) scratch.
 * hs: (U, T + 1, B) hidden states, hs[:, 0] = 0; saved: (T, 4U, B) = r, z, n, gh_n of each step.
 * Zero recurrent weights are skipped (the block-diagonal weights of fused encoders are mostly zeros), so a NaN in
 * one hidden unit does not reach units that only a zero weight connects it to (nn.GRU's 0 * NaN would). */
void gru_forward(long B, long T, long U, const float *restrict gi, const float *restrict w_hh,
                 const float *restrict b_hh, float *restrict hs, float *restrict saved, float *restrict gh) {
    long G = 3 * U, S = (T + 1) * B; /* S: stride of a hidden unit in hs */
    for (long k = 0; k < U; k++) memset(hs + k * S, 0, sizeof(float) * B);
    for (long t = 0; t < T; t++) {
        const float *restrict h = hs + t * B; /* unit k of step t at h + k * S */
        const float *restrict g = gi + t * G * B;
        float *restrict s = saved + t * 4 * U * B;
        for (long j = 0; j < G; j++) {
            float *restrict out = gh + j * B;
            float bias = b_hh[j];
            for (long b = 0; b < B; b++) out[b] = bias;
            for (long k = 0; k < U; k++) {
                float w = w_hh[j * U + k];
                if (w == 0.0f) continue;
                const float *restrict hk = h + k * S;
                for (long b = 0; b < B; b++) out[b] += w * hk[b];
            }
        }
        for (long k = 0; k < U; k++) {
            const float *restrict gr = g + k * B, *restrict gz = g + (U + k) * B, *restrict gn = g + (2 * U + k) * B;
            const float *restrict hr = gh + k * B, *restrict hz = gh + (U + k) * B, *restrict hn = gh + (2 * U + k) * B;
            const float *restrict hk = h + k * S;
            float *restrict sr = s + k * B, *restrict sz = s + (U + k) * B, *restrict sn = s + (2 * U + k) * B;
            float *restrict shn = s + (3 * U + k) * B, *restrict out = hs + k * S + (t + 1) * B;
            for (long b = 0; b < B; b++) {
                float r = 1.0f / (1.0f + exp_(-(gr[b] + hr[b])));
                float z = 1.0f / (1.0f + exp_(-(gz[b] + hz[b])));
                float n = 2.0f / (1.0f + exp_(-2.0f * (gn[b] + r * hn[b]))) - 1.0f; /* tanh */
                sr[b] = r;
                sz[b] = z;
                sn[b] = n;
                shn[b] = hn[b];
                out[b] = (1.0f - z) * n + z * hk[b];
            }
        }
    }
}

/* dh: (U, B) gradient of the final hidden state, overwritten (it carries dL/dh_t back); dprev: (U, B) scratch.
 * dgi: (T, 3U, B) and dgh: (3U, T, B), the gradients of the pre-activations gi and gh = h W_hh^T + b_hh (the
 * caller gets dW_hh = dgh hs[:, :T]^T and db_hh from them with one matrix product and one sum). */
void gru_backward(long B, long T, long U, const float *restrict w_hh, const float *restrict hs,
                  const float *restrict saved, float *restrict dh, float *restrict dprev, float *restrict dgi,
                  float *restrict dgh) {
    long G = 3 * U, S = (T + 1) * B;
    for (long t = T - 1; t >= 0; t--) {
        const float *restrict h = hs + t * B;
        const float *restrict s = saved + t * 4 * U * B;
        float *restrict di = dgi + t * G * B;
        float *restrict dr_ = dgh + t * B; /* gate j of step t at dr_ + j * T * B */
        for (long k = 0; k < U; k++) {
            const float *restrict sr = s + k * B, *restrict sz = s + (U + k) * B, *restrict sn = s + (2 * U + k) * B;
            const float *restrict shn = s + (3 * U + k) * B, *restrict hk = h + k * S;
            const float *restrict d = dh + k * B;
            float *restrict ir = di + k * B, *restrict iz = di + (U + k) * B, *restrict in = di + (2 * U + k) * B;
            float *restrict rr = dr_ + k * T * B, *restrict rz = dr_ + (U + k) * T * B;
            float *restrict rn = dr_ + (2 * U + k) * T * B;
            float *restrict p = dprev + k * B;
            for (long b = 0; b < B; b++) {
                float r = sr[b], z = sz[b], n = sn[b];
                float dn = d[b] * (1.0f - z) * (1.0f - n * n);
                float dz = d[b] * (hk[b] - n) * z * (1.0f - z);
                float dr = dn * shn[b] * r * (1.0f - r);
                ir[b] = dr;
                iz[b] = dz;
                in[b] = dn;
                rr[b] = dr;
                rz[b] = dz;
                rn[b] = dn * r;
                p[b] = d[b] * z;
            }
        }
        for (long j = 0; j < G; j++) {
            const float *restrict g = dr_ + j * T * B;
            for (long k = 0; k < U; k++) {
                float w = w_hh[j * U + k];
                if (w == 0.0f) continue;
                float *restrict p = dprev + k * B;
                for (long b = 0; b < B; b++) p[b] += w * g[b];
            }
        }
        memcpy(dh, dprev, sizeof(float) * U * B);
    }
}
