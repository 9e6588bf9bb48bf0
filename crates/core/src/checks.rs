//! Checks of a calibration with survey shots (`calibration.md` §5.2, done right) and with raw
//! check shots taken in calibration mode.
//!
//! A leg is a run of repeated shots between two stations. Three checks: the spread of one leg's
//! shots (taken at different rolls) about their mean direction; forward against back (a leg and
//! its reverse, the reverse negated in all three components, TopoDroid only flipped the
//! horizontal part); and triangle closures. The angles are real angles: TopoDroid divided by the
//! length of the summed shots, which understates them by the number of shots.

use std::collections::HashMap;

use nalgebra::Vector3;

use crate::angles::direction;
use crate::coeff::Coefficients;
use crate::shot::Shot;

/// One survey shot: stations, length in metres, azimuth and clino in degrees (positive up).
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyShot {
    /// From station.
    pub from: String,
    /// To station.
    pub to: String,
    /// Length, metres.
    pub length: f64,
    /// Azimuth, degrees.
    pub azimuth_deg: f64,
    /// Clino, degrees.
    pub clino_deg: f64,
    /// Roll, degrees, if recorded.
    pub roll_deg: Option<f64>,
}

impl SurveyShot {
    /// The shot as a vector in (east, north, up), metres.
    #[must_use]
    pub fn vector(&self) -> Vector3<f64> {
        let (b, c) = (self.azimuth_deg.to_radians(), self.clino_deg.to_radians());
        self.length * Vector3::new(c.cos() * b.sin(), c.cos() * b.cos(), c.sin())
    }
}

/// Limits above which a check is flagged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckSettings {
    /// Largest angle of a leg's shot to the leg's mean direction, degrees.
    pub roll_spread_deg: f64,
    /// Largest angle between a leg and its reversed back leg, degrees; also the limit of a
    /// triangle's angular misclosure.
    pub back_deg: f64,
}

impl Default for CheckSettings {
    fn default() -> Self {
        Self {
            roll_spread_deg: 0.5,
            back_deg: 1.0,
        }
    }
}

/// The checks of one leg: its forward shots (from → to, as first surveyed) and its back shots.
#[derive(Debug, Clone, PartialEq)]
pub struct LegCheck {
    /// From station.
    pub from: String,
    /// To station.
    pub to: String,
    /// Forward shots.
    pub shots: usize,
    /// Back shots (to → from).
    pub back_shots: usize,
    /// Mean length, metres.
    pub length: f64,
    /// Each shot's angle to the mean direction of its kind (forward, then back), degrees.
    pub spread_deg: Vec<f64>,
    /// RMS of those angles.
    pub spread_rms_deg: f64,
    /// Largest of them.
    pub spread_max_deg: f64,
    /// Whether the largest exceeds the limit.
    pub roll_flagged: bool,
    /// Angle between the forward mean direction and the reversed back mean, degrees.
    pub back_deg: Option<f64>,
    /// Whether that angle exceeds the limit.
    pub back_flagged: bool,
}

/// A triangle of legs and its closure.
#[derive(Debug, Clone, PartialEq)]
pub struct Triangle {
    /// The three stations.
    pub stations: [String; 3],
    /// Length of the misclosure vector, metres.
    pub closure: f64,
    /// Sum of the three legs' lengths, metres.
    pub loop_length: f64,
    /// Misclosure as a percentage of the loop length.
    pub percent: f64,
    /// The angular error per leg that would explain the misclosure: closure / √(ΣL²), degrees.
    pub closure_deg: f64,
    /// Whether `closure_deg` exceeds the back-shot limit.
    pub flagged: bool,
}

/// All checks of a set of survey shots.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// Legs in order of first appearance.
    pub legs: Vec<LegCheck>,
    /// Triangles of legs, each once.
    pub triangles: Vec<Triangle>,
}

fn mean_dir(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter()
        .map(|w| w.normalize())
        .sum::<Vector3<f64>>()
        .normalize()
}

