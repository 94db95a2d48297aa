// Cube-face pass: the scene seen through one face of a cube around the
// camera, lit by the vehicle's lamp and the light from above, seen through
// water. Output: linear radiance times exposure, per channel.
//
// The face's matrix comes in a read-only storage buffer (with a dynamic
// offset), the look in a uniform buffer that no branch reads: Mesa's
// lavapipe inlines uniform values that reach control flow and compiles a
// new shader variant whenever they change (tens of seconds a frame), so the
// normal is flipped by a select, never an `if`.

struct Face {
    // clip_from_world of this face.
    clip_from_world: mat4x4<f32>,
};

struct Look {
    camera: vec4<f32>,       // xyz: camera centre, world frame
    lamp_pos: vec4<f32>,     // xyz: lamp position (the camera's); w: lamp power (radiance at 1 m)
    lamp_dir: vec4<f32>,     // xyz: beam axis (unit)
    attenuation: vec4<f32>,  // rgb: beam attenuation coefficient c / ln 2, 1/m
    water: vec4<f32>,        // rgb: backscatter radiance far away
    ambient: vec4<f32>,      // rgb: light from above; w: caustic strength
    misc: vec4<f32>,         // x: time, s; y: exposure
    daylight: vec4<f32>,     // rgb: K_d of the light from above / ln 2, 1/m; w: the surface's height
};

// Fixed for a renderer (pipeline constants, so unused paths compile out):
// the lamp beam's cosine power, and whether there are caustics.
override BEAM: f32 = 2.0;
override CAUSTICS: bool = false;
// Mono output: the faces hold luminance alone.
override MONO: bool = false;
// The seabed's texture (scene::Seabed): 0 flat, 1 sand, 2 gravel.
override SEABED: f32 = 0.0;
// Reflectance of a marker's black and white cells (src/render/look.rs).
override PRINT_BLACK: f32 = 0.04;
override PRINT_WHITE: f32 = 0.85;

@group(0) @binding(0) var<storage, read> face: Face;
@group(0) @binding(1) var<uniform> look: Look;
@group(1) @binding(0) var marker_faces: texture_2d_array<f32>;
@group(1) @binding(1) var marker_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) m0: vec4<f32>,
    @location(4) m1: vec4<f32>,
    @location(5) m2: vec4<f32>,
    @location(6) m3: vec4<f32>,
    // rgb: albedo; a: marker layer, or < 0 for none.
    @location(7) albedo: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // The camera seen from the surface (affine in the surface's position,
    // so interpolated exactly).
    @location(0) to_camera: vec3<f32>,
    // Every mesh is flat shaded: one normal a triangle, not interpolated.
    @location(1) @interpolate(flat) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) albedo: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    let world = model * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = face.clip_from_world * world;
    out.to_camera = look.camera.xyz - world.xyz;
    out.normal = (model * vec4<f32>(v.normal, 0.0)).xyz;
    out.uv = v.uv;
    out.albedo = v.albedo;
    return out;
}

// Light focused by a wavy surface onto what faces up: a sum of travelling
// ridges, sharpened.
fn caustic(p: vec2<f32>, t: f32) -> f32 {
    let a = sin(p.x * 7.1 + t * 1.3 + sin(p.y * 3.7 + t * 0.7));
    let b = sin(p.y * 6.3 - t * 1.1 + sin(p.x * 4.1 - t * 0.9));
    let c = 0.5 + 0.25 * (a + b);
    return c * c * c * c * 4.0 - 0.25;
}

// The radiance reaching the camera from a fragment of the given albedo.
fn shade(in: VertexOut, albedo: vec3<f32>) -> vec4<f32> {
    let to_camera = in.to_camera;
    let d = length(to_camera);
    // Unit already: the instance transforms are rigid.
    let n = select(in.normal, -in.normal, dot(in.normal, to_camera) < 0.0);
    // Transmittance along the line of sight (attenuation given in base 2);
    // the lamp sits at the camera, so its light travels the same path out.
    let t = exp2(-look.attenuation.rgb * d);
    // The lamp: inverse square, a cosine-power beam, attenuated on the way.
    let dl = max(d, 1e-3);
    let l = to_camera / dl;
    let axis = max(dot(-l, look.lamp_dir.xyz), 0.0);
    var beam = 1.0;
    if BEAM == 1.0 {
        beam = axis;
    } else if BEAM == 2.0 {
        beam = axis * axis;
    } else if BEAM != 0.0 {
        beam = pow(axis, BEAM);
    }
    let lamp = look.lamp_pos.w * beam * max(dot(n, l), 0.0) / (dl * dl) * t;
    // Light from above, brighter on what faces up, falling with depth
    // below the surface (K_d 0: the same everywhere), with optional
    // caustics.
    let height = look.camera.z - to_camera.z;
    let below = max(look.daylight.w - height, 0.0);
    var sky = look.ambient.rgb * exp2(-look.daylight.rgb * below) * (0.55 + 0.45 * n.z);
    if CAUSTICS {
        sky = sky * (1.0 + look.ambient.w * caustic(look.camera.xy - to_camera.xy, look.misc.x) * max(n.z, 0.0));
    }
    let radiance = albedo * (lamp + sky);
    // Seen through water: attenuated, and veiled by backscatter.
    let seen = radiance * t + look.water.rgb * (1.0 - t);
    let out = seen * look.misc.y;
    if MONO {
        // The mono sensor's luminance (ITU-R BT.601 weights), into a
        // one-channel face.
        return vec4<f32>(dot(out, vec3<f32>(0.299, 0.587, 0.114)), 0.0, 0.0, 1.0);
    }
    return vec4<f32>(out, 1.0);
}

