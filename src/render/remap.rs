//! The fisheye remap on the host: the same tables, the same samples and the
//! same sensor noise as shaders/fisheye.wgsl, run by rayon over the cube
//! faces read back from the device. For a CPU device such as lavapipe,
//! whose texture sampler runs generic code for every sample, where a
//! bilinear sample of an 8-bit face here is two 32-bit loads (an AVX2
//! gather of eight) and integer weights, several times faster (the README
//! and `cargo bench --bench render` give the figures). Frames agree with
//! the shader's to one grey level (tests/render.rs). `RemapAt::Auto`, the
//! default, runs it here on a CPU device and in the shader on a GPU.

/// Where the fisheye remap runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RemapAt {
    /// Where it is faster: on the host for a CPU device (lavapipe), whose
    /// texture sampler runs generic code for every sample; in the shader on
    /// a GPU.
    #[default]
    Auto,
    /// The shader, on the device.
    Device,
    /// The host's cores, from the read-back faces.
    Host,
}

impl RemapAt {
    /// `Device` or `Host`: `Auto` resolved for an adapter of `kind`.
    pub fn on(self, kind: wgpu::DeviceType) -> RemapAt {
        match self {
            RemapAt::Auto if kind == wgpu::DeviceType::Cpu => RemapAt::Host,
            RemapAt::Auto => RemapAt::Device,
            other => other,
        }
    }

    /// `auto`, `device` or `host`.
    pub fn parse(text: &str) -> Option<RemapAt> {
        [RemapAt::Auto, RemapAt::Device, RemapAt::Host]
            .into_iter()
            .find(|r| r.name() == text)
    }

    /// The name `parse` reads.
    pub fn name(self) -> &'static str {
        match self {
            RemapAt::Auto => "auto",
            RemapAt::Device => "device",
            RemapAt::Host => "host",
        }
    }
}

/// Fixed-point bits of a bilinear weight: 0..=256 across a texel.
const WEIGHT_BITS: u32 = 8;
const ONE: u32 = 1 << WEIGHT_BITS;
/// `WEIGHT_BITS` as the shift intrinsics take it.
#[cfg(target_arch = "x86_64")]
const WEIGHT_BITS_I: i32 = WEIGHT_BITS as i32;

/// The sensor model of a frame: read noise (DN), full well (e⁻, 0 for no
/// shot noise), each channel's noise key; `None`: a noiseless frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HostNoise {
    pub read: f32,
    pub full_well: f32,
    pub keys: [u32; 3],
}

/// Every output pixel's samples of the faces, fixed for a camera. A pixel
/// takes as many samples as its tile's class (0, 1, 2 or 4) in every case:
/// a sample outside the lens's field reads a block of zeros past the last
/// face, so that the runs of pixels of one class along a row go through a
/// loop of fixed count.
pub(crate) struct HostRemap {
    width: usize,
    height: usize,
    /// Bytes a face texel (1 mono, 4 RGBA).
    texel: usize,
    /// Byte offset of each face row in the read-back faces.
    row_stride: usize,
    /// Per row, its runs of pixels of one sample count: (first x, end x,
    /// samples a pixel, index of the first sample).
    runs: Vec<Vec<(u32, u32, u32, u32)>>,
    /// Per sample: the byte offset of the top-left texel of its bilinear
    /// cell in the read-back faces, and its x weight (low 16 bits) and y
    /// weight (high), 0..=256.
    samples: Vec<[u32; 2]>,
    /// The largest of those offsets.
    reach: usize,
}

impl HostRemap {
    /// Bytes the read-back faces need past their `faces` layers of
    /// `layer_stride`: the zeros that samples outside the field read.
    pub fn buffer_len(layer_stride: usize, row_stride: usize) -> usize {
        6 * layer_stride + 2 * row_stride
    }
}

