//! Faults a mission may be put through: what strikes, and when. A scene
//! lists them (`faults: [...]`, RON) and the command line adds more
//! (`--fault SPEC`, `Fault::parse`); the mission injects them
//! (`mission::faults`) and the vehicle meets them with its own sensors.

use crate::error::Error;
use serde::{Deserialize, Serialize};

/// When a fault strikes: at a simulated time (s), or as an action starts
/// (its index in the plan).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum When {
    Time(f64),
    Action(usize),
}

/// A sensor a fault can freeze or bias.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorName {
    Depth,
    Attitude,
}

/// What goes wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FaultKind {
    /// No camera frames for `duration` s (a bubble, a failed exposure).
    Blackout { duration: f64 },
    /// Thruster `thruster` (the layout's index) gives `fraction` of the
    /// thrust commanded from then on: 0 dead, 0.5 a fouled propeller.
    Thruster { thruster: usize, fraction: f64 },
    /// Marker `marker`'s plate knocked (dx, dy) m sideways and turned
    /// `turn` rad about the vertical while it rests (when nobody carries
    /// it; a plate carried then is knocked once it is let go).
    Displace {
        marker: usize,
        dx: f64,
        dy: f64,
        #[serde(default)]
        turn: f64,
    },
    /// The next block let go is pushed (dx, dy) m off its seat before it
    /// seats: lifted over its pin and dropped there.
    Knock { dx: f64, dy: f64 },
    /// Marker `marker` decoded where there is none (a reflection, a
    /// pattern on the seabed), somewhere in the image, each frame for
    /// `duration` s.
    Phantom { marker: usize, duration: f64 },
    /// Marker `marker`, whenever it is seen, read with the id of marker
    /// `reads_as`, for `duration` s.
    Misread {
        marker: usize,
        reads_as: usize,
        duration: f64,
    },
    /// The sensor repeats its last reading for `duration` s.
    Freeze { sensor: SensorName, duration: f64 },
    /// The sensor reads `bias` off (m for depth; rad about the body's x
    /// axis for attitude) for `duration` s.
    Bias {
        sensor: SensorName,
        bias: f64,
        duration: f64,
    },
    /// The current gains `velocity` (world frame, m/s) for `duration` s.
    Gust { velocity: [f64; 3], duration: f64 },
}

/// A fault and when it strikes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub at: When,
    pub kind: FaultKind,
}

/// The command line's spelling of a fault, for `--help` and errors.
pub const FAULT_SYNTAX: &str = "KIND,at=SECONDS|action=N,key=value,...; kinds: \
blackout(for), thruster(index, fraction), displace(marker, dx, dy, turn), knock(dx, dy), \
phantom(marker, for), misread(marker, as, for), freeze(sensor=depth|attitude, for), \
bias(sensor, value, for), gust(vx, vy, vz, for)";

