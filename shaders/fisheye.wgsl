// Fisheye remap pass: for every output pixel, where its bearing through the
// Kannala–Brandt model meets the cube faces (src/camera/kb.rs itself,
// tabulated once per camera, as the cube turns with the camera: solving
// θ_d = θ(1 + k1θ² + …) per pixel in the shader cost 50 ms a frame on
// lavapipe, choosing the face per sample 7 ms), the faces sampled at 2×2
// sub-pixel points (or fewer where those average the same), averaged, then
// the sensor's noise.
// Pixel (i, j) is centred at image coordinates (i, j), as in OpenCV.
// The lens comes in a storage buffer (see faces.wgsl).

// (The lens model itself is in the per-pixel tables.)
struct Lens {
    field: vec4<f32>,   // x: max θ (rad)
    noise: vec4<f32>,   // x: read noise, DN; y: full well, e⁻ (0: no shot noise); z: DN full scale
    seed: vec4<u32>,    // xyz: this frame's noise key per channel (from the seed and frame); w: 1 to add noise
};

// Samples per output pixel: 1, 2 along the pixel's longer axis on the
// face, or 4 on a 2×2 grid (set with the pipeline, so the other paths are
// compiled out).
override SAMPLES: u32 = 4u;

@group(0) @binding(0) var<storage, read> lens: Lens;
@group(0) @binding(1) var faces: texture_2d_array<f32>;
@group(0) @binding(2) var face_sampler: sampler;
@group(0) @binding(3) var centres: texture_2d<f32>;
@group(0) @binding(4) var slopes: texture_2d<f32>;

// The output comes in tiles (clip-space corners), drawn by three pipelines:
// one sample a pixel where a pixel spans at most 1.25 face texels (there
// within a few grey levels of the 2×2 average), two where it spans at most
// 1.25 across its longer axis and 2.5 along it, 2×2 elsewhere.
@vertex
fn vs_main(@location(0) corner: vec2<f32>) -> @builtin(position) vec4<f32> {
    return vec4<f32>(corner, 0.0, 1.0);
}

fn sample_face(uv: vec2<f32>, face: i32) -> vec3<f32> {
    return textureSampleLevel(faces, face_sampler, uv, face, 0.0).rgb;
}

fn shade(frag: vec2<f32>) -> vec3<f32> {
    // Where the pixel's centre samples the faces and its θ, from the
    // tables camera/ fills once per camera (f64, Kannala–Brandt solved by
    // Newton's method); θ is continued past the valid field (10 where the
    // model folds) so the field's edge is antialiased too.
    let c = textureLoad(centres, vec2<i32>(frag), 0);
    let t = c.w;
    let face = i32(c.z);
    if SAMPLES < 2u {
        // One sample at the pixel's centre (the faces are antialiased).
        var one = vec3<f32>(0.0);
        if t <= lens.field.x {
            one = sample_face(c.xy, face);
        }
        return one;
    }
    let j = textureLoad(slopes, vec2<i32>(frag), 0);
    if SAMPLES == 2u {
        // Two samples ±¼ pixel along the pixel's longer axis on the face:
        // the eigenvector of JᵀJ (J = the table's (u, v) derivatives) with
        // the larger eigenvalue, of the two forms of it the longer (the
        // other vanishes when J is diagonal). Such tiles lie well inside
        // the field.
        let a = dot(j.xy, j.xy);
        let c2 = dot(j.zw, j.zw);
        let b = dot(j.xy, j.zw);
        let h = 0.5 * (a - c2);
        let l = 0.5 * (a + c2) + sqrt(h * h + b * b);
        let v1 = vec2<f32>(b, l - a);
        let v2 = vec2<f32>(l - c2, b);
        var v = select(v1, v2, dot(v2, v2) > dot(v1, v1));
        let n = length(v);
        v = select(vec2<f32>(1.0, 0.0), v / max(n, 1e-30), n > 1e-20);
        let o = 0.25 * (v.x * j.xy + v.y * j.zw);
        return 0.5 * (sample_face(c.xy + o, face) + sample_face(c.xy - o, face));
    }
    // The 2×2 sub-samples (±¼ pixel) on the centre's face, placed by the
    // table's derivatives of (u, v); their θ from θ's screen derivatives.
    let tx = dpdx(t);
    let ty = dpdy(t);
    var sum = vec3<f32>(0.0);
    for (var s = 0; s < 4; s = s + 1) {
        let o = vec2<f32>(f32(s & 1) - 0.5, f32(s >> 1u) - 0.5) * 0.5;
        let ts = t + o.x * tx + o.y * ty;
        if ts >= 0.0 && ts <= lens.field.x {
            sum = sum + sample_face(c.xy + o.x * j.xy + o.y * j.zw, face);
        }
    }
    return sum * 0.25;
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// A standard normal draw for this pixel and channel: the eight bytes of two
// PCG hashes of the pixel under the frame's key (mixed from the seed and
// frame number on the CPU, once a frame), summed (Irwin–Hall, n = 8) and
// scaled to unit variance. Its tails stop at ±4.9σ and its excess kurtosis
// is −0.15; a Box–Muller draw (log, cos, sqrt and three more hashes) cost
// 14 ms a 1440×1080 frame on lavapipe, this about a third of that.
fn bytes(h: u32) -> u32 {
    return (h & 255u) + ((h >> 8u) & 255u) + ((h >> 16u) & 255u) + (h >> 24u);
}

fn gaussian(px: vec2<u32>, channel: u32) -> f32 {
    let h1 = pcg(px.y ^ pcg(px.x ^ lens.seed[channel]));
    let h2 = pcg(h1 ^ 0x9e3779b9u);
    // Each byte: mean 127.5, variance (256² − 1)/12; eight: σ = 209.02.
    return (f32(bytes(h1) + bytes(h2)) - 1020.0) * (1.0 / 209.0203);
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