/// A sample of a face at (u, v) on it (0..1 across), bilinear as the
/// shader's sampler: texel centres at (i + ½)/size, clamped to the edge.
fn cell(u: f32, v: f32, size: usize) -> (usize, usize, u32, u32) {
    let axis = |t: f32| {
        let x = t * size as f32 - 0.5;
        let x0 = x.floor();
        let mut w = ((x - x0) * ONE as f32).round() as u32;
        let mut i = x0 as i64;
        if w == ONE {
            i += 1;
            w = 0;
        }
        // Clamp to the edge: both texels the first, or both the last.
        if i < 0 {
            (0, 0)
        } else if i >= size as i64 - 1 {
            (size - 2, ONE)
        } else {
            (i as usize, w)
        }
    };
    let (x0, wx) = axis(u);
    let (y0, wy) = axis(v);
    (x0, y0, wx, wy)
}

impl HostRemap {
    /// From the device pass's tables (`centres`, `pairs`, `quads`: the
    /// bytes the shader reads) and each pixel's sample count (0, 1, 2 or 4,
    /// its tile's class as the device pass draws it), for faces of
    /// `face_size` texels of `texel` bytes read back with `row_stride`
    /// bytes a row and `layer_stride` a face, in a buffer of
    /// `buffer_len` bytes.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        width: usize,
        height: usize,
        face_size: usize,
        texel: usize,
        row_stride: usize,
        layer_stride: usize,
        centres: &[u8],
        pairs: &[u8],
        quads: &[u8],
        counts: &[u8],
    ) -> HostRemap {
        let word = |b: &[u8], i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let float = |b: &[u8], i: usize| f32::from_bits(word(b, i));
        let zeros = [(6 * layer_stride) as u32, 0];
        let mut samples = Vec::with_capacity(2 * width * height);
        let mut runs = Vec::with_capacity(height);
        for y in 0..height {
            let mut row: Vec<(u32, u32, u32, u32)> = Vec::new();
            for x in 0..width {
                let p = y * width + x;
                let count = u32::from(counts[p]);
                match row.last_mut() {
                    Some(run) if run.2 == count => run.1 = x as u32 + 1,
                    _ => row.push((x as u32, x as u32 + 1, count, samples.len() as u32)),
                }
                let packed = word(centres, 8 * p);
                let meta = word(centres, 8 * p + 4);
                let face = (meta & 7) as usize;
                let bits = meta >> 8;
                let inside = |k: u32| (bits >> k) & 1 == 1;
                // As the shader: uv from 16-bit fixed point, in f32.
                let u = (packed & 0xffff) as f32 * (1.0 / 65535.0);
                let v = (packed >> 16) as f32 * (1.0 / 65535.0);
                let sample = |u: f32, v: f32, inside: bool| {
                    if !inside {
                        return zeros;
                    }
                    let (x0, y0, wx, wy) = cell(u, v, face_size);
                    [
                        (face * layer_stride + y0 * row_stride + x0 * texel) as u32,
                        wx | wy << 16,
                    ]
                };
                match count {
                    1 => samples.push(sample(u, v, inside(0))),
                    2 => {
                        let (ox, oy) = (float(pairs, 8 * p), float(pairs, 8 * p + 4));
                        samples.push(sample(u + ox, v + oy, inside(0)));
                        samples.push(sample(u - ox, v - oy, inside(0)));
                    }
                    4 => {
                        let q: [f32; 4] = std::array::from_fn(|k| float(quads, 16 * p + 4 * k));
                        for s in 0..4u32 {
                            let dx = (s & 1) as f32 * 2.0 - 1.0;
                            let dy = (s >> 1) as f32 * 2.0 - 1.0;
                            samples.push(sample(
                                u + dx * q[0] + dy * q[2],
                                v + dx * q[1] + dy * q[3],
                                inside(1 + s),
                            ));
                        }
                    }
                    _ => {}
                }
            }
            runs.push(row);
        }
        HostRemap {
            width,
            height,
            texel,
            row_stride,
            runs,
            reach: samples.iter().map(|s| s[0] as usize).max().unwrap_or(0),
            samples,
        }
    }

    /// The frame from the read-back `faces`: `channels` (1 mono, 3 RGB) a
    /// pixel, row-major, into `out` (resized to fit).
    pub fn run(&self, faces: &[u8], channels: usize, noise: Option<HostNoise>, out: &mut Vec<u8>) {
        if channels == 1 {
            self.run_channels::<1>(faces, noise, out)
        } else {
            self.run_channels::<3>(faces, noise, out)
        }
    }

    fn run_channels<const C: usize>(
        &self,
        faces: &[u8],
        noise: Option<HostNoise>,
        out: &mut Vec<u8>,
    ) {
        use rayon::prelude::*;
        let w = self.width;
        out.resize(w * self.height * C, 0);
        // Each column's hash under each channel's noise key, once a frame.
        let columns: Option<Vec<u32>> = noise.map(|n| {
            (0..w as u32)
                .flat_map(|x| (0..C).map(move |c| pcg(x ^ n.keys[c])))
                .collect()
        });
        // Bands of rows, a few per thread, so that rayon's split costs
        // nothing next to the work.
        let band = 16;
        let columns = columns.as_deref();
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        // AVX2's gathers read a whole 32-bit word at each row of a mono
        // cell, at a signed 32-bit offset: the faces' buffer must reach that
        // far past every sample, and the offsets fit.
        #[cfg(target_arch = "x86_64")]
        let gather = C == 1
            && self.reach <= i32::MAX as usize
            && faces.len() >= self.reach + self.row_stride + 4;
        out.par_chunks_mut(w * C * band)
            .enumerate()
            .for_each(|(b, rows)| {
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    // SAFETY: the CPU has AVX2, as just detected, and
                    // `gather` holds only where every gather stays inside
                    // `faces`.
                    unsafe { self.band_avx2::<C>(faces, noise, columns, b * band, rows, gather) };
                    return;
                }
                self.band::<C>(faces, noise, columns, b * band, rows, false)
            });
    }

    /// `band` compiled for AVX2, whose eight lanes take the sensor noise's
    /// hashes and square roots twice as wide as baseline x86-64's SSE2, and
    /// with `gather` a mono frame's bilinear samples eight at a time; the
    /// same integer and IEEE operations, so the same bytes.
    ///
    /// # Safety
    /// The CPU has AVX2. With `gather`, `faces` must hold 4 bytes from every
    /// sample's offset plus a row (`reach + row_stride + 4`), and `reach`
    /// fit an `i32`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn band_avx2<const C: usize>(
        &self,
        faces: &[u8],
        noise: Option<HostNoise>,
        columns: Option<&[u32]>,
        first_row: usize,
        rows: &mut [u8],
        gather: bool,
    ) {
        self.band::<C>(faces, noise, columns, first_row, rows, gather)
    }

    /// The rows from `first_row` on into `rows`: each pixel's samples
    /// averaged, then the sensor's noise (`columns`: each column's hash a
    /// channel).
    #[inline(always)]
    fn band<const C: usize>(
        &self,
        faces: &[u8],
        noise: Option<HostNoise>,
        columns: Option<&[u32]>,
        first_row: usize,
        rows: &mut [u8],
        gather: bool,
    ) {
        let w = self.width;
        let mut signal = vec![0f32; w * C];
        for (r, line) in rows.chunks_mut(w * C).enumerate() {
            let y = first_row + r;
            for &(x0, x1, n, first) in &self.runs[y] {
                let (x0, x1, first) = (x0 as usize, x1 as usize, first as usize);
                let px = &mut signal[x0 * C..x1 * C];
                let count = x1 - x0;
                let samples = &self.samples[first..first + count * n as usize];
                match n {
                    1 => self.average_run::<C, 1>(faces, samples, px, 1.0, gather),
                    2 => self.average_run::<C, 2>(faces, samples, px, 0.5, gather),
                    4 => self.average_run::<C, 4>(faces, samples, px, 0.25, gather),
                    _ => px.fill(0.0),
                }
            }
            match (noise, columns) {
                (Some(n), Some(columns)) => {
                    for ((o, s), h) in line
                        .chunks_exact_mut(C)
                        .zip(signal.chunks_exact(C))
                        .zip(columns.chunks_exact(C))
                    {
                        for c in 0..C {
                            o[c] = unorm8(sensor(s[c], h[c], y as u32, &n));
                        }
                    }
                }
                _ => {
                    for (o, &s) in line.iter_mut().zip(&signal) {
                        *o = unorm8(s);
                    }
                }
            }
        }
    }

    /// `average`, by AVX2's gathers where `gather` (mono only).
    #[inline(always)]
    fn average_run<const C: usize, const N: usize>(
        &self,
        faces: &[u8],
        samples: &[[u32; 2]],
        signal: &mut [f32],
        scale: f32,
        gather: bool,
    ) {
        #[cfg(target_arch = "x86_64")]
        if C == 1 && gather {
            // SAFETY: `gather` comes true only from `band_avx2`, called
            // where the CPU has AVX2, `faces` reaches 4 bytes past every
            // sample's offset plus a row and the offsets fit an `i32`.
            unsafe { self.average_gathered::<N>(faces, samples, signal, scale) };
            return;
        }
        let _ = gather;
        self.average::<C, N>(faces, samples, signal, scale)
    }

    /// `average` of a mono run with AVX2: eight samples' cells at a time,
    /// each row's two texels from one 32-bit gather, and the same integer
    /// bilinear arithmetic in eight lanes (so the same sums, and the same
    /// floats from them); the run's last few samples as `average`.
    ///
    /// # Safety
    /// The CPU has AVX2, `faces` holds 4 bytes from every sample's offset
    /// plus `row_stride`, and the offsets fit an `i32`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn average_gathered<const N: usize>(
        &self,
        faces: &[u8],
        samples: &[[u32; 2]],
        signal: &mut [f32],
        scale: f32,
    ) {
        use std::arch::x86_64::*;
        let rs = self.row_stride;
        let k = scale * (1.0 / (255.0 * (ONE * ONE) as f32));
        let pixels = 8 / N;
        let whole = signal.len() / pixels * pixels;
        let top_row = faces.as_ptr() as *const i32;
        // SAFETY (of every gather below): the caller's promise; `rs` itself
        // lies inside `faces`.
        let next_row = unsafe { faces.as_ptr().add(rs) } as *const i32;
        // Lanes of two [offset, weights] pairs sorted into offsets, weights.
        let order = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
        let byte = _mm256_set1_epi32(0xff);
        let low = _mm256_set1_epi32(0xffff);
        let scale8 = _mm256_set1_ps(k);
        let mut values = [0i32; 8];
        for (px, group) in signal[..whole]
            .chunks_exact_mut(pixels)
            .zip(samples.chunks_exact(8))
        {
            // SAFETY: `group` holds eight pairs, 64 bytes; the gathers as
            // above.
            let v = unsafe {
                let at = group.as_ptr() as *const __m256i;
                let first = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(at), order);
                let second = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(at.add(1)), order);
                let a = _mm256_permute2x128_si256::<0x20>(first, second);
                let w = _mm256_permute2x128_si256::<0x31>(first, second);
                let upper = _mm256_i32gather_epi32::<1>(top_row, a);
                let lower = _mm256_i32gather_epi32::<1>(next_row, a);
                let (wx, wy) = (_mm256_and_si256(w, low), _mm256_srli_epi32::<16>(w));
                // a + (b − a)·w, in 8-bit fixed point, as `average`.
                let lerp = |word: __m256i| {
                    let t0 = _mm256_and_si256(word, byte);
                    let t1 = _mm256_and_si256(_mm256_srli_epi32::<8>(word), byte);
                    _mm256_add_epi32(
                        _mm256_slli_epi32::<WEIGHT_BITS_I>(t0),
                        _mm256_mullo_epi32(_mm256_sub_epi32(t1, t0), wx),
                    )
                };
                let (top, bottom) = (lerp(upper), lerp(lower));
                _mm256_add_epi32(
                    _mm256_slli_epi32::<WEIGHT_BITS_I>(top),
                    _mm256_mullo_epi32(_mm256_sub_epi32(bottom, top), wy),
                )
            };
            if N == 1 {
                // The same round-to-nearest conversion and product as
                // `average`'s, lane by lane.
                // SAFETY: `px` holds eight floats.
                unsafe {
                    let f = _mm256_mul_ps(_mm256_cvtepi32_ps(v), scale8);
                    _mm256_storeu_ps(px.as_mut_ptr(), f);
                }
            } else {
                // SAFETY: `values` holds eight lanes.
                unsafe { _mm256_storeu_si256(values.as_mut_ptr() as *mut __m256i, v) };
                for (p, sums) in px.iter_mut().zip(values.chunks_exact(N)) {
                    *p = sums.iter().sum::<i32>() as f32 * k;
                }
            }
        }
        self.average::<1, N>(faces, &samples[whole * N..], &mut signal[whole..], scale);
    }

    /// A run of pixels of `N` samples each: each pixel's signal, 0..1, the
    /// samples' bilinear values summed and scaled by `scale`.
    #[inline(always)]
    fn average<const C: usize, const N: usize>(
        &self,
        faces: &[u8],
        samples: &[[u32; 2]],
        signal: &mut [f32],
        scale: f32,
    ) {
        let (rs, texel) = (self.row_stride, self.texel);
        let k = scale * (1.0 / (255.0 * (ONE * ONE) as f32));
        for (px, group) in signal.chunks_exact_mut(C).zip(samples.chunks_exact(N)) {
            let mut sum = [0i32; C];
            for &[a, wt] in group {
                let a = a as usize;
                // The cell's four texels, one bounds check for them all.
                let cell = &faces[a..a + rs + texel + C];
                let (wx, wy) = ((wt & 0xffff) as i32, (wt >> 16) as i32);
                for (c, total) in sum.iter_mut().enumerate() {
                    let t = |o: usize| i32::from(cell[o + c]);
                    // a + (b − a)·w, in 8-bit fixed point.
                    let (t0, b0) = (t(0), t(rs));
                    let top = (t0 << WEIGHT_BITS) + (t(texel) - t0) * wx;
                    let bottom = (b0 << WEIGHT_BITS) + (t(rs + texel) - b0) * wx;
                    *total += (top << WEIGHT_BITS) + (bottom - top) * wy;
                }
            }
            for (v, s) in px.iter_mut().zip(sum) {
                *v = s as f32 * k;
            }
        }
    }
}

