//! The planner's survey (`flexspace_rs::survey`) on closed-form signals: the
//! refined peaks against the known maxima, the rows' values and gradients at
//! the refined times, the local peaks' rules, and bad input refused.

use flexspace_rs::survey::{
    components, grid_peaks, survey, Component, Evaluate, Evaluated, Group, Request, Survey,
};
use flexspace_rs::Result;

/// x_0(t) = 2 - (t - 3.33)^2 / 40 (a parabola: one step finds its vertex),
/// x_1(t) = -1.5 sin(1.3 t + 0.4) (peaks of both signs between samples);
/// two "coefficients" with d x / d c = (x, t).
struct Closed {
    calls: usize,
}

fn value(c: usize, t: f64) -> f64 {
    match c {
        0 => 2.0 - (t - 3.33) * (t - 3.33) / 40.0,
        _ => -1.5 * (1.3 * t + 0.4).sin(),
    }
}

impl Evaluate for Closed {
    fn evaluate(&mut self, t: &[f64], component: &[usize], derivatives: bool) -> Evaluated {
        self.calls += 1;
        let v: Vec<f64> = t
            .iter()
            .zip(component)
            .map(|(&t, &c)| value(c, t))
            .collect();
        let g = if derivatives {
            t.iter().zip(&v).flat_map(|(&t, &x)| [x, t]).collect()
        } else {
            Vec::new()
        };
        Ok((v, g))
    }

    fn n_coeffs(&self) -> usize {
        2
    }
}

fn comps() -> Vec<Component> {
    vec![
        Component {
            group: Group::Q,
            index: 0,
            eps: 0.5,
        },
        Component {
            group: Group::V,
            index: 2,
            eps: 2.0,
        },
    ]
}

fn run(floor: Option<f64>, rounds: usize, derivatives: bool) -> (Survey, Vec<f64>, usize) {
    let grid: Vec<f64> = (0..=100).map(|i| 0.1 * i as f64).collect();
    let values: Vec<f64> = grid
        .iter()
        .flat_map(|&t| [value(0, t), value(1, t)])
        .collect();
    let mut e = Closed { calls: 0 };
    let comps = comps();
    let req = Request {
        floor,
        rounds,
        derivatives,
        ..Request::new(&grid, &values, &comps)
    };
    let s = survey(&req, &mut e).unwrap();
    (s, grid, e.calls)
}

#[test]
fn refined_peaks_are_the_closed_form_maxima() {
    let (s, _, calls) = run(Some(0.1), 3, true);
    // Component 0: its one vertex at 3.33, value 2 / 0.5 = 4.
    assert!((s.times[0] - 3.33).abs() < 1e-10, "{}", s.times[0]);
    assert!((s.ratios[0] - 4.0).abs() < 1e-14);
    // Component 1: |1.5 sin(1.3 t + 0.4)| / 2 peaks at 0.75 where 1.3 t + 0.4 = pi / 2 + k pi.
    let want: Vec<f64> = (0..4)
        .map(|k| (std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI - 0.4) / 1.3)
        .collect();
    let pk: Vec<(f64, f64)> = (0..s.peak_t.len())
        .filter(|&w| s.peak_component[w] == 1)
        .map(|w| (s.peak_t[w], s.peak_ratio[w]))
        .collect();
    // The interior maxima, plus the endpoint t = 10 (a grid end, not refined).
    assert_eq!(pk.len(), want.len() + 1, "{pk:?}");
    for ((t, r), w) in pk.iter().zip(&want) {
        assert!((t - w).abs() < 1e-6, "peak at {t}, want {w}");
        assert!((r - 0.75).abs() < 1e-12, "ratio {r}");
    }
    assert!((pk[4].0 - 10.0).abs() < 1e-15);
    assert!((s.ratios[1] - 0.75).abs() < 1e-12);
    // Three rounds at most, plus one call for the rows of the unrefined end peak.
    assert!(calls <= 4, "{calls} calls");
    // The rows: signed x / eps and (x, t) / eps at each refined time.
    let (h, g) = (s.peak_h.unwrap(), s.peak_g.unwrap());
    for w in 0..s.peak_t.len() {
        let c = s.peak_component[w];
        let (t, eps) = (s.peak_t[w], comps()[c].eps);
        let x = value(c, t);
        assert!((h[w] - x / eps).abs() < 1e-14);
        assert!((g[2 * w] - x / eps).abs() < 1e-14 && (g[2 * w + 1] - t / eps).abs() < 1e-14);
        assert!((s.peak_ratio[w] - h[w].abs()).abs() < 1e-15);
    }
}