/// Runs the three checks on survey shots. Shots between the same two stations form one leg,
/// wherever they appear: those in the direction first surveyed are its forward shots, the others
/// its back shots.
///
/// It takes time linear in the shots for the legs, and for the triangles `O(E·√E)` in the
/// station pairs `E` in the worst case (each pair is met from its end of lower degree), linear
/// for a survey's sparse network, plus the sort of the triangles found.
#[must_use]
pub fn check(shots: &[SurveyShot], settings: &CheckSettings) -> CheckReport {
    let net = Network::of(shots);
    let legs = net.legs(settings);
    let triangles = net.triangles(settings);
    CheckReport { legs, triangles }
}

/// A station pair `(from, to)` by station numbers, with the vectors of its shots.
type Pair = ((u32, u32), Vec<Vector3<f64>>);

/// Survey shots by station pair, stations numbered in order of first appearance.
struct Network<'a> {
    /// Station names by number.
    names: Vec<&'a str>,
    /// Station pairs `(from, to)` in order of first appearance, each with its shot vectors.
    pairs: Vec<Pair>,
    /// The index in `pairs` of each pair.
    index: HashMap<(u32, u32), usize>,
}

impl<'a> Network<'a> {
    fn of(shots: &'a [SurveyShot]) -> Self {
        let mut names: Vec<&str> = Vec::new();
        let mut number: HashMap<&str, u32> = HashMap::new();
        let mut station = |name: &'a str, names: &mut Vec<&'a str>| {
            *number.entry(name).or_insert_with(|| {
                names.push(name);
                u32::try_from(names.len() - 1).expect("fewer than 2^32 stations")
            })
        };
        let mut pairs: Vec<Pair> = Vec::new();
        let mut index: HashMap<(u32, u32), usize> = HashMap::new();
        for s in shots.iter().filter(|s| s.length > 0.0) {
            let key = (station(&s.from, &mut names), station(&s.to, &mut names));
            let k = *index.entry(key).or_insert_with(|| {
                pairs.push((key, Vec::new()));
                pairs.len() - 1
            });
            pairs[k].1.push(s.vector());
        }
        Self {
            names,
            pairs,
            index,
        }
    }

    /// The shots of pair `key`, if any.
    fn shots(&self, key: (u32, u32)) -> Option<&Vec<Vector3<f64>>> {
        self.index.get(&key).map(|&k| &self.pairs[k].1)
    }

    /// The leg checks: one per pair whose reverse was not met before it.
    fn legs(&self, settings: &CheckSettings) -> Vec<LegCheck> {
        let mut legs = Vec::new();
        for (k, ((a, b), fwd)) in self.pairs.iter().enumerate() {
            let rev = self.index.get(&(*b, *a)).copied();
            if a != b && rev.is_some_and(|r| r < k) {
                continue;
            }
            let back = rev.filter(|_| a != b).map(|r| &self.pairs[r].1);
            let mut spread: Vec<f64> = Vec::new();
            for set in std::iter::once(fwd).chain(back) {
                let m = mean_dir(set);
                spread.extend(set.iter().map(|w| w.angle(&m).to_degrees()));
            }
            let rms = (spread.iter().map(|a| a * a).sum::<f64>() / spread.len() as f64).sqrt();
            let max = spread.iter().copied().fold(0.0, f64::max);
            let back_deg = back.map(|b| mean_dir(fwd).angle(&(-mean_dir(b))).to_degrees());
            let all = fwd.len() + back.map_or(0, Vec::len);
            legs.push(LegCheck {
                from: self.names[*a as usize].to_owned(),
                to: self.names[*b as usize].to_owned(),
                shots: fwd.len(),
                back_shots: back.map_or(0, Vec::len),
                length: fwd
                    .iter()
                    .chain(back.into_iter().flatten())
                    .map(|w| w.norm())
                    .sum::<f64>()
                    / all as f64,
                spread_deg: spread,
                spread_rms_deg: rms,
                spread_max_deg: max,
                roll_flagged: max > settings.roll_spread_deg,
                back_deg,
                back_flagged: back_deg.is_some_and(|a| a > settings.back_deg),
            });
        }
        legs
    }