/// A float in 0..1 stored as an 8-bit unorm: clamped, rounded to nearest
/// (half up: the cast truncates a non-negative value; `f32::round` is a
/// library call on baseline x86-64).
#[inline(always)]
/// A linear frame (0..1 of full scale, `channels` a pixel, rows of
/// `width`) through the sensor, as the remap's last step: the same noise
/// for the same key, then 8 bits.
pub(crate) fn expose(
    signal: &[f32],
    width: usize,
    channels: usize,
    noise: Option<HostNoise>,
) -> Vec<u8> {
    use rayon::prelude::*;
    let row = width * channels;
    let mut out = vec![0u8; signal.len()];
    let columns: Option<Vec<u32>> = noise.map(|n| {
        (0..width as u32)
            .flat_map(|x| (0..channels).map(move |c| pcg(x ^ n.keys[c])))
            .collect()
    });
    out.par_chunks_mut(row)
        .zip(signal.par_chunks(row))
        .enumerate()
        .for_each(|(y, (o, s))| match (&noise, &columns) {
            (Some(n), Some(columns)) => {
                for ((o, &s), &h) in o.iter_mut().zip(s).zip(columns) {
                    *o = unorm8(sensor(s, h, y as u32, n));
                }
            }
            _ => {
                for (o, &s) in o.iter_mut().zip(s) {
                    *o = unorm8(s);
                }
            }
        });
    out
}

