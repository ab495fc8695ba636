//! Global adaptive Gauss–Kronrod (7/15) quadrature of vector-valued
//! integrands, as the union's outer integrals use it.

/// Kronrod 15-point abscissae on `[−1, 1]` (non-negative half, descending;
/// odd indices are the Gauss 7-point nodes), from QUADPACK `qk15`.
pub(super) const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod 15-point weights matching [`XGK`].
pub(super) const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_18,
    0.140_653_259_715_525_92,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_83,
];
/// Gauss 7-point weights for `XGK[1], XGK[3], XGK[5]` and the centre.
pub(super) const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// Most bisections one adaptive integral may perform.
pub(super) const MAX_SPLITS: usize = 4000;

/// One subinterval of the adaptive quadrature.
#[derive(Debug, Clone, Copy)]
pub(super) struct QuadratureInterval<const N: usize> {
    a: f64,
    b: f64,
    value: [f64; N],
    error: [f64; N],
}

/// Kronrod 15-point estimate on `[a, b]` with error `|K15 − G7|`.
pub(super) fn gk15<const N: usize>(
    f: &impl Fn(f64) -> [f64; N],
    a: f64,
    b: f64,
) -> QuadratureInterval<N> {
    let (centre, half) = (0.5 * (a + b), 0.5 * (b - a));
    let fc = f(centre);
    let mut k = fc.map(|v| v * WGK[7]);
    let mut g = fc.map(|v| v * WG[3]);
    for j in 0..7 {
        let (f1, f2) = (f(centre - half * XGK[j]), f(centre + half * XGK[j]));
        for i in 0..N {
            let sum = f1[i] + f2[i];
            k[i] += WGK[j] * sum;
            if j % 2 == 1 {
                g[i] += WG[j / 2] * sum;
            }
        }
    }
    QuadratureInterval {
        a,
        b,
        value: k.map(|v| v * half),
        error: std::array::from_fn(|i| ((k[i] - g[i]) * half).abs()),
    }
}

/// Global adaptive integral of a vector-valued `f` over `[breaks[0],
/// breaks[last]]` (sorted breakpoints; the integrand may have kinks or jumps
/// there). Bisects the interval with the largest relative error until every
/// component's error estimate is below `rel_tol × |integral|`.
pub(super) fn integrate<const N: usize>(
    f: impl Fn(f64) -> [f64; N],
    breaks: &[f64],
    rel_tol: f64,
) -> [f64; N] {
    let mut segs: Vec<QuadratureInterval<N>> = breaks
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| gk15(&f, w[0], w[1]))
        .collect();
    for _ in 0..MAX_SPLITS {
        let (total, error) = totals(&segs);
        let scale = total.map(|v| v.abs().max(1e-300));
        if (0..N).all(|i| error[i] <= rel_tol * scale[i]) {
            break;
        }
        let weight = |s: &QuadratureInterval<N>| (0..N).map(|i| s.error[i] / scale[i]).sum::<f64>();
        let Some(worst) =
            (0..segs.len()).max_by(|&i, &j| weight(&segs[i]).total_cmp(&weight(&segs[j])))
        else {
            break;
        };
        let QuadratureInterval { a, b, .. } = segs[worst];
        let mid = 0.5 * (a + b);
        if !(mid > a && mid < b) {
            break; // interval at floating-point resolution
        }
        segs[worst] = gk15(&f, a, mid);
        segs.push(gk15(&f, mid, b));
    }
    totals(&segs).0
}

/// Sums of values and error estimates over all segments.
pub(super) fn totals<const N: usize>(segs: &[QuadratureInterval<N>]) -> ([f64; N], [f64; N]) {
    let mut total = [0.0; N];
    let mut error = [0.0; N];
    for s in segs {
        for i in 0..N {
            total[i] += s.value[i];
            error[i] += s.error[i];
        }
    }
    (total, error)
}
