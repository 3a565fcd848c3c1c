// BRDF sampling: a mixture of a cosine lobe and a GGX half-vector lobe (fitted per
// material in texture.py), probability u_lobe_spec for the GGX part.
uniform float u_lobe_alpha;
uniform float u_lobe_spec;

float ggx_d(float cos_h, float alpha) {
    float a2 = alpha * alpha;
    float t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    return a2 / (PI * t * t);
}

// Solid-angle density of sampling wi given wo.
float lobe_pdf(vec3 n, vec3 wo, vec3 wi) {
    float ci = dot(n, wi);
    if (ci <= 0.0) return 0.0;
    vec3 h = normalize(wi + wo);
    float ch = dot(n, h);
    float oh = dot(wo, h);
    float p_spec = (ch > 0.0 && oh > 0.0) ? ggx_d(ch, u_lobe_alpha) * ch / (4.0 * oh) : 0.0;
    return (1.0 - u_lobe_spec) * ci * INV_PI + u_lobe_spec * p_spec;
}

vec3 lobe_sample(vec3 n, vec3 wo, vec3 xi, out float pdf) {
    vec3 t, b;
    basis(n, t, b);
    float phi = 2.0 * PI * xi.y;
    vec3 wi;
    if (xi.z < u_lobe_spec) {
        float a2 = u_lobe_alpha * u_lobe_alpha;
        float c2 = (1.0 - xi.x) / (1.0 + (a2 - 1.0) * xi.x);
        float ch = sqrt(max(c2, 0.0));
        float sh = sqrt(max(1.0 - c2, 0.0));
        vec3 h = normalize(t * (sh * cos(phi)) + b * (sh * sin(phi)) + n * ch);
        wi = reflect(-wo, h);
    } else {
        float r = sqrt(xi.x);
        wi = t * (r * cos(phi)) + b * (r * sin(phi)) + n * sqrt(max(1.0 - xi.x, 0.0));
    }
    pdf = lobe_pdf(n, wo, wi);
    return wi;
}
