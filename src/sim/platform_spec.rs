//! The platform's motion as a short text spec (docs/design.md section 9): `flat`, `pitch:7`,
//! `roll:-5`, `sine-pitch:7@0.25`, `sine-roll:5@0.1`, `sine-both:7@0.25,5@0.1`.
//! Angles in degrees, frequencies in Hz; positive pitch rises along +x (uphill).

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;

/// The motion about one axis of the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisMotion {
    /// A fixed angle (degrees).
    Static { angle_deg: f64 },
    /// `angle(t) = amplitude · sin(2π f t)`.
    Sine {
        amplitude_deg: f64,
        frequency_hz: f64,
    },
}

impl AxisMotion {
    pub const ZERO: AxisMotion = AxisMotion::Static { angle_deg: 0.0 };

    /// Angle at time `t_s` (radians).
    pub fn angle_rad(&self, t_s: f64) -> f64 {
        match *self {
            AxisMotion::Static { angle_deg } => angle_deg.to_radians(),
            AxisMotion::Sine {
                amplitude_deg,
                frequency_hz,
            } => amplitude_deg.to_radians() * (std::f64::consts::TAU * frequency_hz * t_s).sin(),
        }
    }

    /// Angular velocity at time `t_s` (rad/s).
    pub fn rate_rad_s(&self, t_s: f64) -> f64 {
        match *self {
            AxisMotion::Static { .. } => 0.0,
            AxisMotion::Sine {
                amplitude_deg,
                frequency_hz,
            } => {
                let w = std::f64::consts::TAU * frequency_hz;
                amplitude_deg.to_radians() * w * (w * t_s).cos()
            }
        }
    }

    /// The largest absolute angle this motion reaches (degrees).
    pub fn max_abs_deg(&self) -> f64 {
        match *self {
            AxisMotion::Static { angle_deg } => angle_deg.abs(),
            AxisMotion::Sine { amplitude_deg, .. } => amplitude_deg.abs(),
        }
    }
}

/// Pitch (about y) and roll (about x) motion of the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformSpec {
    pub pitch: AxisMotion,
    pub roll: AxisMotion,
}

impl PlatformSpec {
    pub const FLAT: PlatformSpec = PlatformSpec {
        pitch: AxisMotion::ZERO,
        roll: AxisMotion::ZERO,
    };

    pub fn static_pitch_deg(angle_deg: f64) -> Self {
        PlatformSpec {
            pitch: AxisMotion::Static { angle_deg },
            roll: AxisMotion::ZERO,
        }
    }

    pub fn sine_pitch(amplitude_deg: f64, frequency_hz: f64) -> Self {
        PlatformSpec {
            pitch: AxisMotion::Sine {
                amplitude_deg,
                frequency_hz,
            },
            roll: AxisMotion::ZERO,
        }
    }

    pub fn sine_both(pitch: (f64, f64), roll: (f64, f64)) -> Self {
        PlatformSpec {
            pitch: AxisMotion::Sine {
                amplitude_deg: pitch.0,
                frequency_hz: pitch.1,
            },
            roll: AxisMotion::Sine {
                amplitude_deg: roll.0,
                frequency_hz: roll.1,
            },
        }
    }

    /// The largest absolute tilt about either axis (degrees).
    pub fn max_abs_deg(&self) -> f64 {
        self.pitch.max_abs_deg().max(self.roll.max_abs_deg())
    }

    /// The longest period of its moving axes (s); `None` for a static platform (or one
    /// at 0 Hz).
    pub fn longest_period_s(&self) -> Option<f64> {
        [self.pitch, self.roll]
            .iter()
            .filter_map(|m| match *m {
                AxisMotion::Sine { frequency_hz, .. } if frequency_hz > 0.0 => {
                    Some(1.0 / frequency_hz)
                }
                _ => None,
            })
            .reduce(f64::max)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("malformed platform spec {spec:?}: {reason} (expected flat, pitch:DEG, roll:DEG, sine-pitch:DEG@HZ, sine-roll:DEG@HZ or sine-both:DEG@HZ,DEG@HZ)")]
pub struct PlatformSpecError {
    pub spec: String,
    pub reason: String,
}

fn parse_number(text: &str, what: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{what} {text:?} is not a number"))?;
    if !value.is_finite() {
        return Err(format!("{what} {text:?} is not finite"));
    }
    Ok(value)
}

/// The fastest platform oscillation (Hz): 10 physics steps per period at the slowest
/// physics rate (`sim.physics_hz` ≥ 50), so the motion is resolved rather than aliased (at
/// 100 Hz physics, 1000 Hz samples as a platform that barely moves); the paper's go to
/// 0.25 Hz.
pub const MAX_FREQUENCY_HZ: f64 = 5.0;
/// The largest tilt (degrees, exclusive): beyond it the platform is a wall.
pub const MAX_TILT_DEG: f64 = 90.0;

fn parse_sine(text: &str) -> Result<AxisMotion, String> {
    let (amplitude, frequency) = text
        .split_once('@')
        .ok_or_else(|| format!("{text:?} lacks '@' between degrees and Hz"))?;
    let amplitude_deg = parse_number(amplitude, "amplitude")?;
    let frequency_hz = parse_number(frequency, "frequency")?;
    if frequency_hz < 0.0 {
        return Err(format!("frequency {frequency_hz} Hz is negative"));
    }
    if frequency_hz > MAX_FREQUENCY_HZ {
        return Err(format!(
            "frequency {} Hz is above {MAX_FREQUENCY_HZ} Hz: the physics (at \
             least 50 Hz) would sample it in fewer than 10 steps per period and alias it to \
             a slower motion (the paper's platforms go to 0.25 Hz)",
            frequency.trim()
        ));
    }
    if amplitude_deg.abs() >= MAX_TILT_DEG {
        return Err(format!(
            "amplitude {} degrees: the tilt must stay below {MAX_TILT_DEG} degrees",
            amplitude.trim()
        ));
    }
    Ok(AxisMotion::Sine {
        amplitude_deg,
        frequency_hz,
    })
}

impl FromStr for PlatformSpec {
    type Err = PlatformSpecError;

    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let fail = |reason: String| PlatformSpecError {
            spec: spec.to_string(),
            reason,
        };
        let trimmed = spec.trim();
        if trimmed == "flat" {
            return Ok(PlatformSpec::FLAT);
        }
        let (kind, args) = trimmed
            .split_once(':')
            .ok_or_else(|| fail("no ':' after the kind".into()))?;
        let mut out = PlatformSpec::FLAT;
        match kind {
            "pitch" => {
                out.pitch = AxisMotion::Static {
                    angle_deg: parse_number(args, "angle").map_err(fail)?,
                }
            }
            "roll" => {
                out.roll = AxisMotion::Static {
                    angle_deg: parse_number(args, "angle").map_err(fail)?,
                }
            }
            "sine-pitch" => out.pitch = parse_sine(args).map_err(fail)?,
            "sine-roll" => out.roll = parse_sine(args).map_err(fail)?,
            "sine-both" => {
                let (pitch, roll) = args
                    .split_once(',')
                    .ok_or_else(|| fail("sine-both needs PITCH@HZ,ROLL@HZ".into()))?;
                out.pitch = parse_sine(pitch).map_err(fail)?;
                out.roll = parse_sine(roll).map_err(fail)?;
            }
            other => return Err(fail(format!("unknown kind {other:?}"))),
        }
        if out.max_abs_deg() >= MAX_TILT_DEG {
            return Err(fail(format!("tilt must stay below {MAX_TILT_DEG} degrees")));
        }
        Ok(out)
    }
}

