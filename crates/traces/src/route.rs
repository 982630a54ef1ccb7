//! A straight road: length, speed-limit zones, stop signs and fixed-time traffic lights.
//!
//! [`RouteSpec`] is the raw form read from a route file (`docs/route-format.md`);
//! [`RouteSpec::check`] turns it into a [`Route`], the only form the models accept.

use serde::{Deserialize, Serialize};

use crate::{Phase, TraceError};

/// Metres per second in one mile per hour.
pub const MPS_PER_MPH: f64 = 0.44704;

/// Closest two stops may stand, m.
const MIN_STOP_GAP_M: f64 = 10.0;

/// A route as written in a route file. Unchecked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteSpec {
    /// Free-form name.
    #[serde(default)]
    pub name: String,
    /// Length of the road, m.
    pub length_m: f64,
    /// Speed-limit zones, covering the whole road without gaps or overlaps.
    pub zones: Vec<ZoneSpec>,
    /// Stop signs.
    #[serde(default)]
    pub stop_signs: Vec<StopSignSpec>,
    /// Signalized intersections.
    #[serde(default)]
    pub signals: Vec<SignalSpec>,
}

/// One speed-limit zone `[start_m, end_m)`, limit in m/s or in mph (exactly one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoneSpec {
    /// Start, m.
    pub start_m: f64,
    /// End, m.
    pub end_m: f64,
    /// Limit, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_mps: Option<f64>,
    /// Limit, mph (converted to m/s on checking).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_mph: Option<f64>,
}

/// A stop sign with its stop line at `x_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopSignSpec {
    /// Position of the stop line, m.
    pub x_m: f64,
}

/// A signalized intersection with a fixed-time program.
///
/// The program repeats green, yellow, red. Green starts at `t = offset_s` (and every cycle
/// before and after it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalSpec {
    /// Position of the stop line, m.
    pub x_m: f64,
    /// Green time, s.
    pub green_s: f64,
    /// Yellow time, s.
    pub yellow_s: f64,
    /// Red time, s.
    pub red_s: f64,
    /// Cycle, s; optional, and when given it must equal green + yellow + red.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_s: Option<f64>,
    /// Time at which a green phase starts, s.
    #[serde(default)]
    pub offset_s: f64,
}

/// A speed-limit zone of a checked route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zone {
    /// Start, m.
    pub start_m: f64,
    /// End, m.
    pub end_m: f64,
    /// Limit, m/s.
    pub limit_mps: f64,
}

/// A checked fixed-time light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    /// Position of the stop line, m.
    pub x_m: f64,
    /// Green time, s.
    pub green_s: f64,
    /// Yellow time, s.
    pub yellow_s: f64,
    /// Red time, s.
    pub red_s: f64,
    /// Time at which a green phase starts, s.
    pub offset_s: f64,
}

/// The state of a light at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightState {
    /// Current phase (never [`Phase::None`]).
    pub phase: Phase,
    /// Time until the phase changes, s (> 0).
    pub time_to_change_s: f64,
}

impl Signal {
    /// Cycle length, s.
    pub fn cycle_s(&self) -> f64 {
        self.green_s + self.yellow_s + self.red_s
    }

    /// Phase at time `t` and time to its next change.
    pub fn state_at(&self, t: f64) -> LightState {
        let tau = (t - self.offset_s).rem_euclid(self.cycle_s());
        let (phase, end) = if tau < self.green_s {
            (Phase::Green, self.green_s)
        } else if tau < self.green_s + self.yellow_s {
            (Phase::Yellow, self.green_s + self.yellow_s)
        } else {
            (Phase::Red, self.cycle_s())
        };
        LightState {
            phase,
            time_to_change_s: (end - tau).max(f64::MIN_POSITIVE),
        }
    }

    /// Phase at time `t`.
    pub fn phase_at(&self, t: f64) -> Phase {
        self.state_at(t).phase
    }

    /// Earliest time `≥ t` at which the light is green.
    pub fn next_green_at(&self, t: f64) -> f64 {
        let s = self.state_at(t);
        match s.phase {
            Phase::Green => t,
            Phase::Yellow => t + s.time_to_change_s + self.red_s,
            _ => t + s.time_to_change_s,
        }
    }
}

