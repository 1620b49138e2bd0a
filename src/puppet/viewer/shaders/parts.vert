#version 330
// Rigid character parts: every vertex is carried by its joint's world matrix.
// u_joints holds 5 texels per joint (row = joint): the 4 matrix columns, then a
// highlight tint (rgb, amount) for selection, hover and distorted joints.
uniform mat4 u_view_proj;
uniform sampler2D u_joints;
uniform int u_flatten;          // 1 in the shadow pass: drop every vertex onto the ground
uniform float u_shadow_height;
uniform vec3 u_shadow_dir;        // direction towards the light that casts the shadow

in vec3 in_position;
in vec3 in_normal;
in vec3 in_color;
in int in_joint;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_color;

void main() {
    mat4 m = mat4(
        texelFetch(u_joints, ivec2(0, in_joint), 0),
        texelFetch(u_joints, ivec2(1, in_joint), 0),
        texelFetch(u_joints, ivec2(2, in_joint), 0),
        texelFetch(u_joints, ivec2(3, in_joint), 0));
    vec4 tint = texelFetch(u_joints, ivec2(4, in_joint), 0);
    vec4 world = m * vec4(in_position, 1.0);
    if (u_flatten == 1) {
        // Slide along the light direction down to the ground.
        world.xz -= u_shadow_dir.xz * (world.y - u_shadow_height) / max(u_shadow_dir.y, 0.05);
        world.y = u_shadow_height;
    }
    v_world = world.xyz;
    v_normal = mat3(m) * in_normal;
    v_color = mix(in_color, tint.rgb, tint.a);
    gl_Position = u_view_proj * world;
}
