// The thesis's OpenGL 1.1 lighting combination (§6.5), in one pipeline:
//   diffuse and ambient material black, so lighting adds only specular;
//   emission = the per-vertex radiosity colour (COLOR_0, tone mapped);
//   + light map (texture environment ADD; a black 1×1 map on vertex-lit
//     surfaces, black vertex colours on light-mapped ones; the map holds
//     linear radiosity, tone mapped per pixel with the bake's operator);
//   × base texture (MODULATE; white 1×1 when there is none);
//   then the environment map as DECAL (sphere-mapped; a transparent 1×1
//   map when there is none).
// Specular is Blinn-Phong from the scene's point, spot and directional
// lights, per vertex as in GL 1.1 or per pixel.

struct Light {
    // xyz position (point, spot); w kind: 0 point, 1 spot, 2 directional.
    position: vec4<f32>,
    // xyz: spot axis or travel direction (unit); w: cos of the outer cone.
    direction: vec4<f32>,
    // rgb: radiant intensity (W/sr) or irradiance (W/m²); w: cos of the inner cone.
    strength: vec4<f32>,
};

struct Globals {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // x: tone-map scale, y: white point, z: output (0 display, 1 radiance),
    // w: specular (0 off, 1 per vertex, 2 per pixel).
    tone: vec4<f32>,
    // x: number of lights; y: lighting (0 the baked GL 1.1 combination,
    // 1 plain local lighting: Kd / π Σ E⊥ (n·l) + specular, for comparison);
    // z: 1 tone maps the linear radiosity afresh with tone.xy (an exposure
    // other than the bake's) instead of using COLOR_0; w: 1 encodes display
    // colours as sRGB here (an 8-bit target without hardware sRGB).
    counts: vec4<u32>,
};

struct Material {
    // rgb: Ks; w: Ns.
    specular: vec4<f32>,
    // rgb: Kd (plain local lighting only).
    diffuse: vec4<f32>,
    // rgb: the base texture's linear mean; the baked light already holds
    // the mean reflectance, so the texture modulates by texel / mean.
    base_mean: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var<storage, read> lights: array<Light>;
@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var base_texture: texture_2d<f32>;
@group(1) @binding(2) var light_map: texture_2d<f32>;
@group(1) @binding(3) var environment: texture_2d<f32>;
@group(1) @binding(4) var linear_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) radiosity: vec3<f32>,
    @location(4) uv: vec2<f32>,
    @location(5) light_map_uv: vec2<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) radiosity: vec3<f32>,
    @location(4) uv: vec2<f32>,
    @location(5) light_map_uv: vec2<f32>,
    @location(6) specular: vec3<f32>,
};

const PI: f32 = 3.14159265358979;

struct Lit {
    // Σ E⊥ (n·l): irradiance from the lights.
    irradiance: vec3<f32>,
    // Reflected radiance of the specular lobe.
    specular: vec3<f32>,
};

// The lights at p: the energy-normalised Blinn-Phong lobe
// Ks (Ns + 8) / (8π) (n·h)^Ns times the irradiance E⊥ (n·l) each light
// gives, and that irradiance summed. No shadows, as in fixed-function GL.
fn shade(p: vec3<f32>, n: vec3<f32>, want_irradiance: bool) -> Lit {
    var out: Lit;
    out.irradiance = vec3<f32>(0.0);
    out.specular = vec3<f32>(0.0);
    let ks = material.specular.rgb;
    let ns = material.specular.w;
    let has_specular = max(ks.r, max(ks.g, ks.b)) > 0.0;
    if (!has_specular && !want_irradiance) {
        return out;
    }
    let v = normalize(g.eye.xyz - p);
    var sum = vec3<f32>(0.0);
    for (var i = 0u; i < g.counts.x; i = i + 1u) {
        let light = lights[i];
        let kind = u32(light.position.w);
        var l: vec3<f32>;
        var e: vec3<f32>;
        if (kind == 2u) {
            l = -light.direction.xyz;
            e = light.strength.rgb;
        } else {
            let d = light.position.xyz - p;
            let r2 = max(dot(d, d), 1e-12);
            l = d * inverseSqrt(r2);
            e = light.strength.rgb / r2;
            if (kind == 1u) {
                let c = dot(light.direction.xyz, -l);
                let co = light.direction.w;
                let ci = light.strength.w;
                var t = 0.0;
                if (ci > co) {
                    t = clamp((c - co) / (ci - co), 0.0, 1.0);
                } else if (c >= co) {
                    t = 1.0;
                }
                e = e * t * t;
            }
        }
        let nl = dot(n, l);
        if (nl > 0.0) {
            out.irradiance = out.irradiance + e * nl;
            if (has_specular) {
                let h = normalize(l + v);
                let nh = max(dot(n, h), 0.0);
                sum = sum + e * nl * pow(nh, ns);
            }
        }
    }
    out.specular = ks * sum * ((ns + 8.0) / (8.0 * PI));
    return out;
}