#[test]
fn no_rounds_keeps_the_grid_peaks_and_the_default_floor_is_five_percent() {
    let (s, grid, calls) = run(Some(0.1), 0, false);
    assert_eq!(calls, 0);
    for w in 0..s.peak_t.len() {
        assert!(grid.contains(&s.peak_t[w]));
    }
    assert!(s.peak_h.is_none() && s.peak_g.is_none());
    // floor None: only peaks within 5% of each component's own grid maximum.
    let (d, _, _) = run(None, 3, false);
    for w in 0..d.peak_t.len() {
        let c = d.peak_component[w];
        assert!(d.peak_ratio[w] >= 0.95 * s.ratios[c] - 1e-12);
    }
    assert!(d.peak_t.len() < s.peak_t.len());
}

#[test]
fn grid_peaks_follow_the_local_maximum_rule() {
    // |x|: 1 3 3 2 0 0 5, one column; every sample of a nonzero plateau counts, zeros never.
    let r = [1.0, -3.0, 3.0, 2.0, 0.0, 0.0, -5.0];
    let (idx, comp) = grid_peaks(&r, 7, &[0.0]).unwrap();
    assert_eq!(idx, vec![1, 2, 6]);
    assert_eq!(comp, vec![0, 0, 0]);
    let (idx, _) = grid_peaks(&r, 7, &[4.0]).unwrap();
    assert_eq!(idx, vec![6]);
    assert!(grid_peaks(&r, 7, &[0.0, 1.0]).is_err());
    assert!(grid_peaks(&[1.0, f64::NAN], 2, &[0.0]).is_err());
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let grid = [0.0, 1.0, 2.0];
    let values = [0.0, 1.0, 0.0];
    let one = |eps: f64| {
        vec![Component {
            group: Group::U,
            index: 0,
            eps,
        }]
    };
    let mut e = Closed { calls: 0 };
    let msg = |r: Result<Survey>| r.unwrap_err().to_string();
    let (c1, c0) = (one(1.0), one(0.0));
    let ok = Request::new(&grid, &values, &c1);
    assert!(msg(survey(&Request { comps: &c0, ..ok }, &mut e)).contains("eps"));
    assert!(msg(survey(
        &Request {
            grid: &[0.0, 0.0, 1.0],
            ..ok
        },
        &mut e
    ))
    .contains("grid"));
    assert!(msg(survey(
        &Request {
            values: &values[..2],
            ..ok
        },
        &mut e
    ))
    .contains("values"));
    assert!(msg(survey(
        &Request {
            floor: Some(f64::INFINITY),
            ..ok
        },
        &mut e
    ))
    .contains("floor"));
    assert!(msg(survey(&Request { rounds: 1000, ..ok }, &mut e)).contains("rounds"));
    let g = vec!["q".to_string(), "w".to_string()];
    assert!(components(&g, &[0, 0], &[1.0, 1.0])
        .unwrap_err()
        .to_string()
        .contains("groups"));
    assert!(components(&g[..1], &[-1], &[1.0])
        .unwrap_err()
        .to_string()
        .contains("index"));
    assert!(components(&g[..1], &[0, 1], &[1.0])
        .unwrap_err()
        .to_string()
        .contains("components"));
    assert_eq!(e.calls, 0);
}

/// The affine groups' dense values x_ref + J dc against the sum written out,
/// and a Jacobian of the wrong size refused.
#[test]
fn affine_values_are_the_map_at_the_step() {
    use flexspace_rs::survey::affine_values;
    let (n, p) = (7, 3);
    let x: Vec<f64> = (0..n).map(|i| 0.5 * i as f64 - 1.0).collect();
    let jac: Vec<f64> = (0..n * p)
        .map(|i| ((i * 37) % 11) as f64 / 7.0 - 0.6)
        .collect();
    let dc = [0.3, -1.2, 2.5];
    let got = affine_values(&x, &jac, &dc).unwrap();
    for i in 0..n {
        let want = x[i] + jac[i * p] * dc[0] + jac[i * p + 1] * dc[1] + jac[i * p + 2] * dc[2];
        assert!(
            (got[i] - want).abs() <= 1e-15 * want.abs().max(1.0),
            "{i}: {} vs {want}",
            got[i]
        );
    }
    assert_eq!(affine_values(&x, &[], &[]).unwrap(), x);
    assert!(affine_values(&x, &jac[1..], &dc).is_err());
    assert!(affine_values(&x, &jac, &[f64::NAN, 0.0, 0.0]).is_err());
}

