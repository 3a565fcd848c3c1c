#version 430
// The profile the sampling lobe is fitted to (brdfedit.render.texture.fit_lobe): per θh,
// the mean of R, G, B over θd < 10 bins and all φd. One work group per θh bin.
layout(local_size_x = 256) in;

layout(std430, binding = 5) readonly buffer Table { vec4 table[]; };  // as the 3-D texture
layout(std430, binding = 4) writeonly buffer Profile { float profile[]; };

const int N_PHI = 180;
const int N_THETA_D = 10;
shared float partial[256];

void main() {
    int theta_h = int(gl_WorkGroupID.x);
    int t = int(gl_LocalInvocationID.x);
    float sum = 0.0;
    for (int j = t; j < N_PHI * N_THETA_D; j += 256) {
        vec4 v = table[theta_h * (90 * N_PHI) + j];  // θd = j / 180 < 10, φd = j % 180
        sum += v.r + v.g + v.b;
    }
    partial[t] = sum;
    barrier();
    for (int stride = 128; stride > 0; stride >>= 1) {
        if (t < stride) {
            partial[t] += partial[t + stride];
        }
        barrier();
    }
    if (t == 0) {
        profile[theta_h] = partial[0] / float(3 * N_PHI * N_THETA_D);
    }
}
