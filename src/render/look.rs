//! What the picture looks like: the water, the lamp, the sensor.

use serde::{Deserialize, Serialize};

/// Water and light. Radiances are relative: 1 is the sensor's full scale at
/// exposure 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaterLook {
    /// Beam attenuation c = a + b per channel (red, green, blue), 1/m. The
    /// default is clear water: pure water's absorption at 650, 550 and 450
    /// nm (0.34, 0.0565, 0.0092 1/m; Pope & Fry, Applied Optics 1997) plus
    /// 0.03 1/m of scattering.
    pub attenuation: [f64; 3],
    /// Radiance of the water's veil far from the camera (backscatter).
    pub backscatter: [f64; 3],
    /// Light from above on a white surface facing up, at `surface`.
    pub ambient: [f64; 3],
    /// How the light from above falls with depth below `surface`:
    /// e^(−K_d·depth), K_d per channel, 1/m (0: the same everywhere).
    pub ambient_attenuation: [f64; 3],
    /// Height of the water's surface in the world frame, m (where
    /// `ambient` is as given).
    pub surface: f64,
    /// The vehicle's lamp at the camera: radiance it gives a white surface
    /// facing it 1 m away (before the water), and its beam's cosine power
    /// (0: even over the whole field; 1 and 2 are cheapest to shade).
    pub lamp_power: f64,
    pub lamp_beam: f64,
    /// Strength of caustics on what faces up (0: none).
    pub caustics: f64,
    /// Exposure: a gain on radiance. `None`: set so a white surface at the
    /// scene's working altitude under the lamp reads 80 % of full scale.
    pub exposure: Option<f64>,
}

impl Default for WaterLook {
    fn default() -> Self {
        WaterLook {
            attenuation: [0.37, 0.0865, 0.0392],
            backscatter: [0.01, 0.06, 0.08],
            ambient: [0.05, 0.14, 0.17],
            ambient_attenuation: [0.0; 3],
            surface: 0.0,
            lamp_power: 1.0,
            lamp_beam: 2.0,
            caustics: 0.0,
            exposure: None,
        }
    }
}

/// Reflectance of a marker's white and black cells (matte print).
pub const PRINT_WHITE: f64 = 0.85;
pub const PRINT_BLACK: f64 = 0.04;

impl WaterLook {
    /// The light from above on a white surface facing up at height `z`
    /// (world frame), per channel.
    pub fn ambient_at(&self, z: f64) -> [f64; 3] {
        let depth = (self.surface - z).max(0.0);
        [0, 1, 2].map(|c| self.ambient[c] * (-self.ambient_attenuation[c] * depth).exp())
    }

    /// The exposure to use at a working distance `altitude` (m) above the
    /// world's z = 0 (the foundation's top).
    pub fn exposure_for(&self, altitude: f64) -> f64 {
        if let Some(e) = self.exposure {
            return e;
        }
        let d = altitude.max(0.05);
        let mut rgb = [0.0; 3];
        for (c, v) in rgb.iter_mut().enumerate() {
            let t = (-self.attenuation[c] * d).exp();
            let lamp = self.lamp_power / (d * d) * t;
            let sky = self.ambient_at(0.0)[c];
            *v = PRINT_WHITE * (lamp + sky) * t + self.backscatter[c] * (1.0 - t);
        }
        let y = luminance(rgb);
        if y > 0.0 { 0.8 / y } else { 1.0 }
    }
}

/// Luminance of linear RGB, ITU-R BT.601 weights (the mono sensor's view).
pub fn luminance(rgb: [f64; 3]) -> f64 {
    0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
}

/// The sensor's noise, in 8-bit digital numbers (DN).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoise {
    /// Gaussian read noise, DN (σ).
    pub read_noise: f64,
    /// Electrons at full scale; shot noise is Poisson in them (σ² = n). 0:
    /// no shot noise.
    pub full_well: f64,
}

impl Default for SensorNoise {
    /// 1 DN of read noise and 10 000 e⁻ at full scale (2.55 DN of shot
    /// noise there): the Blackfly S's sensor at 0 dB gain, its read noise
    /// rounded up. The Sony IMX273 (BFS-U3-16S2M) measured to EMVA 1288:
    /// SNRmax 40.2 dB, so 10^4.02 ≈ 10 470 e⁻ at saturation, and dynamic
    /// range 71.4 dB, so 2.8 e⁻ of dark noise (Balluff mvBlueFOX3-2016
    /// technical documentation, the same sensor); at 8 bits that is 0.07
    /// DN, 0.3 DN with the quantization's 1/√12. 0 dB is what the lamp
    /// asks for: a 1500 lm lamp with a cos² beam gives about 2000 lx at
    /// 0.6 m, a white print (0.85) there is about 540 cd/m², and through an
    /// f/2 lens a 3.45 µm pixel at 70% quantum efficiency collects about
    /// 3 × 10⁶ e⁻/s, so the well fills in about 3 ms (12 ms at f/4) with
    /// no gain at all.
    fn default() -> Self {
        SensorNoise {
            read_noise: 1.0,
            full_well: 10_000.0,
        }
    }
}

impl SensorNoise {
    /// No noise at all (for golden frames and geometry tests).
    pub fn none() -> Self {
        SensorNoise {
            read_noise: 0.0,
            full_well: 0.0,
        }
    }

    pub fn is_none(&self) -> bool {
        self.read_noise <= 0.0 && self.full_well <= 0.0
    }

    /// σ in DN of a pixel whose mean reads `dn` (of 255).
    pub fn sigma(&self, dn: f64) -> f64 {
        let shot = if self.full_well > 0.0 {
            dn.clamp(0.0, 255.0) * 255.0 / self.full_well
        } else {
            0.0
        };
        (self.read_noise * self.read_noise + shot).sqrt()
    }
}
