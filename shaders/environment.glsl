// Lat-long environment: radiance lookup and importance sampling (see environments.py).
uniform sampler2D u_env;        // RGB radiance, row 0 = zenith
uniform sampler2D u_env_pdf;    // density over [0,1]^2 per texel
uniform sampler2D u_env_marg;   // (H+1) x 1 marginal CDF over rows
uniform sampler2D u_env_cond;   // (W+1) x H conditional CDFs
uniform ivec2 u_env_size;       // (W, H)
uniform mat3 u_env_rot;         // world -> environment frame

vec2 dir_to_uv(vec3 d) {
    float v = acos(clamp(d.y, -1.0, 1.0)) * INV_PI;
    float u = atan(d.x, -d.z) * (0.5 * INV_PI) + 0.5;
    return vec2(u, v);
}

vec3 uv_to_dir(vec2 uv) {
    float theta = uv.y * PI;
    float phi = 2.0 * PI * (uv.x - 0.5);
    float st = sin(theta);
    return vec3(st * sin(phi), cos(theta), -st * cos(phi));
}

ivec2 env_texel(vec2 uv) {
    return clamp(ivec2(floor(uv * vec2(u_env_size))), ivec2(0), u_env_size - 1);
}

// Radiance for lighting: piecewise constant per texel, like the sampling density, so
// that radiance / density stays bounded (a filtered lookup next to the sun would not).
vec3 env_radiance(vec3 world_dir) {
    return texelFetch(u_env, env_texel(dir_to_uv(u_env_rot * world_dir)), 0).rgb;
}

// Radiance for the visible background: filtered.
vec3 env_background(vec3 world_dir) {
    return texture(u_env, dir_to_uv(u_env_rot * world_dir)).rgb;
}

float env_pdf_uv(vec2 uv) {
    return texelFetch(u_env_pdf, env_texel(uv), 0).r;
}

// Solid-angle density of sampling world_dir.
float env_pdf(vec3 world_dir) {
    vec2 uv = dir_to_uv(u_env_rot * world_dir);
    float st = sin(uv.y * PI);
    if (st <= 1e-6) return 0.0;
    return env_pdf_uv(uv) / (2.0 * PI * PI * st);
}

// Largest i in [0, n-1] with cdf[i] <= x, cdf read from row `row` of `tex`.
int cdf_search(sampler2D tex, int row, int n, float x) {
    int lo = 0;
    int hi = n - 1;
    while (lo < hi) {
        int mid = (lo + hi + 1) >> 1;
        if (texelFetch(tex, ivec2(mid, row), 0).r <= x) lo = mid; else hi = mid - 1;
    }
    return lo;
}

// Sample a world direction proportionally to luminance * sin(theta); returns its
// solid-angle density in pdf (0 when the sample is unusable) and its radiance.
vec3 env_sample(vec2 xi, out float pdf, out vec3 radiance) {
    int w = u_env_size.x;
    int h = u_env_size.y;
    int y = cdf_search(u_env_marg, 0, h, xi.y);
    float c0 = texelFetch(u_env_marg, ivec2(y, 0), 0).r;
    float c1 = texelFetch(u_env_marg, ivec2(y + 1, 0), 0).r;
    float dv = clamp((xi.y - c0) / max(c1 - c0, 1e-30), 0.0, 1.0);
    int x = cdf_search(u_env_cond, y, w, xi.x);
    float d0 = texelFetch(u_env_cond, ivec2(x, y), 0).r;
    float d1 = texelFetch(u_env_cond, ivec2(x + 1, y), 0).r;
    float du = clamp((xi.x - d0) / max(d1 - d0, 1e-30), 0.0, 1.0);
    vec2 uv = vec2((float(x) + du) / float(w), (float(y) + dv) / float(h));
    float st = sin(uv.y * PI);
    float p_uv = texelFetch(u_env_pdf, ivec2(x, y), 0).r;
    pdf = st > 1e-6 ? p_uv / (2.0 * PI * PI * st) : 0.0;
    radiance = texelFetch(u_env, ivec2(x, y), 0).rgb;  // the sampled texel, no round trip
    return transpose(u_env_rot) * uv_to_dir(uv);
}
