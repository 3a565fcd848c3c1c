#version 430
// Reconstruction of the display table on the GPU (see brdfedit/render/gpu_reconstruct.py).
// One invocation per MERL grid entry i = (θh·90 + θd)·180 + φd writes texel i of an
// RGBA float buffer laid out as the 3-D texture (φd fastest), which is then copied into
// the texture on the GPU (a storage-buffer write plus that copy is faster than
// imageStore on Mesa's llvmpipe). The arrays are planar float32 on the whole grid, as in
// brdfedit.space.FastReconstructor, uploaded once per material; an edit only changes
// the 15 coefficients and the residual share.
//   relative (PLAIN 0): ρ = max(ρ_src + expm1(Δ)·(ρ_src + ε/w), 0),
//                       Δ = c·q − (1 − weight)·r
//   plain    (PLAIN 1): ρ = max(exp(c·q + μ)·A − B, 0)
layout(local_size_x = 256) in;

const int N = 90 * 90 * 180;
const int K = 5;

layout(std430, binding = 0) readonly buffer Basis { float basis[]; };     // K × N
layout(std430, binding = 1) readonly buffer Scale { float scale[]; };     // 3 × N: ρ_src + ε/w | A
layout(std430, binding = 2) readonly buffer Base { float base[]; };       // 3 × N: ρ_src | B
layout(std430, binding = 3) readonly buffer Residual { float resid[]; };  // 3 × N: r | μ
layout(std430, binding = 5) writeonly buffer Table { vec4 table[]; };  // N texels

uniform float u_coef[3 * K];   // row-major (channel, component)
uniform float u_drop;          // 1 − residual weight

// expm1 without the cancellation of exp(x) − 1 near 0 (a 5-term series there).
float expm1_accurate(float x) {
    if (abs(x) < 1.0e-2) {
        return x * (1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0)))));
    }
    return exp(x) - 1.0;
}

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= N) {
        return;
    }
    float q[K];
    for (int k = 0; k < K; ++k) {
        q[k] = basis[k * N + i];
    }
    vec3 rgb;
    for (int c = 0; c < 3; ++c) {
        float d = 0.0;
        for (int k = 0; k < K; ++k) {
            d += u_coef[c * K + k] * q[k];
        }
#if PLAIN
        float v = exp(d + resid[i]) * scale[i] - base[i];
#else
        if (u_drop != 0.0) {
            d -= u_drop * resid[c * N + i];
        }
        float v = base[c * N + i] + expm1_accurate(d) * scale[c * N + i];
#endif
        rgb[c] = clamp(v, 0.0, 1.0e30);
    }
    table[i] = vec4(rgb, 1.0);
}
