// Fisheye remap pass: for every output pixel, its bearing through the
// Kannala–Brandt model (src/camera/kb.rs itself, tabulated once per camera:
// solving θ_d = θ(1 + k1θ² + …) per pixel in the shader cost 50 ms a frame on
// lavapipe), the cube faces sampled along it at 2×2 sub-pixel points (their
// bearings from the table's screen derivatives), averaged, then the
// sensor's noise.
// Pixel (i, j) is centred at image coordinates (i, j), as in OpenCV.
// The lens comes in a storage buffer (see faces.wgsl).

struct Lens {
    f: vec4<f32>,       // fx, fy, cx, cy
    k: vec4<f32>,       // k1..k4
    field: vec4<f32>,   // x: max θ (rad); y: tan of a face's half-angle; z: samples a pixel (1 or 4)
    noise: vec4<f32>,   // x: read noise, DN; y: full well, e⁻ (0: no shot noise); z: DN full scale
    seed: vec4<u32>,    // x, y: seed; z: frame; w: 1 to add noise
};

// Samples per output pixel: 1, or 4 on a 2×2 grid (set with the pipeline,
// so the other path is compiled out).
override SAMPLES: u32 = 4u;

@group(0) @binding(0) var<storage, read> lens: Lens;
@group(0) @binding(1) var faces: texture_2d_array<f32>;
@group(0) @binding(2) var face_sampler: sampler;
@group(0) @binding(3) var bearings: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle that covers the screen.
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

// Radiance along bearing d from the cube faces, layers +X −X +Y −Y +Z −Z,
// each face's frame as the camera's turned (x right, y down, z out).
fn sample_faces(d: vec3<f32>) -> vec3<f32> {
    let a = abs(d);
    var layer = 4;
    var q = d;
    if a.x >= a.y && a.x >= a.z {
        if d.x > 0.0 { layer = 0; q = vec3<f32>(-d.z, d.y, d.x); } else { layer = 1; q = vec3<f32>(d.z, d.y, -d.x); }
    } else if a.y >= a.z {
        if d.y > 0.0 { layer = 2; q = vec3<f32>(d.x, -d.z, d.y); } else { layer = 3; q = vec3<f32>(d.x, d.z, -d.y); }
    } else if d.z < 0.0 {
        layer = 5;
        q = vec3<f32>(-d.x, d.y, -d.z);
    }
    let uv = vec2<f32>(0.5, 0.5) + 0.5 * q.xy / (q.z * lens.field.y);
    return textureSampleLevel(faces, face_sampler, uv, layer, 0.0).rgb;
}

fn shade(frag: vec2<f32>) -> vec3<f32> {
    // The pixel's bearing and θ, unprojected once per camera by camera/
    // (f64, Kannala–Brandt solved by Newton's method) into a table; θ is
    // continued past the valid field (10 where the model folds) so the
    // field's edge is antialiased too.
    let bt = textureLoad(bearings, vec2<i32>(frag), 0);
    let b = bt.xyz;
    let t = bt.w;
    // The bearing and θ of the 2×2 sub-pixel samples (±¼ pixel) from the
    // pixel's own by their screen derivatives: one unprojection a pixel.
    let bx = dpdx(b);
    let by = dpdy(b);
    let tx = dpdx(t);
    let ty = dpdy(t);
    if SAMPLES < 2u {
        // One sample at the pixel's centre (the faces are antialiased).
        var one = vec3<f32>(0.0);
        if t <= lens.field.x {
            one = sample_faces(b);
        }
        return one;
    }
    var sum = vec3<f32>(0.0);
    for (var s = 0; s < 4; s = s + 1) {
        let o = vec2<f32>(f32(s & 1) - 0.5, f32(s >> 1u) - 0.5) * 0.5;
        let ts = t + o.x * tx + o.y * ty;
        if ts >= 0.0 && ts <= lens.field.x {
            sum = sum + sample_faces(normalize(b + o.x * bx + o.y * by));
        }
    }
    return sum * 0.25;
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// A standard normal draw for this pixel, channel and frame (Box–Muller).
fn gaussian(px: vec2<u32>, channel: u32) -> f32 {
    var h = pcg(px.x ^ pcg(px.y ^ pcg(lens.seed.z ^ pcg(lens.seed.x ^ pcg(lens.seed.y ^ channel)))));
    let h2 = pcg(h ^ 0x9e3779b9u);
    let u1 = (f32(h >> 8u) + 1.0) / 16777217.0;
    let u2 = f32(h2 >> 8u) / 16777216.0;
    return sqrt(-2.0 * log(u1)) * cos(6.2831853 * u2);
}

// The sensor: the signal s (0..1 of full scale) with shot noise (Poisson,
// as a Gaussian of variance equal to the electron count) and read noise.
fn sensor(s: f32, px: vec2<u32>, channel: u32) -> f32 {
    if lens.seed.w == 0u {
        return s;
    }
    let full = lens.noise.z;
    var var_dn = lens.noise.x * lens.noise.x;
    if lens.noise.y > 0.0 {
        let electrons = clamp(s, 0.0, 1.0) * lens.noise.y;
        var_dn = var_dn + electrons * (full / lens.noise.y) * (full / lens.noise.y);
    }
    return s + gaussian(px, channel) * sqrt(var_dn) / full;
}

@fragment
fn fs_mono(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    // The faces already hold the mono sensor's luminance.
    let y = shade(pos.xy).r;
    let px = vec2<u32>(pos.xy);
    return vec4<f32>(sensor(y, px, 0u), 0.0, 0.0, 1.0);
}

@fragment
fn fs_rgb(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let c = shade(pos.xy);
    let px = vec2<u32>(pos.xy);
    return vec4<f32>(sensor(c.r, px, 0u), sensor(c.g, px, 1u), sensor(c.b, px, 2u), 1.0);
}
