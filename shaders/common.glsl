// Shared constants, hashing and low-discrepancy sequences.
const float PI = 3.14159265358979323846;
const float INV_PI = 0.31830988618379067154;

// Integer hash (a PCG output permutation): decorrelates pixels and dimensions.
uint hash_u32(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

float u32_to_unit(uint x) {
    return float(x >> 8u) * (1.0 / 16777216.0);  // [0, 1), never 1
}

// Roberts' R2 / R3 sequences in 32-bit fixed point (exact for any index), shifted
// per pixel by a random offset (Cranley-Patterson rotation).
vec2 r2_sample(uint index, uvec2 offset) {
    uvec2 x = uvec2(3242174889u, 2447445414u) * index + offset;
    return vec2(u32_to_unit(x.x), u32_to_unit(x.y));
}

vec3 r3_sample(uint index, uvec3 offset) {
    uvec3 x = uvec3(3518319155u, 2882110345u, 2360945575u) * index + offset;
    return vec3(u32_to_unit(x.x), u32_to_unit(x.y), u32_to_unit(x.z));
}

// Orthonormal basis (t, b) around a unit normal n, branch-free except for the sign.
void basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}
