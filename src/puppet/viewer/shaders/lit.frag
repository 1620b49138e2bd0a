#version 330
// Readable solid shading: a key light, a sky/ground hemisphere fill, a little
// specular and a rim so silhouettes separate from the ground.
uniform vec3 u_eye;
uniform vec3 u_light_dir;       // towards the light, world space

in vec3 v_world;
in vec3 v_normal;
in vec3 v_color;

out vec4 f_color;

void main() {
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_eye - v_world);
    if (dot(n, v) < 0.0) {
        n = -n;
    }
    vec3 l = normalize(u_light_dir);
    float diffuse = max(dot(n, l), 0.0);
    float hemi = 0.5 + 0.5 * n.y;
    float spec = pow(max(dot(n, normalize(l + v)), 0.0), 40.0) * 0.22;
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.12;
    vec3 c = v_color * (0.22 + 0.23 * hemi + 0.62 * diffuse) + vec3(spec + rim);
    f_color = vec4(clamp(c, 0.0, 1.0), 1.0);
}
