// Tabulated isotropic BRDF on the MERL grid (DESIGN §2), from a float32 3D texture:
// x = φd (180, repeats), y = θd (90, clamps), z = θh (90, clamps), RGB physical values.
uniform sampler3D u_brdf;

// BRDF value for incoming wi and outgoing wo around the unit normal n (world space).
// Needs no tangent frame: the table is isotropic, so φd is measured in the half
// vector's frame whose x axis is the direction away from n.
vec3 merl_eval(vec3 n, vec3 wi, vec3 wo) {
    if (dot(n, wi) <= 0.0 || dot(n, wo) <= 0.0) return vec3(0.0);
    vec3 h = normalize(wi + wo);
    float cos_h = dot(n, h);
    // atan of |n×h| and n·h: acos(n·h) quantises the first, 0.01°-wide θh bins.
    float theta_h = atan(length(cross(n, h)), cos_h);
    float theta_d = atan(length(cross(wi, h)), dot(wi, h));
    vec3 n_perp = n - h * cos_h;
    float len = length(n_perp);
    vec3 ex;
    if (len > 1e-7) {
        ex = -n_perp / len;
    } else {
        vec3 b;
        basis(h, ex, b);  // θh = 0: φd is irrelevant by isotropy
    }
    vec3 ey = cross(h, ex);
    float phi_d = atan(dot(wi, ey), dot(wi, ex));
    if (phi_d < 0.0) phi_d += PI;  // reciprocity folds φd into [0, π)
    // Continuous bin coordinates; bin i's sample sits at coordinate i (its start),
    // hence the half-texel shift. θ coordinates clamp to the first/last sample so the
    // filter never reaches across an edge; φd wraps through the REPEAT mode.
    float uh = clamp(sqrt(theta_h * (2.0 / PI)) * 90.0, 0.0, 89.0);
    float ud = clamp(theta_d * (2.0 / PI) * 90.0, 0.0, 89.0);
    float up = phi_d * (180.0 / PI);
    vec3 tc = vec3((up + 0.5) / 180.0, (ud + 0.5) / 90.0, (uh + 0.5) / 90.0);
    return max(texture(u_brdf, tc).rgb, vec3(0.0));
}