/// Hermite samples between nodes: on a cubic, with the slopes of its
/// derivative, exact at any time (the Hermite interpolant reproduces cubics);
/// each row by the four weighted terms in order; bad shapes and steps refused.
#[test]
fn hermite_samples_reproduce_a_cubic_and_refuse_bad_input() {
    use flexspace_rs::survey::hermite_samples;
    let nodes = [0.0, 0.4, 1.1, 1.5, 2.3];
    let cubic = |t: f64| 0.7 * t * t * t - 1.3 * t * t + 0.2 * t - 0.9;
    let slope = |t: f64| 2.1 * t * t - 2.6 * t + 0.2;
    // Two values per row: the cubic and twice it.
    let f: Vec<f64> = nodes
        .iter()
        .flat_map(|&x| [cubic(x), 2.0 * cubic(x)])
        .collect();
    let h: Vec<f64> = nodes.windows(2).map(|s| s[1] - s[0]).collect();
    let left: Vec<f64> = (0..4)
        .flat_map(|i| [slope(nodes[i]) * h[i], 2.0 * slope(nodes[i]) * h[i]])
        .collect();
    let right: Vec<f64> = (0..4)
        .flat_map(|i| [slope(nodes[i + 1]) * h[i], 2.0 * slope(nodes[i + 1]) * h[i]])
        .collect();
    let times = [0.0, 0.13, 0.4, 0.9, 1.49, 2.0, 2.3];
    let idx: Vec<i64> = times
        .iter()
        .map(|&t| (nodes.iter().rposition(|&x| x <= t).unwrap()).min(3) as i64)
        .collect();
    let m = times.len();
    let mut w = vec![0.0; 4 * m];
    for (j, &t) in times.iter().enumerate() {
        let i = idx[j] as usize;
        let s = (t - nodes[i]) / h[i];
        let (s2, s3) = (s * s, s * s * s);
        w[j] = 2.0 * s3 - 3.0 * s2 + 1.0;
        w[m + j] = s3 - 2.0 * s2 + s;
        w[2 * m + j] = 3.0 * s2 - 2.0 * s3;
        w[3 * m + j] = s3 - s2;
    }
    let got = hermite_samples(&f, &left, &right, 2, &idx, &w).unwrap();
    for (j, &t) in times.iter().enumerate() {
        let i = idx[j] as usize;
        for k in 0..2 {
            let want = cubic(t) * (k + 1) as f64;
            assert!(
                (got[2 * j + k] - want).abs() < 1e-14,
                "t = {t}: {} vs {want}",
                got[2 * j + k]
            );
            let terms = f[2 * i + k] * w[j]
                + left[2 * i + k] * w[m + j]
                + f[2 * (i + 1) + k] * w[2 * m + j]
                + right[2 * i + k] * w[3 * m + j];
            assert_eq!(
                got[2 * j + k].to_bits(),
                terms.to_bits(),
                "the terms in order"
            );
        }
    }
    assert!(hermite_samples(&f, &left, &right, 2, &[4], &w[..4]).is_err()); // step 4 of 4 steps
    assert!(hermite_samples(&f, &left, &right, 2, &[-1], &w[..4]).is_err());
    assert!(hermite_samples(&f, &left[2..], &right, 2, &idx, &w).is_err());
    assert!(hermite_samples(&f, &left, &right, 2, &idx, &w[1..]).is_err());
    assert!(hermite_samples(&f[..2], &[], &[], 2, &[], &[]).is_err()); // one node
    assert!(hermite_samples(&f, &left, &right, 0, &idx, &w).is_err());
    assert_eq!(
        hermite_samples(&f, &left, &right, 2, &[], &[]).unwrap(),
        Vec::<f64>::new()
    );
}
