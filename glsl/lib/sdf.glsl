// Sphere tracing of signed-distance shapes, each inside its bounding sphere.
// The hit test is relative to the distance travelled (u_sdf_rel_eps * t) plus
// the scene's absolute epsilon, so it holds both near and at large distances.

uniform int u_sdf_max_steps;
uniform float u_sdf_rel_eps;

float sdf_torus(vec3 p, float major, float minor) {
    vec2 q = vec2(length(p.xz) - major, p.y);
    return length(q) - minor;
}

// Distance estimate of the power-N Mandelbulb (bulb axis along +Y), bailout 2.
float sdf_mandelbulb(vec3 p, float power, int iterations) {
    vec3 c = p.xzy;
    vec3 z = c;
    float dr = 1.0;
    float r = length(z);
    for (int i = 0; i < iterations; ++i) {
        if (r > 2.0) break;
        float rs = max(r, 1e-12);
        float theta = acos(clamp(z.z / rs, -1.0, 1.0)) * power;
        float phi = atan(z.y, z.x) * power;
        dr = pow(rs, power - 1.0) * power * dr + 1.0;
        float zr = pow(rs, power);
        z = zr * vec3(sin(theta) * cos(phi), sin(phi) * sin(theta), cos(theta)) + c;
        r = length(z);
    }
    return 0.5 * log(max(r, 1e-12)) * r / dr;
}

float sdf_object(Object o, vec3 p) {
    vec3 q = p - o.a.xyz;
#ifdef HAS_TORUS
    if (o.info.x == SHAPE_TORUS) return sdf_torus(q, o.a.w, o.b.x);
#endif
#ifdef HAS_MANDELBULB
    if (o.info.x == SHAPE_MANDELBULB) return sdf_mandelbulb(q / o.a.w, o.b.x, int(o.b.y)) * o.a.w;
#endif
    return INF;
}

float sdf_bound_radius(Object o) {
    if (o.info.x == SHAPE_TORUS) return o.a.w + o.b.x;
    return 1.25 * o.a.w;      // the Mandelbulb lies within |p| < 1.2 for power 8
}

vec3 sdf_normal(Object o, vec3 p, float h) {
    // Tetrahedral central differences: four evaluations instead of six.
    const vec2 k = vec2(1.0, -1.0);
    return normalize(k.xyy * sdf_object(o, p + k.xyy * h) + k.yyx * sdf_object(o, p + k.yyx * h) +
                     k.yxy * sdf_object(o, p + k.yxy * h) + k.xxx * sdf_object(o, p + k.xxx * h));
}

bool march_sdf(Object o, vec3 ro, vec3 rd, float tmax, out float t, out vec3 n) {
    vec3 oc = ro - o.a.xyz;
    float radius = sdf_bound_radius(o);
    float b = dot(oc, rd);
    float c = dot(oc, oc) - radius * radius;
    float disc = b * b - c;
    if (disc < 0.0) return false;
    disc = sqrt(disc);
    float t0 = max(-b - disc, 0.0);
    float t1 = min(-b + disc, tmax);
    t = t0;
    for (int i = 0; i < u_sdf_max_steps && t < t1; ++i) {
        vec3 p = ro + t * rd;
        float d = sdf_object(o, p);
        // A quarter of the ray offset (lib/scene.glsl), so a ray leaving the surface does not hit it again.
        float eps = 0.25 * u_scene_eps + u_sdf_rel_eps * t;
        if (abs(d) < eps) {
            n = sdf_normal(o, p, max(eps, 1e-5 * o.a.w));
            return true;
        }
        t += max(d, 0.5 * eps);
    }
    return false;
}
