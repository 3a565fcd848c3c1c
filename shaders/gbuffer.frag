#version 330 core
// Geometry pass: world position and a shading normal facing the viewer.
uniform vec3 u_eye;
uniform vec3 u_forward;
uniform int u_ortho;
in vec3 v_position;
in vec3 v_normal;
layout(location = 0) out vec4 o_position;
layout(location = 1) out vec4 o_normal;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;  // double-sided: shade the side that is seen
    vec3 wo = u_ortho == 1 ? -u_forward : normalize(u_eye - v_position);
    // Interpolated normals can face away near silhouettes; tilt them towards the eye.
    float c = dot(n, wo);
    if (c < 1e-3) n = normalize(n + (1e-3 - c) * wo);
    o_position = vec4(v_position, 1.0);
    o_normal = vec4(n, 0.0);
}
