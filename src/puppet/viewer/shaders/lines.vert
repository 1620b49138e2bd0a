#version 330
// Polylines: the recorded handle path and the drop line from handle to shadow.
uniform mat4 u_view_proj;

in vec3 in_position;
in vec3 in_color;

out vec3 v_color;

void main() {
    v_color = in_color;
    gl_Position = u_view_proj * vec4(in_position, 1.0);
}