impl Fault {
    /// Reads the command line's spelling: `KIND,at=SECONDS` (or
    /// `action=N`) and the kind's keys, e.g. `blackout,at=120,for=10`,
    /// `thruster,at=60,index=4,fraction=0`,
    /// `displace,action=5,marker=1,dx=0.05`.
    pub fn parse(spec: &str) -> Result<Fault, Error> {
        let bad = |reason: String| Error::value("fault", spec, reason);
        let mut parts = spec.split(',').map(str::trim);
        let kind = parts.next().unwrap_or_default().to_ascii_lowercase();
        let mut keys: Vec<(String, String)> = Vec::new();
        for p in parts {
            let Some((k, v)) = p.split_once('=') else {
                return Err(bad(format!("`{p}` is not key=value ({FAULT_SYNTAX})")));
            };
            let k = k.trim().to_ascii_lowercase();
            if keys.iter().any(|(q, _)| *q == k) {
                return Err(bad(format!("`{k}` given twice")));
            }
            keys.push((k, v.trim().to_string()));
        }
        let mut used: Vec<&str> = Vec::new();
        let mut take = |key: &'static str| -> Option<String> {
            used.push(key);
            keys.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone())
        };
        let number = |key: &str, v: Option<String>, default: Option<f64>| match v {
            Some(text) => text
                .parse::<f64>()
                .map_err(|_| bad(format!("`{key}={text}` is not a number"))),
            None => default.ok_or_else(|| bad(format!("`{key}` is missing ({FAULT_SYNTAX})"))),
        };
        let index = |key: &str, v: Option<String>| match v {
            Some(text) => text
                .parse::<usize>()
                .map_err(|_| bad(format!("`{key}={text}` is not an index"))),
            None => Err(bad(format!("`{key}` is missing ({FAULT_SYNTAX})"))),
        };
        let at = match (take("at"), take("action")) {
            (Some(_), Some(_)) => return Err(bad("give `at` or `action`, not both".into())),
            (Some(t), None) => When::Time(number("at", Some(t), None)?),
            (None, Some(a)) => When::Action(index("action", Some(a))?),
            (None, None) => {
                return Err(bad(format!("`at` or `action` is missing ({FAULT_SYNTAX})")));
            }
        };
        let sensor = |v: Option<String>| match v.as_deref() {
            Some("depth") => Ok(SensorName::Depth),
            Some("attitude") => Ok(SensorName::Attitude),
            Some(other) => Err(bad(format!(
                "`sensor={other}`: the sensors are depth and attitude"
            ))),
            None => Err(bad("`sensor` is missing (depth or attitude)".into())),
        };
        let kind = match kind.as_str() {
            "blackout" => FaultKind::Blackout {
                duration: number("for", take("for"), None)?,
            },
            "thruster" => FaultKind::Thruster {
                thruster: index("index", take("index"))?,
                fraction: number("fraction", take("fraction"), Some(0.0))?,
            },
            "displace" => FaultKind::Displace {
                marker: index("marker", take("marker"))?,
                dx: number("dx", take("dx"), Some(0.0))?,
                dy: number("dy", take("dy"), Some(0.0))?,
                turn: number("turn", take("turn"), Some(0.0))?,
            },
            "knock" => FaultKind::Knock {
                dx: number("dx", take("dx"), Some(0.0))?,
                dy: number("dy", take("dy"), Some(0.0))?,
            },
            "phantom" => FaultKind::Phantom {
                marker: index("marker", take("marker"))?,
                duration: number("for", take("for"), None)?,
            },
            "misread" => FaultKind::Misread {
                marker: index("marker", take("marker"))?,
                reads_as: index("as", take("as"))?,
                duration: number("for", take("for"), None)?,
            },
            "freeze" => FaultKind::Freeze {
                sensor: sensor(take("sensor"))?,
                duration: number("for", take("for"), None)?,
            },
            "bias" => FaultKind::Bias {
                sensor: sensor(take("sensor"))?,
                bias: number("value", take("value"), None)?,
                duration: number("for", take("for"), None)?,
            },
            "gust" => FaultKind::Gust {
                velocity: [
                    number("vx", take("vx"), Some(0.0))?,
                    number("vy", take("vy"), Some(0.0))?,
                    number("vz", take("vz"), Some(0.0))?,
                ],
                duration: number("for", take("for"), None)?,
            },
            other => {
                return Err(bad(format!("unknown kind `{other}` ({FAULT_SYNTAX})")));
            }
        };
        if let Some((k, _)) = keys.iter().find(|(k, _)| !used.contains(&k.as_str())) {
            return Err(bad(format!("`{k}` is not a key of this kind")));
        }
        let fault = Fault { at, kind };
        fault.check(usize::MAX, usize::MAX).map_err(bad)?;
        Ok(fault)
    }

    /// The fault's numbers in range for a scene of `markers` markers and
    /// `thrusters` thrusters; the reason if not.
    pub fn check(&self, markers: usize, thrusters: usize) -> Result<(), String> {
        let duration = |d: f64| {
            if d.is_finite() && d > 0.0 {
                Ok(())
            } else {
                Err(format!(
                    "duration {d}: must be a positive number of seconds"
                ))
            }
        };
        let marker = |m: usize| {
            if m < markers {
                Ok(())
            } else {
                Err(format!("marker {m}: the scene has {markers} marker(s)"))
            }
        };
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} {v}: must be finite"))
            }
        };
        if let When::Time(t) = self.at
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(format!("at {t}: must be a time of zero or more seconds"));
        }
        match &self.kind {
            FaultKind::Blackout { duration: d }
            | FaultKind::Freeze { duration: d, .. }
            | FaultKind::Phantom { duration: d, .. } => {
                duration(*d)?;
                if let FaultKind::Phantom { marker: m, .. } = &self.kind {
                    marker(*m)?;
                }
            }
            FaultKind::Thruster { thruster, fraction } => {
                if *thruster >= thrusters {
                    return Err(format!(
                        "thruster {thruster}: the vehicle has {thrusters} thruster(s)"
                    ));
                }
                if !(0.0..=1.0).contains(fraction) {
                    return Err(format!("fraction {fraction}: must lie between 0 and 1"));
                }
            }
            FaultKind::Displace {
                marker: m,
                dx,
                dy,
                turn,
            } => {
                marker(*m)?;
                finite("dx", *dx)?;
                finite("dy", *dy)?;
                finite("turn", *turn)?;
            }
            FaultKind::Knock { dx, dy } => {
                finite("dx", *dx)?;
                finite("dy", *dy)?;
            }
            FaultKind::Misread {
                marker: m,
                reads_as,
                duration: d,
            } => {
                marker(*m)?;
                marker(*reads_as)?;
                if m == reads_as {
                    return Err(format!("marker {m} misread as itself"));
                }
                duration(*d)?;
            }
            FaultKind::Bias {
                bias, duration: d, ..
            } => {
                finite("bias", *bias)?;
                duration(*d)?;
            }
            FaultKind::Gust {
                velocity,
                duration: d,
            } => {
                for v in velocity {
                    finite("velocity", *v)?;
                }
                duration(*d)?;
            }
        }
        Ok(())
    }

    /// The fault's name, as the command line spells it.
    pub fn name(&self) -> &'static str {
        match self.kind {
            FaultKind::Blackout { .. } => "blackout",
            FaultKind::Thruster { .. } => "thruster",
            FaultKind::Displace { .. } => "displace",
            FaultKind::Knock { .. } => "knock",
            FaultKind::Phantom { .. } => "phantom",
            FaultKind::Misread { .. } => "misread",
            FaultKind::Freeze { .. } => "freeze",
            FaultKind::Bias { .. } => "bias",
            FaultKind::Gust { .. } => "gust",
        }
    }

    /// How long it lasts once it strikes, s (infinite: from then on, or
    /// once).
    pub fn duration(&self) -> f64 {
        match self.kind {
            FaultKind::Blackout { duration }
            | FaultKind::Phantom { duration, .. }
            | FaultKind::Misread { duration, .. }
            | FaultKind::Freeze { duration, .. }
            | FaultKind::Bias { duration, .. }
            | FaultKind::Gust { duration, .. } => duration,
            _ => f64::INFINITY,
        }
    }
}