// Plain local lighting's radiance, or 0 in the baked combination.
fn local_diffuse(lit: Lit) -> vec3<f32> {
    return material.diffuse.rgb / PI * lit.irradiance;
}

// The bake's global Reinhard operator (lightbake::ToneMapping), so that
// render-time light lands in the same display range as COLOR_0.
fn tone_map(c: vec3<f32>) -> vec3<f32> {
    let lw = dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
    if (lw <= 0.0) {
        return vec3<f32>(0.0);
    }
    let w2 = max(g.tone.y * g.tone.y, 1e-30);
    let l = lw * g.tone.x;
    let ld = l * (1.0 + l / w2) / (1.0 + l);
    return clamp(c * (ld / lw), vec3<f32>(0.0), vec3<f32>(1.0));
}

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = g.view_proj * vec4<f32>(in.position, 1.0);
    out.world = in.position;
    out.normal = in.normal;
    out.color = in.color;
    out.radiosity = in.radiosity;
    out.uv = in.uv;
    out.light_map_uv = in.light_map_uv;
    out.specular = vec3<f32>(0.0);
    if (u32(g.tone.w) == 1u) {
        // GL 1.1: lighting per vertex, interpolated.
        let lit = shade(in.position, normalize(in.normal), g.counts.y == 1u);
        out.specular = lit.specular + local_diffuse(lit) * f32(g.counts.y);
    }
    return out;
}

// sRGB encoding of a linear display value in [0, 1].
fn srgb_encode(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

// Display colours into a float or 8-bit target; radiance into Rgba32Float.
@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let c = pixel(in);
    if (g.counts.w == 1u && u32(g.tone.z) == 0u) {
        return vec4<f32>(srgb_encode(clamp(c.rgb, vec3<f32>(0.0), vec3<f32>(1.0))), c.a);
    }
    return c;
}

// Radiance as the bits of each f32 channel, for adapters that cannot draw
// into float targets (Rgba32Uint is color-renderable on every GLES 3 device).
@fragment
fn fs_bits(in: VertexOut) -> @location(0) vec4<u32> {
    return bitcast<vec4<u32>>(pixel(in));
}

fn pixel(in: VertexOut) -> vec4<f32> {
    let n = normalize(in.normal);
    var specular = in.specular;
    if (u32(g.tone.w) == 2u) {
        let lit = shade(in.world, n, g.counts.y == 1u);
        specular = lit.specular + local_diffuse(lit) * f32(g.counts.y);
    } else if (u32(g.tone.w) == 0u && g.counts.y == 1u) {
        specular = local_diffuse(shade(in.world, n, true));
    }
    // Plain local lighting: the baked light is left out.
    let baked = f32(1u - min(g.counts.y, 1u));
    let base = textureSample(base_texture, linear_sampler, in.uv).rgb / max(material.base_mean.rgb, vec3<f32>(1e-4));
    let light_mapped = textureSample(light_map, linear_sampler, in.light_map_uv).rgb;
    // Sphere map of the reflected view vector (GL_SPHERE_MAP), world axes.
    let v = normalize(g.eye.xyz - in.world);
    let r = reflect(-v, n);
    let m = 2.0 * sqrt(r.x * r.x + r.y * r.y + (r.z + 1.0) * (r.z + 1.0));
    let env = textureSample(environment, linear_sampler, r.xy / max(m, 1e-6) + vec2<f32>(0.5));
    if (u32(g.tone.z) == 1u) {
        // Linear radiance for comparison with reference renderers: the baked
        // radiosity (vertex or light map) over π plus the specular radiance
        // (the environment is display-space and is left out).
        return vec4<f32>(((in.radiosity + light_mapped) / PI * baked + specular) * base, 1.0);
    }
    // Tone mapping acts on exitance (π × radiance), the unit the bake fitted it on.
    var lit: vec3<f32>;
    if (g.counts.z == 1u) {
        lit = tone_map((in.radiosity + light_mapped) * baked + PI * specular);
    } else {
        // The light map holds linear radiosity: tone mapped here with the
        // bake's operator, like COLOR_0 was at bake time.
        lit = in.color * baked + tone_map(PI * specular) + tone_map(light_mapped) * baked;
    }
    let modulated = lit * base;
    return vec4<f32>(mix(modulated, env.rgb, env.a), 1.0);
}
