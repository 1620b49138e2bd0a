#version 330
// Instanced spheres: the handle and the key balls (one instance each).
uniform mat4 u_view_proj;
uniform int u_flatten;          // 1 in the shadow pass: a flat disc on the ground
uniform float u_shadow_height;

in vec3 in_position;            // unit sphere
in vec3 in_normal;
in vec3 in_center;              // per instance
in float in_radius;
in vec3 in_color;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_color;

void main() {
    vec3 world = in_center + in_position * in_radius;
    if (u_flatten == 1) {
        world.y = u_shadow_height;
    }
    v_world = world;
    v_normal = in_normal;
    v_color = in_color;
    gl_Position = u_view_proj * vec4(world, 1.0);
}