/// What makes a driver stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    /// A stop sign: always stop, dwell, go.
    Sign,
    /// The light with this index in [`Route::signals`]: stop when red or not clearable yellow.
    Signal(usize),
}

/// A place on the route where the driver may have to stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Position of the stop line, m.
    pub x_m: f64,
    /// Sign or light.
    pub kind: StopKind,
}

/// A checked route. Zones are sorted and tile `[0, length)`; stops are sorted by position.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    name: String,
    length_m: f64,
    zones: Vec<Zone>,
    signals: Vec<Signal>,
    stops: Vec<Stop>,
}

fn positive(field: String, value: f64) -> Result<f64, TraceError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(TraceError::RouteValue {
            field,
            value,
            reason: "must be finite and > 0",
        })
    }
}

impl RouteSpec {
    /// Validates the spec into a [`Route`].
    pub fn check(&self) -> Result<Route, TraceError> {
        let length_m = positive("length_m".into(), self.length_m)?;
        if self.zones.is_empty() {
            return Err(TraceError::ZoneGap {
                from_m: 0.0,
                to_m: length_m,
            });
        }
        let mut zones = Vec::with_capacity(self.zones.len());
        for (i, z) in self.zones.iter().enumerate() {
            let limit = match (z.limit_mps, z.limit_mph) {
                (Some(v), None) => v,
                (None, Some(mph)) => mph * MPS_PER_MPH,
                _ => return Err(TraceError::ZoneLimitUnit { index: i }),
            };
            let limit_mps = positive(format!("zones[{i}].limit"), limit)?;
            for (name, v) in [("start_m", z.start_m), ("end_m", z.end_m)] {
                if !v.is_finite() || v < 0.0 || v > length_m {
                    return Err(TraceError::RouteValue {
                        field: format!("zones[{i}].{name}"),
                        value: v,
                        reason: "must lie on the road, 0 ≤ x ≤ length_m",
                    });
                }
            }
            if z.end_m <= z.start_m {
                return Err(TraceError::RouteValue {
                    field: format!("zones[{i}].end_m"),
                    value: z.end_m,
                    reason: "must be greater than start_m",
                });
            }
            zones.push((
                i,
                Zone {
                    start_m: z.start_m,
                    end_m: z.end_m,
                    limit_mps,
                },
            ));
        }
        zones.sort_by(|a, b| a.1.start_m.total_cmp(&b.1.start_m));
        let mut covered = 0.0;
        for w in zones.windows(2) {
            let ((i, a), (j, b)) = (w[0], w[1]);
            if b.start_m < a.end_m {
                return Err(TraceError::ZonesOverlap {
                    first: i,
                    first_start_m: a.start_m,
                    first_end_m: a.end_m,
                    second: j,
                    second_start_m: b.start_m,
                });
            }
        }
        for (_, z) in &zones {
            if z.start_m > covered {
                return Err(TraceError::ZoneGap {
                    from_m: covered,
                    to_m: z.start_m,
                });
            }
            covered = z.end_m;
        }
        if covered < length_m {
            return Err(TraceError::ZoneGap {
                from_m: covered,
                to_m: length_m,
            });
        }

        let on_road = |what: String, x: f64| {
            if x.is_finite() && x > 0.0 && x < length_m {
                Ok(x)
            } else {
                Err(TraceError::OffRoad {
                    what,
                    x_m: x,
                    length_m,
                })
            }
        };
        let mut named: Vec<(String, Stop)> = Vec::new();
        for (i, s) in self.stop_signs.iter().enumerate() {
            let x_m = on_road(format!("stop_signs[{i}]"), s.x_m)?;
            named.push((
                format!("stop_signs[{i}]"),
                Stop {
                    x_m,
                    kind: StopKind::Sign,
                },
            ));
        }
        let mut signals = Vec::with_capacity(self.signals.len());
        for (i, s) in self.signals.iter().enumerate() {
            let x_m = on_road(format!("signals[{i}]"), s.x_m)?;
            let green_s = positive(format!("signals[{i}].green_s"), s.green_s)?;
            let yellow_s = positive(format!("signals[{i}].yellow_s"), s.yellow_s)?;
            let red_s = positive(format!("signals[{i}].red_s"), s.red_s)?;
            if !s.offset_s.is_finite() {
                return Err(TraceError::RouteValue {
                    field: format!("signals[{i}].offset_s"),
                    value: s.offset_s,
                    reason: "must be finite",
                });
            }
            let sum_s = green_s + yellow_s + red_s;
            if let Some(cycle_s) = s.cycle_s
                && (cycle_s - sum_s).abs() > 1e-9 * sum_s.max(1.0)
            {
                return Err(TraceError::CycleMismatch {
                    index: i,
                    cycle_s,
                    sum_s,
                });
            }
            signals.push(Signal {
                x_m,
                green_s,
                yellow_s,
                red_s,
                offset_s: s.offset_s,
            });
            named.push((
                format!("signals[{i}]"),
                Stop {
                    x_m,
                    kind: StopKind::Signal(i),
                },
            ));
        }
        named.sort_by(|a, b| a.1.x_m.total_cmp(&b.1.x_m));
        for w in named.windows(2) {
            if w[1].1.x_m - w[0].1.x_m < MIN_STOP_GAP_M {
                return Err(TraceError::StopsTooClose {
                    first: w[0].0.clone(),
                    first_x_m: w[0].1.x_m,
                    second: w[1].0.clone(),
                    second_x_m: w[1].1.x_m,
                    min_gap_m: MIN_STOP_GAP_M,
                });
            }
        }
        Ok(Route {
            name: self.name.clone(),
            length_m,
            zones: zones.into_iter().map(|(_, z)| z).collect(),
            signals,
            stops: named.into_iter().map(|(_, s)| s).collect(),
        })
    }
}