fn fmt_axis(f: &mut fmt::Formatter<'_>, name: &str, m: &AxisMotion) -> fmt::Result {
    match m {
        AxisMotion::Static { angle_deg } => write!(f, "{name}:{angle_deg}"),
        AxisMotion::Sine {
            amplitude_deg,
            frequency_hz,
        } => write!(f, "sine-{name}:{amplitude_deg}@{frequency_hz}"),
    }
}

impl fmt::Display for PlatformSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use AxisMotion::*;
        match (&self.pitch, &self.roll) {
            (Static { angle_deg: p }, Static { angle_deg: r }) if *p == 0.0 && *r == 0.0 => {
                write!(f, "flat")
            }
            (
                Sine {
                    amplitude_deg: pa,
                    frequency_hz: pf,
                },
                Sine {
                    amplitude_deg: ra,
                    frequency_hz: rf,
                },
            ) => write!(f, "sine-both:{pa}@{pf},{ra}@{rf}"),
            (p, Static { angle_deg: r }) if *r == 0.0 => fmt_axis(f, "pitch", p),
            (Static { angle_deg: p }, r) if *p == 0.0 => fmt_axis(f, "roll", r),
            // Static pitch with a nonzero roll has no spec of its own: show the pitch part.
            (p, _) => fmt_axis(f, "pitch", p),
        }
    }
}

impl Serialize for PlatformSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for PlatformSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_documented_form_and_prints_it_back() {
        for spec in [
            "flat",
            "pitch:7",
            "pitch:-7",
            "roll:5",
            "sine-pitch:7@0.25",
            "sine-roll:5@0.1",
            "sine-both:7@0.25,5@0.1",
        ] {
            let parsed: PlatformSpec = spec.parse().unwrap();
            assert_eq!(parsed.to_string(), spec);
        }
    }

    #[test]
    fn sine_follows_the_formula() {
        let p: PlatformSpec = "sine-pitch:7@0.25".parse().unwrap();
        assert!((p.pitch.angle_rad(1.0) - 7f64.to_radians()).abs() < 1e-12);
        assert!(p.pitch.angle_rad(2.0).abs() < 1e-12);
        assert_eq!(p.roll.angle_rad(1.0), 0.0);
    }

    #[test]
    fn rejects_malformed_specs() {
        for bad in [
            "",
            "tilt:3",
            "pitch",
            "pitch:abc",
            "pitch:NaN",
            "sine-pitch:7",
            "sine-pitch:7@-1",
            "sine-both:7@0.1",
            "pitch:95",
        ] {
            assert!(bad.parse::<PlatformSpec>().is_err(), "{bad:?} accepted");
        }
    }

    /// `@1e308` used to pass and fail later ("step called after the episode ended"), and
    /// `@1000` to alias to a platform that barely moves at 100 Hz physics (#28).
    #[test]
    fn a_platform_too_fast_to_simulate_is_refused_with_the_reason() {
        for bad in [
            "sine-pitch:7@1e308",
            "sine-pitch:7@1000",
            "sine-both:7@0.1,5@6",
        ] {
            let e = bad.parse::<PlatformSpec>().unwrap_err().to_string();
            assert!(
                e.contains("above 5 Hz") && e.contains("alias"),
                "{bad}: {e}"
            );
        }
        let e = "sine-roll:95@0.1".parse::<PlatformSpec>().unwrap_err();
        assert!(e.to_string().contains("below 90 degrees"), "{e}");
        assert!("sine-pitch:7@5".parse::<PlatformSpec>().is_ok());
        let e = "sine-pitch:7@1e308".parse::<PlatformSpec>().unwrap_err();
        assert!(e.to_string().contains("frequency 1e308 Hz"), "{e}");
    }
}