/// The command line's spelling, which `Fault::parse` reads back.
impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.name())?;
        match self.at {
            When::Time(t) => write!(f, ",at={t}")?,
            When::Action(a) => write!(f, ",action={a}")?,
        }
        let sensor = |s: SensorName| match s {
            SensorName::Depth => "depth",
            SensorName::Attitude => "attitude",
        };
        match &self.kind {
            FaultKind::Blackout { duration } => write!(f, ",for={duration}"),
            FaultKind::Thruster { thruster, fraction } => {
                write!(f, ",index={thruster},fraction={fraction}")
            }
            FaultKind::Displace {
                marker,
                dx,
                dy,
                turn,
            } => {
                write!(f, ",marker={marker},dx={dx},dy={dy},turn={turn}")
            }
            FaultKind::Knock { dx, dy } => write!(f, ",dx={dx},dy={dy}"),
            FaultKind::Phantom { marker, duration } => write!(f, ",marker={marker},for={duration}"),
            FaultKind::Misread {
                marker,
                reads_as,
                duration,
            } => write!(f, ",marker={marker},as={reads_as},for={duration}"),
            FaultKind::Freeze {
                sensor: s,
                duration,
            } => {
                write!(f, ",sensor={},for={duration}", sensor(*s))
            }
            FaultKind::Bias {
                sensor: s,
                bias,
                duration,
            } => write!(f, ",sensor={},value={bias},for={duration}", sensor(*s)),
            FaultKind::Gust { velocity, duration } => write!(
                f,
                ",vx={},vy={},vz={},for={duration}",
                velocity[0], velocity[1], velocity[2]
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_lines_spelling_reads_each_kind() {
        let f = Fault::parse("blackout,at=120,for=10").unwrap();
        assert_eq!(f.at, When::Time(120.0));
        assert_eq!(f.kind, FaultKind::Blackout { duration: 10.0 });
        let f = Fault::parse("displace, action=5, marker=1, dx=0.05").unwrap();
        assert_eq!(f.at, When::Action(5));
        assert_eq!(
            f.kind,
            FaultKind::Displace {
                marker: 1,
                dx: 0.05,
                dy: 0.0,
                turn: 0.0
            }
        );
        let f = Fault::parse("thruster,at=0,index=4").unwrap();
        assert_eq!(
            f.kind,
            FaultKind::Thruster {
                thruster: 4,
                fraction: 0.0
            }
        );
        let f = Fault::parse("bias,at=3,sensor=attitude,value=0.02,for=30").unwrap();
        assert_eq!(f.name(), "bias");
        assert_eq!(f.duration(), 30.0);
    }

    #[test]
    fn every_kind_reads_back_what_it_writes() {
        for spec in [
            "blackout,at=120,for=10",
            "thruster,at=60,index=4,fraction=0.5",
            "displace,action=3,marker=1,dx=0.05,dy=-0.01,turn=0.2",
            "knock,action=7,dx=0.03,dy=0",
            "phantom,at=5,marker=2,for=30",
            "misread,at=5,marker=0,as=1,for=30",
            "freeze,at=5,sensor=depth,for=10",
            "bias,at=5,sensor=attitude,value=0.02,for=10",
            "gust,at=5,vx=0.3,vy=-0.1,vz=0,for=20",
        ] {
            let f = Fault::parse(spec).unwrap();
            assert_eq!(f.to_string(), spec);
            assert_eq!(Fault::parse(&f.to_string()).unwrap(), f);
        }
    }

    #[test]
    fn a_bad_spelling_says_what_is_wrong() {
        for (spec, says) in [
            ("blackout,for=10", "`at` or `action` is missing"),
            ("blackout,at=1", "`for` is missing"),
            ("blackout,at=1,for=-2", "positive number of seconds"),
            ("blackout,at=1,for=2,dx=3", "`dx` is not a key"),
            ("sneeze,at=1", "unknown kind `sneeze`"),
            ("thruster,at=1,index=2,fraction=1.5", "between 0 and 1"),
            ("misread,at=1,marker=1,as=1,for=3", "misread as itself"),
            ("freeze,at=1,sensor=sonar,for=3", "depth and attitude"),
            ("gust,at=1,at=2,for=3", "given twice"),
            ("knock,action=x", "not an index"),
        ] {
            let e = Fault::parse(spec).unwrap_err().to_string();
            assert!(e.contains(says), "{spec}: {e}");
            assert!(e.starts_with(&format!("fault = {spec}")), "{e}");
        }
    }
}