impl Route {
    /// Name from the route file.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Length, m.
    pub fn length_m(&self) -> f64 {
        self.length_m
    }

    /// Speed-limit zones, sorted, tiling the road.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// Lights, in file order (indices match [`StopKind::Signal`]).
    pub fn signals(&self) -> &[Signal] {
        &self.signals
    }

    /// Every stop sign and light, sorted by position.
    pub fn stops(&self) -> &[Stop] {
        &self.stops
    }

    /// Speed limit at `x`, m/s. Before the start the first zone's; past the end the last one's.
    pub fn speed_limit_at(&self, x: f64) -> f64 {
        let i = self.zones.partition_point(|z| z.end_m <= x);
        self.zones[i.min(self.zones.len() - 1)].limit_mps
    }

    /// The first stop sign or light strictly ahead of `x`.
    pub fn next_stop_after(&self, x: f64) -> Option<Stop> {
        let i = self.stops.partition_point(|s| s.x_m <= x);
        self.stops.get(i).copied()
    }

    /// The first light strictly ahead of `x`, with its index.
    pub fn next_signal_after(&self, x: f64) -> Option<(usize, &Signal)> {
        self.stops[self.stops.partition_point(|s| s.x_m <= x)..]
            .iter()
            .find_map(|s| match s.kind {
                StopKind::Signal(i) => Some((i, &self.signals[i])),
                StopKind::Sign => None,
            })
    }

    /// Distance to and phase of the next light as a driver at `x` sees it at time `t`
    /// (`(None, Phase::None)` past the last light): the trace channels `d_tl_m` and `tl_phase`.
    pub fn light_ahead(&self, x: f64, t: f64) -> (Option<f64>, Phase) {
        match self.next_signal_after(x) {
            Some((_, s)) => (Some(s.x_m - x), s.phase_at(t)),
            None => (None, Phase::None),
        }
    }

    /// Distance to the next light at `x` and its state at `t` (phase and time to the next
    /// change, as a connected vehicle reads them from the light's signal phase and timing
    /// messages); `None` past the last light.
    pub fn light_state_ahead(&self, x: f64, t: f64) -> Option<(f64, LightState)> {
        self.next_signal_after(x)
            .map(|(_, s)| (s.x_m - x, s.state_at(t)))
    }