fn unorm8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// PCG's RXS-M-XS output of one LCG step (O'Neill 2014), as fisheye.wgsl.
#[inline(always)]
fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

#[inline(always)]
fn bytes(h: u32) -> u32 {
    (h & 255) + ((h >> 8) & 255) + ((h >> 16) & 255) + (h >> 24)
}

/// The shader's standard normal draw for a pixel and channel (Irwin–Hall,
/// eight bytes of two hashes).
#[cfg(test)]
fn gaussian(x: u32, y: u32, key: u32) -> f32 {
    gaussian_of_column(pcg(x ^ key), y)
}

/// `gaussian` from its column's hash `pcg(x ^ key)`, which a frame works out
/// once for each column.
#[inline(always)]
fn gaussian_of_column(column: u32, y: u32) -> f32 {
    let h1 = pcg(y ^ column);
    let h2 = pcg(h1 ^ 0x9e37_79b9);
    ((bytes(h1) + bytes(h2)) as f32 - 1020.0) * (1.0 / 209.0203)
}

/// The shader's sensor: shot noise as a Gaussian of the electron count's
/// variance, and read noise, on a signal in 0..1 of full scale; `column`
/// is the pixel's column hash under its channel's key.
#[inline(always)]
fn sensor(s: f32, column: u32, y: u32, n: &HostNoise) -> f32 {
    let full = 255.0f32;
    let mut var_dn = n.read * n.read;
    if n.full_well > 0.0 {
        let electrons = s.clamp(0.0, 1.0) * n.full_well;
        var_dn += electrons * (full / n.full_well) * (full / n.full_well);
    }
    s + gaussian_of_column(column, y) * var_dn.sqrt() / full
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_between_texel_centres_weighs_them_by_distance() {
        // 16 texels: centres at (i + ½)/16. u = 3/16 lies halfway between
        // texels 2 and 3.
        let (x0, _, wx, _) = cell(3.0 / 16.0, 0.5, 16);
        assert_eq!((x0, wx), (2, ONE / 2));
        // On a centre: all weight on that texel.
        let (x0, _, wx, _) = cell(5.5 / 16.0, 0.5, 16);
        assert_eq!(x0 as u32 * ONE + wx, 5 * ONE);
        // Past either edge: the edge texel alone.
        let (x0, _, wx, _) = cell(0.0, 0.5, 16);
        assert_eq!((x0, wx), (0, 0));
        let (x0, _, wx, _) = cell(1.0, 0.5, 16);
        assert_eq!((x0, wx), (14, ONE));
    }

    /// A remap of `width`×`height` pixels over faces of `size` texels (mono,
    /// rows padded to 256 bytes), every sample count and face, some
    /// samples outside the field, from a fixed hash; and faces to sample.
    fn synthetic(width: usize, height: usize, size: usize, runs: bool) -> (HostRemap, Vec<u8>) {
        let row = size.div_ceil(256) * 256;
        let layer = row * size;
        let n = width * height;
        let (mut centres, mut pairs, mut quads, mut counts) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for p in 0..n as u32 {
            let h = pcg(p);
            let uv = pcg(h) & 0x7fff_7fff | 0x2000_2000;
            centres.extend_from_slice(&uv.to_le_bytes());
            // Inside the field but for one pixel in eight.
            let inside = if (h >> 8).is_multiple_of(8) { 0 } else { 0x1f };
            let meta = (h % 6) | inside << 8;
            centres.extend_from_slice(&meta.to_le_bytes());
            for k in 0..2 {
                pairs.extend_from_slice(&(0.01 * k as f32 + 0.002).to_le_bytes());
            }
            for k in 0..4 {
                quads.extend_from_slice(&(0.003 * (k as f32 - 1.5)).to_le_bytes());
            }
            // Classes in runs of a dozen pixels or so, as along a frame's
            // rows, or changing from pixel to pixel.
            let class = if runs {
                (pcg(p / 12) >> 4) ^ (p / 97)
            } else {
                h >> 4
            };
            counts.push([0u8, 1, 2, 4][class as usize % 4]);
        }
        let remap = HostRemap::new(
            width, height, size, 1, row, layer, &centres, &pairs, &quads, &counts,
        );
        let mut faces = vec![0u8; HostRemap::buffer_len(layer, row)];
        for (i, b) in faces[..6 * layer].iter_mut().enumerate() {
            *b = (pcg(i as u32) >> 24) as u8;
        }
        (remap, faces)
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_build_of_the_remap_makes_the_bytes_the_baseline_makes() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("this CPU has no AVX2: only the baseline build runs");
            return;
        }
        for runs in [false, true] {
            let (remap, faces) = synthetic(97, 40, 64, runs);
            if runs {
                // Runs long enough for the gathers' eight lanes, of every
                // sample count, with samples left over for the tail.
                for n in [1, 2, 4] {
                    assert!(remap.runs.iter().flatten().any(|r| {
                        let samples = (r.1 - r.0) * r.2;
                        r.2 == n && samples >= 16 && samples % 8 != 0
                    }));
                }
            }
            let noise = HostNoise {
                read: 2.5,
                full_well: 10_000.0,
                keys: [0x1234_5678, 0, 0],
            };
            let columns: Vec<u32> = (0..97u32).map(|x| pcg(x ^ noise.keys[0])).collect();
            for noise in [Some(noise), None] {
                let (mut a, mut b) = (vec![0u8; 97 * 40], vec![0u8; 97 * 40]);
                let columns = noise.map(|_| columns.as_slice());
                remap.band::<1>(&faces, noise, columns, 0, &mut a, false);
                // SAFETY: the CPU has AVX2, as checked above; no gathers.
                unsafe { remap.band_avx2::<1>(&faces, noise, columns, 0, &mut b, false) };
                assert_eq!(a, b);
                // And with them: `faces` reaches a row and a word past the
                // farthest sample (into the zeros past the last face).
                assert!(faces.len() >= remap.reach + remap.row_stride + 4);
                let mut g = vec![0u8; 97 * 40];
                // SAFETY: AVX2, and the reach just checked.
                unsafe { remap.band_avx2::<1>(&faces, noise, columns, 0, &mut g, true) };
                assert_eq!(a, g);
                // Not a frame of zeros: the samples read the faces.
                assert!(a.iter().filter(|&&v| v > 0).count() > 97 * 40 / 2);
            }
            // And `run`, banded over rayon (with gathers), makes the same
            // bytes again.
            let mut c = Vec::new();
            remap.run(&faces, 1, Some(noise), &mut c);
            let mut a = vec![0u8; 97 * 40];
            remap.band::<1>(&faces, Some(noise), Some(&columns), 0, &mut a, false);
            assert_eq!(a, c);
        }
    }

    #[test]
    fn the_noise_draw_has_unit_variance_and_no_mean() {
        let n = 200_000u32;
        let (mut sum, mut sq) = (0f64, 0f64);
        for i in 0..n {
            let g = gaussian(i % 1000, i / 1000, 0x1234_5678) as f64;
            sum += g;
            sq += g * g;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        // Standard errors: 1/√n = 0.0022 for the mean, √(2/n) = 0.0032 for
        // the variance.
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "variance {var}");
    }
}