    /// One vector per station pair, both ways: the mean of the forward shots and the reversed
    /// back shots of the pair first met.
    fn edges(&self) -> HashMap<(u32, u32), Vector3<f64>> {
        let mut edges = HashMap::with_capacity(2 * self.pairs.len());
        for ((a, b), fwd) in &self.pairs {
            if a == b {
                continue;
            }
            let mut all: Vec<Vector3<f64>> = fwd.clone();
            if let Some(back) = self.shots((*b, *a)) {
                all.extend(back.iter().map(|w| -w));
            }
            let mean = all.iter().sum::<Vector3<f64>>() / all.len() as f64;
            edges.entry((*a, *b)).or_insert(mean);
            edges.entry((*b, *a)).or_insert(-mean);
        }
        edges
    }

    /// Every triangle of stations pairwise joined, each once, its stations in order of first
    /// appearance, the triangles in order of their stations.
    fn triangles(&self, settings: &CheckSettings) -> Vec<Triangle> {
        let edges = self.edges();
        let n = self.names.len();
        let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
        for &(a, b) in edges.keys() {
            neighbours[a as usize].push(b);
        }
        // Each pair is directed from the end of lower (degree, number) to the other: every
        // station then has at most √(2E) pairs out, and every triangle is met once, from its
        // lowest station in that order.
        let rank = |s: u32| (neighbours[s as usize].len(), s);
        let out: Vec<Vec<u32>> = (0..n)
            .map(|s| {
                let s = s as u32;
                let mut v: Vec<u32> = neighbours[s as usize]
                    .iter()
                    .copied()
                    .filter(|&t| rank(t) > rank(s))
                    .collect();
                v.sort_unstable();
                v
            })
            .collect();
        let mut found: Vec<[u32; 3]> = Vec::new();
        let mut mark = vec![false; n];
        for u in 0..n {
            for &v in &out[u] {
                mark[v as usize] = true;
            }
            for &v in &out[u] {
                for &w in &out[v as usize] {
                    if mark[w as usize] {
                        let mut t = [u as u32, v, w];
                        t.sort_unstable();
                        found.push(t);
                    }
                }
            }
            for &v in &out[u] {
                mark[v as usize] = false;
            }
        }
        found.sort_unstable();
        found
            .into_iter()
            .map(|[x, y, z]| {
                let (a, b, c) = (edges[&(x, y)], edges[&(y, z)], edges[&(z, x)]);
                let closure = (a + b + c).norm();
                let lengths = [a.norm(), b.norm(), c.norm()];
                let loop_length: f64 = lengths.iter().sum();
                let deg =
                    (closure / lengths.iter().map(|l| l * l).sum::<f64>().sqrt()).to_degrees();
                Triangle {
                    stations: [x, y, z].map(|s| self.names[s as usize].to_owned()),
                    closure,
                    loop_length,
                    percent: 100.0 * closure / loop_length,
                    closure_deg: deg,
                    flagged: deg > settings.back_deg,
                }
            })
            .collect()
    }
}

/// The checks of one leg of raw check shots under a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RawLeg {
    /// The leg's name.
    pub leg: String,
    /// Forward shots.
    pub forward: usize,
    /// Back shots.
    pub back: usize,
    /// RMS angle of the forward shots' calibrated directions to their mean, degrees.
    pub spread_rms_deg: f64,
    /// Angle between the forward mean and the reversed back mean, degrees, when there are back
    /// shots.
    pub back_deg: Option<f64>,
}

/// Raw check shots judged under one calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RawCheck {
    /// Each leg.
    pub legs: Vec<RawLeg>,
    /// RMS over legs of the roll spreads, degrees.
    pub spread_rms_deg: f64,
    /// RMS over legs with back shots of the forward/back angles, degrees.
    pub back_rms_deg: Option<f64>,
    /// RMS of both kinds of figure together: what calibrations are ranked by.
    pub score_deg: f64,
}