    /// A cursor answering [`Self::speed_limit_at`] and [`Self::light_ahead`] with the same
    /// results in amortised O(1) per query when queries move forward (as along a run).
    pub fn cursor(&self) -> RouteCursor<'_> {
        RouteCursor::new(self)
    }

    /// The raw form, for writing back to a file (limits in m/s).
    pub fn to_spec(&self) -> RouteSpec {
        RouteSpec {
            name: self.name.clone(),
            length_m: self.length_m,
            zones: self
                .zones
                .iter()
                .map(|z| ZoneSpec {
                    start_m: z.start_m,
                    end_m: z.end_m,
                    limit_mps: Some(z.limit_mps),
                    limit_mph: None,
                })
                .collect(),
            stop_signs: self
                .stops
                .iter()
                .filter(|s| s.kind == StopKind::Sign)
                .map(|s| StopSignSpec { x_m: s.x_m })
                .collect(),
            signals: self
                .signals
                .iter()
                .map(|s| SignalSpec {
                    x_m: s.x_m,
                    green_s: s.green_s,
                    yellow_s: s.yellow_s,
                    red_s: s.red_s,
                    cycle_s: None,
                    offset_s: s.offset_s,
                })
                .collect(),
        }
    }
}

/// Sequential queries of one [`Route`]: the speed limit and the light ahead along a trajectory.
///
/// Gives exactly what [`Route::speed_limit_at`] and [`Route::light_ahead`] give, for queries in
/// any order; it is fast when position and time mostly move forward, as along a run, because it
/// walks from the previous answer instead of searching, and reuses the light's phase while the
/// query time stays safely inside the phase it last computed.
#[derive(Debug, Clone)]
pub struct RouteCursor<'a> {
    route: &'a Route,
    /// Zone of the last limit query.
    zone: usize,
    /// First stop strictly ahead of the last light query's position.
    stop: usize,
    /// First light at or after `stop`: (stop index, signal index).
    light: Option<(usize, usize)>,
    /// Last phase computed: signal index, the time it was computed at, the open interval of
    /// later times over which it certainly holds, and the phase.
    clock: Option<(usize, f64, f64, f64, Phase)>,
}

impl<'a> RouteCursor<'a> {
    fn new(route: &'a Route) -> Self {
        let mut c = Self {
            route,
            zone: 0,
            stop: 0,
            light: None,
            clock: None,
        };
        c.find_light();
        c
    }

    fn find_light(&mut self) {
        let from = self.stop;
        self.light = self.route.stops[from..]
            .iter()
            .enumerate()
            .find_map(|(k, s)| match s.kind {
                StopKind::Signal(i) => Some((from + k, i)),
                StopKind::Sign => None,
            });
    }

    /// Speed limit at `x`, m/s (as [`Route::speed_limit_at`]).
    #[inline]
    pub fn speed_limit_at(&mut self, x: f64) -> f64 {
        if x.is_nan() {
            return self.route.speed_limit_at(x);
        }
        let z = &self.route.zones;
        // The zone is the first whose end lies beyond `x`, or the last one.
        while self.zone + 1 < z.len() && z[self.zone].end_m <= x {
            self.zone += 1;
        }
        while self.zone > 0 && z[self.zone - 1].end_m > x {
            self.zone -= 1;
        }
        z[self.zone].limit_mps
    }

    /// Distance to and phase of the next light at `(x, t)` (as [`Route::light_ahead`]).
    #[inline]
    pub fn light_ahead(&mut self, x: f64, t: f64) -> (Option<f64>, Phase) {
        if x.is_nan() {
            return self.route.light_ahead(x, t);
        }
        let stops = &self.route.stops;
        let before = self.stop;
        while self.stop < stops.len() && stops[self.stop].x_m <= x {
            self.stop += 1;
        }
        while self.stop > 0 && stops[self.stop - 1].x_m > x {
            self.stop -= 1;
        }
        if self.stop != before {
            self.find_light();
        }
        let Some((li, si)) = self.light else {
            return (None, Phase::None);
        };
        (Some(stops[li].x_m - x), self.phase(si, t))
    }

    #[inline]
    fn phase(&mut self, si: usize, t: f64) -> Phase {
        if let Some((ci, at, lo, hi, phase)) = self.clock
            && ci == si
            && (t == at || (t > lo && t < hi))
        {
            return phase;
        }
        let sig = &self.route.signals[si];
        let st = sig.state_at(t);
        let change = t + st.time_to_change_s;
        // Away from both ends of the phase a fresh computation cannot differ: the slack covers
        // the rounding of `t − offset` in `Signal::state_at` anywhere in the interval.
        let slack = 1e-6
            + 8.0 * f64::EPSILON * (t.abs() + change.abs() + sig.offset_s.abs() + sig.cycle_s());
        self.clock = Some((si, t, t + slack, change - slack, st.phase));
        st.phase
    }
}