// A hash of a lattice point and a key to [0, 1).
fn hash(i: vec2<i32>, key: u32) -> f32 {
    var h = (bitcast<u32>(i.x) * 0x8da6b343u) ^ (bitcast<u32>(i.y) * 0xd8163841u) ^ (key * 0xcb1ab31fu);
    h = (h ^ (h >> 16u)) * 0x7feb352du;
    h = (h ^ (h >> 15u)) * 0x846ca68bu;
    h = h ^ (h >> 16u);
    return f32(h >> 8u) / 16777216.0;
}

// Value noise in [0, 1): lattice values, smoothly interpolated.
fn value_noise(p: vec2<f32>, key: u32) -> f32 {
    let i = floor(p);
    let f = p - i;
    let s = f * f * (3.0 - 2.0 * f);
    let c = vec2<i32>(i);
    let a = mix(hash(c, key), hash(c + vec2<i32>(1, 0), key), s.x);
    let b = mix(hash(c + vec2<i32>(0, 1), key), hash(c + vec2<i32>(1, 1), key), s.x);
    return mix(a, b, s.y);
}

// Sand: five octaves of value noise from 30 cm down to about 1 cm, as a
// factor on the floor's reflectance (mean 1, within ±45%).
fn sand(p: vec2<f32>) -> f32 {
    var v = 0.0;
    var amp = 0.5;
    var wave = 0.3;
    for (var k = 0u; k < 5u; k = k + 1u) {
        v = v + amp * value_noise(p / wave, k);
        amp = amp * 0.55;
        wave = wave * 0.45;
    }
    // v lies in [0, 1.66) with mean 0.83.
    return 0.55 + 0.54 * v;
}

// Gravel: a pebble in each 3.5 cm cell, jittered, elliptical, 1–2 cm
// across, its reflectance from a fifth of the sand's to 1.2 times it; sand
// between.
fn gravel(p: vec2<f32>) -> f32 {
    let g = 0.035;
    let c = vec2<i32>(floor(p / g));
    var out = sand(p);
    for (var dy = -1; dy <= 1; dy = dy + 1) {
        for (var dx = -1; dx <= 1; dx = dx + 1) {
            let cell = c + vec2<i32>(dx, dy);
            let centre = (vec2<f32>(cell) + vec2<f32>(hash(cell, 11u), hash(cell, 12u))) * g;
            let r = g * (0.15 + 0.15 * hash(cell, 13u));
            let e = 0.6 + 0.8 * hash(cell, 14u);
            let d = p - centre;
            let inside = d.x * d.x * e + d.y * d.y / e < r * r;
            let shade = 0.2 + hash(cell, 15u);
            out = select(out, shade, inside);
        }
    }
    return out;
}

// The seabed's reflectance factor at world point p (x, y), by SEABED.
fn seabed(p: vec2<f32>) -> f32 {
    if SEABED == 1.0 {
        return sand(p);
    } else if SEABED == 2.0 {
        return gravel(p);
    }
    return 1.0;
}

// Everything but marker faces: the instance's albedo; the floor's (layer
// −2) textured as the seabed.
@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let world = look.camera.xyz - in.to_camera;
    let texture = select(1.0, seabed(world.xy), in.albedo.a < -1.5);
    return shade(in, in.albedo.rgb * texture);
}

// Marker faces (their own pipeline, so no other fragment pays for this):
// reflectance from the texture of layer albedo.a (matte black and white),
// filtered anisotropically by hand: up to 8 trilinear taps along the
// footprint's long axis, each with the short axis's size (the sampler's own
// anisotropic filtering is pathologically slow on lavapipe).
@fragment
fn fs_marker(in: VertexOut) -> @location(0) vec4<f32> {
    let dx = dpdx(in.uv);
    let dy = dpdy(in.uv);
    let layer = i32(in.albedo.a);
    var major = dx;
    var minor = dy;
    if length(dy) > length(dx) {
        major = dy;
        minor = dx;
    }
    let ratio = clamp(length(major) / max(length(minor), 1e-9), 1.0, 8.0);
    let taps = i32(ceil(ratio));
    var printed = 0.0;
    for (var i = 0; i < taps; i = i + 1) {
        let offset = major * ((f32(i) + 0.5) / f32(taps) - 0.5);
        printed = printed + textureSampleGrad(marker_faces, marker_sampler, in.uv + offset, layer, major / ratio, minor).r;
    }
    printed = printed / f32(taps);
    return shade(in, vec3<f32>(mix(PRINT_BLACK, PRINT_WHITE, printed)));
}