/// A leg's forward and back shot directions.
type ForwardBack = (Vec<Vector3<f64>>, Vec<Vector3<f64>>);

/// Judges raw check shots under `c`: `legs[i]` names shot i's leg and says whether it is a back
/// shot. Only usable shots count.
#[must_use]
pub fn raw_check(shots: &[Shot], legs: &[(String, bool)], c: &Coefficients) -> RawCheck {
    let mut order: Vec<String> = Vec::new();
    let mut dirs: HashMap<&str, ForwardBack> = HashMap::new();
    for (s, (leg, back)) in shots.iter().zip(legs) {
        if s.status != crate::shot::Status::Normal {
            continue;
        }
        let d = direction(
            &c.apply_g(&s.first.g_scaled()),
            &c.apply_m(&s.first.m_scaled()),
        )
        .into_inner();
        if !dirs.contains_key(leg.as_str()) {
            order.push(leg.clone());
        }
        let e = dirs.entry(leg.as_str()).or_default();
        if *back {
            e.1.push(d);
        } else {
            e.0.push(d);
        }
    }
    let mut out = Vec::new();
    let mut all = Vec::new();
    let (mut sp, mut bk, mut nb) = (0.0, 0.0, 0usize);
    for leg in &order {
        let (f, b) = &dirs[leg.as_str()];
        if f.is_empty() {
            continue;
        }
        let m = mean_dir(f);
        let rms = (f.iter().map(|d| d.angle(&m).powi(2)).sum::<f64>() / f.len() as f64)
            .sqrt()
            .to_degrees();
        let back_deg = (!b.is_empty()).then(|| m.angle(&(-mean_dir(b))).to_degrees());
        sp += rms * rms;
        all.push(rms);
        if let Some(a) = back_deg {
            bk += a * a;
            nb += 1;
            all.push(a);
        }
        out.push(RawLeg {
            leg: leg.clone(),
            forward: f.len(),
            back: b.len(),
            spread_rms_deg: rms,
            back_deg,
        });
    }
    let n = out.len().max(1) as f64;
    RawCheck {
        spread_rms_deg: (sp / n).sqrt(),
        back_rms_deg: (nb > 0).then(|| (bk / nb as f64).sqrt()),
        score_deg: (all.iter().map(|a| a * a).sum::<f64>() / all.len().max(1) as f64).sqrt(),
        legs: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shot(from: &str, to: &str, az: f64, cl: f64) -> SurveyShot {
        SurveyShot {
            from: from.into(),
            to: to.into(),
            length: 10.0,
            azimuth_deg: az,
            clino_deg: cl,
            roll_deg: None,
        }
    }

    #[test]
    fn forward_and_back_negate_all_three_components() {
        let s = [shot("A", "B", 30.0, 20.0), shot("B", "A", 210.0, -20.0)];
        let r = check(&s, &CheckSettings::default());
        assert_eq!(r.legs.len(), 1);
        assert_eq!((r.legs[0].shots, r.legs[0].back_shots), (1, 1));
        assert!(r.legs[0].back_deg.unwrap() < 1e-9);
        // TopoDroid's bug (only the horizontal part flipped) would see 40 degrees here.
        let s = [shot("A", "B", 30.0, 20.0), shot("B", "A", 211.0, -20.0)];
        let r = check(&s, &CheckSettings::default());
        let a = r.legs[0].back_deg.unwrap();
        assert!((a - 0.9397).abs() < 1e-3, "{a}");
        assert!(!r.legs[0].back_flagged);
    }

    #[test]
    fn triangle_closes() {
        let s = [shot("A", "B", 90.0, 0.0), shot("B", "C", 0.0, 0.0)];
        let mut s = s.to_vec();
        // C back to A: 10√2 m at azimuth 225.
        s.push(SurveyShot {
            length: 200f64.sqrt(),
            ..shot("C", "A", 225.0, 0.0)
        });
        let r = check(&s, &CheckSettings::default());
        assert_eq!(r.triangles.len(), 1);
        assert!(r.triangles[0].closure < 1e-9);
    }
}
