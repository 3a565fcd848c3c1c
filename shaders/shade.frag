#version 330 core
// One progressive pass: directional lights plus image-based lighting with multiple
// importance sampling (environment sample + BRDF-lobe sample, power heuristic).
// Output (radiance, coverage) is added to the float accumulation buffer.
// Compiled per scene kind: N_LIGHTS (0..8) and ENV_ON (0/1) are defined by the
// renderer, so no dead branch runs (a software rasteriser pays for those).
#ifndef N_LIGHTS
#define N_LIGHTS 0
#endif
#ifndef ENV_ON
#define ENV_ON 1
#endif
#include "common.glsl"
#include "brdf.glsl"
#include "environment.glsl"
#include "lobe.glsl"

uniform sampler2D u_gpos;
uniform sampler2D u_gnrm;
uniform vec3 u_eye;
uniform vec3 u_forward;
uniform int u_ortho;
#if N_LIGHTS > 0
uniform vec3 u_light_dir[N_LIGHTS];
uniform vec3 u_light_rgb[N_LIGHTS];
#endif
uniform uint u_sample_base;
uniform int u_spp;
out vec4 o_color;

// Power heuristic for one sample of each strategy, written as a ratio to stay finite.
float power_weight(float p_this, float p_other) {
    if (p_other <= 0.0) return 1.0;
    float r = p_other / p_this;
    return 1.0 / (1.0 + r * r);
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 gp = texelFetch(u_gpos, px, 0);
    if (gp.w < 0.5) {
        o_color = vec4(0.0);
        return;
    }
    vec3 p = gp.xyz;
    vec3 n = normalize(texelFetch(u_gnrm, px, 0).xyz);
    vec3 wo = u_ortho == 1 ? -u_forward : normalize(u_eye - p);
    vec3 radiance = vec3(0.0);
#if N_LIGHTS > 0
    for (int i = 0; i < N_LIGHTS; ++i) {
        vec3 l = u_light_dir[i];
        float c = dot(n, l);
        if (c > 0.0) radiance += merl_eval(n, l, wo) * u_light_rgb[i] * c;
    }
#endif
#if ENV_ON
    {
        uint seed = hash_u32(uint(px.x) * 0x9E3779B9u ^ hash_u32(uint(px.y)));
        uvec2 off_env = uvec2(hash_u32(seed ^ 0x68E31DA4u), hash_u32(seed ^ 0xB5297A4Du));
        uvec3 off_lobe = uvec3(hash_u32(seed ^ 0x1B56C4E9u), hash_u32(seed ^ 0x7FEB352Du),
                               hash_u32(seed ^ 0x846CA68Bu));
        vec3 sum = vec3(0.0);
        for (int k = 0; k < u_spp; ++k) {
            uint index = u_sample_base + uint(k);
            float pe;
            vec3 le;
            vec3 wi = env_sample(r2_sample(index, off_env), pe, le);
            float ci = dot(n, wi);
            if (pe > 0.0 && ci > 0.0) {
                float pb = lobe_pdf(n, wo, wi);
                sum += merl_eval(n, wi, wo) * le * (ci * power_weight(pe, pb) / pe);
            }
            float pb;
            wi = lobe_sample(n, wo, r3_sample(index, off_lobe), pb);
            ci = dot(n, wi);
            if (pb > 0.0 && ci > 0.0) {
                float pe2 = env_pdf(wi);
                sum += merl_eval(n, wi, wo) * env_radiance(wi) * (ci * power_weight(pb, pe2) / pb);
            }
        }
        radiance += sum / float(u_spp);
    }
#endif
    o_color = vec4(radiance, 1.0);
}
