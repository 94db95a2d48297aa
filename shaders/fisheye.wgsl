// Fisheye remap pass: for every output pixel, where its bearing through the
// Kannala–Brandt model meets the cube faces (src/camera/kb.rs itself,
// tabulated once per camera, as the cube turns with the camera: solving
// θ_d = θ(1 + k1θ² + …) per pixel in the shader cost 50 ms a frame on
// lavapipe, choosing the face per sample 7 ms), the faces sampled at 2×2
// sub-pixel points (or fewer where those average the same), averaged, then
// the sensor's noise. Everything about a pixel that does not change from
// frame to frame is in the tables, down to where its samples go and which
// of them fall inside the lens's field: on lavapipe the arithmetic that
// placed them here (an eigenvector, screen derivatives) cost more than the
// samples themselves.
// Pixel (i, j) is centred at image coordinates (i, j), as in OpenCV.
// The lens comes in a storage buffer (see faces.wgsl).

struct Lens {
    noise: vec4<f32>,   // x: read noise, DN; y: full well, e⁻ (0: no shot noise); z: DN full scale
    seed: vec4<u32>,    // xyz: this frame's noise key per channel (from the seed and frame); w: 1 to add noise
};

// Samples per output pixel: 0 (tiles wholly outside the field: black, then
// the sensor's noise), 1, 2 along the pixel's longer axis on the face, or 4
// on a 2×2 grid (set with the pipeline, so the other paths are compiled
// out: lavapipe runs both sides of a branch).
override SAMPLES: u32 = 4u;

@group(0) @binding(0) var<storage, read> lens: Lens;
@group(0) @binding(1) var faces: texture_2d_array<f32>;
@group(0) @binding(2) var face_sampler: sampler;
// Per pixel: x: u, v of its centre on its face, 16-bit fixed point each
// (1/65535 of the face); y: bits 0–2 the face, bit 8 set where the centre
// lies inside the field, bits 9–12 the same for the 2×2 sub-samples.
@group(0) @binding(3) var centres: texture_2d<u32>;
// Per pixel: the offset (u, v) of its two samples, ±¼ pixel along its
// longer axis on the face.
@group(0) @binding(4) var pairs: texture_2d<f32>;
// Per pixel: a quarter pixel's step on the face in x (xy) and in y (zw):
// the 2×2 sub-samples lie at centre ± xy ± zw.
@group(0) @binding(5) var quads: texture_2d<f32>;

// The output comes in 16-pixel tiles (clip-space corners; neighbours of a
// class merged into rectangles), drawn by four pipelines: nothing but noise
// where a tile lies wholly outside the field; one sample a pixel where a
// pixel spans at most 1.25 face texels (there within a few grey levels of
// the 2×2 average); two where it spans at most 1.25 across its longer axis
// and 2.5 along it; 2×2 elsewhere.
@vertex
fn vs_main(@location(0) corner: vec2<f32>) -> @builtin(position) vec4<f32> {
    return vec4<f32>(corner, 0.0, 1.0);
}

fn sample_face(uv: vec2<f32>, face: i32) -> vec3<f32> {
    return textureSampleLevel(faces, face_sampler, uv, face, 0.0).rgb;
}

fn inside(bits: u32, k: u32) -> f32 {
    return f32((bits >> k) & 1u);
}

fn shade(frag: vec2<f32>) -> vec3<f32> {
    if SAMPLES == 0u {
        return vec3<f32>(0.0);
    }
    let at = vec2<i32>(frag);
    let c = textureLoad(centres, at, 0);
    let uv = vec2<f32>(f32(c.x & 0xffffu), f32(c.x >> 16u)) * (1.0 / 65535.0);
    let face = i32(c.y & 7u);
    let bits = c.y >> 8u;
    if SAMPLES == 1u {
        return inside(bits, 0u) * sample_face(uv, face);
    }
    if SAMPLES == 2u {
        // Such tiles lie inside the field but for pixels wholly outside it.
        let o = textureLoad(pairs, at, 0).xy;
        return (0.5 * inside(bits, 0u)) * (sample_face(uv + o, face) + sample_face(uv - o, face));
    }
    // 2×2, each sub-sample counted where it lies inside the field, so the
    // field's edge is antialiased too.
    let q = textureLoad(quads, at, 0);
    var sum = vec3<f32>(0.0);
    for (var s = 0u; s < 4u; s = s + 1u) {
        let d = vec2<f32>(f32(s & 1u) * 2.0 - 1.0, f32(s >> 1u) * 2.0 - 1.0);
        sum = sum + inside(bits, 1u + s) * sample_face(uv + d.x * q.xy + d.y * q.zw, face);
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
