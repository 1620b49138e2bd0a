#version 330
// The ground: one large quad in the y = 0 plane around u_center.
uniform mat4 u_view_proj;
uniform vec3 u_center;
uniform float u_extent;

in vec2 in_corner;              // (+-1, +-1)

out vec3 v_world;

void main() {
    v_world = vec3(u_center.x + in_corner.x * u_extent, 0.0, u_center.z + in_corner.y * u_extent);
    gl_Position = u_view_proj * vec4(v_world, 1.0);
}
