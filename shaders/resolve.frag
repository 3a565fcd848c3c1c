#version 330 core
// Accumulation → picture: mean of the passes, background behind the object, then
// (display mode) exposure, tone curve and sRGB; (linear mode) plain radiance.
#include "common.glsl"
#include "environment.glsl"

uniform sampler2D u_accum;
uniform float u_inv_passes;
uniform int u_background;     // composite the environment behind the object
uniform int u_linear;         // 1: output linear radiance, premultiplied, alpha = coverage
uniform float u_exposure_scale;
uniform int u_curve;          // 0 linear, 1 filmic
uniform mat4 u_inv_view_proj;
in vec2 v_uv;
out vec4 o_color;

vec3 tone(vec3 x) {
    x = max(x, vec3(0.0));
    if (u_curve == 1) return clamp(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
    return min(x, vec3(1.0));
}

vec3 srgb(vec3 v) {
    v = clamp(v, 0.0, 1.0);
    vec3 lo = 12.92 * v;
    vec3 hi = 1.055 * pow(v, vec3(1.0 / 2.4)) - 0.055;
    return mix(hi, lo, lessThanEqual(v, vec3(0.0031308)));
}

void main() {
    vec4 acc = texture(u_accum, v_uv) * u_inv_passes;
    float cover = clamp(acc.a, 0.0, 1.0);
    vec3 color = acc.rgb;
    float alpha = cover;
    if (u_background == 1) {
        vec4 ndc = vec4(v_uv * 2.0 - 1.0, -1.0, 1.0);
        vec4 near = u_inv_view_proj * ndc;
        vec4 far = u_inv_view_proj * vec4(ndc.xy, 1.0, 1.0);
        vec3 dir = normalize(far.xyz / far.w - near.xyz / near.w);
        color += (1.0 - cover) * env_background(dir);
        alpha = 1.0;
    }
    if (u_linear == 1) {
        o_color = vec4(color, alpha);
        return;
    }
    // Straight (not premultiplied) alpha for transparent pictures.
    if (u_background == 0) color = cover > 0.0 ? color / cover : vec3(0.0);
    o_color = vec4(srgb(tone(color * u_exposure_scale)), alpha);
}
