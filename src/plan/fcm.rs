//! Fuzzy c-means clustering (Bezdek; paper section 3.3.2, eq. 28) with fuzzifier `m`.

use rand::Rng;
use rand_pcg::Pcg64;

/// Cluster `data` into `nc` fuzzy clusters minimising `J = sum_i sum_j mu_ij^m |x_i - c_j|^2`
/// (eq. 28). Starts, like MATLAB's `fcm`, from a random membership matrix whose rows sum to 1,
/// then alternates the centre and membership updates until the memberships change by less than
/// `1e-6` or `max_iter` iterations have run. Returns the centres (fewer when `data` has fewer
/// than `nc` points; none for no data).
pub fn fcm(
    data: &[[f64; 2]],
    nc: usize,
    m: f64,
    max_iter: usize,
    rng: &mut Pcg64,
) -> Vec<[f64; 2]> {
    let d = data.len();
    let nc = nc.min(d);
    if nc == 0 {
        return Vec::new();
    }
    if nc == 1 {
        // One cluster: every membership is 1, the centre is the mean.
        return vec![mean(data)];
    }
    let mut u = vec![0.0; d * nc];
    for row in u.chunks_exact_mut(nc) {
        let mut s = 0.0;
        for v in row.iter_mut() {
            *v = rng.random::<f64>() + 1e-9;
            s += *v;
        }
        row.iter_mut().for_each(|v| *v /= s);
    }
    let mut c = vec![[0.0; 2]; nc];
    // mu_ij = 1 / sum_k (d_ij / d_ik)^(2/(m-1)) = w_ij / sum_k w_ik with w = (d^2)^(-1/(m-1)),
    // O(nc) per point; for the paper's m = 2, w = 1 / d^2 and mu^m = mu * mu, without powers.
    #[allow(clippy::float_cmp)] // exactly the paper's m = 2, where no powers are needed
    let two = m == 2.0;
    let ex = -1.0 / (m - 1.0);
    let pow_m = |v: f64| if two { v * v } else { v.powf(m) };
    let mut w = vec![0.0; nc];
    for _ in 0..max_iter {
        // Centres: c_j = sum mu_ij^m x_i / sum mu_ij^m.
        for (j, cj) in c.iter_mut().enumerate() {
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            for (i, x) in data.iter().enumerate() {
                let w = pow_m(u[i * nc + j]);
                sx += w * x[0];
                sy += w * x[1];
                sw += w;
            }
            if sw > 0.0 {
                *cj = [sx / sw, sy / sw];
            }
        }
        // Memberships.
        let mut change: f64 = 0.0;
        for (i, x) in data.iter().enumerate() {
            let row = &mut u[i * nc..(i + 1) * nc];
            let mut on_centre = None;
            for (j, (wj, cj)) in w.iter_mut().zip(&c).enumerate() {
                let d2 = (x[0] - cj[0]).powi(2) + (x[1] - cj[1]).powi(2);
                if d2 <= 1e-300 {
                    on_centre.get_or_insert(j);
                }
                *wj = if two { 1.0 / d2 } else { d2.powf(ex) };
            }
            if let Some(z) = on_centre {
                for (j, v) in row.iter_mut().enumerate() {
                    let new = if j == z { 1.0 } else { 0.0 };
                    change = change.max((new - *v).abs());
                    *v = new;
                }
                continue;
            }
            let sum: f64 = w.iter().sum();
            for (v, wj) in row.iter_mut().zip(&w) {
                let new = wj / sum;
                change = change.max((new - *v).abs());
                *v = new;
            }
        }
        if change < 1e-6 {
            break;
        }
    }
    c
}

/// The mean of a non-empty point set (the FCM centre of a single cluster).
pub fn mean(data: &[[f64; 2]]) -> [f64; 2] {
    let n = data.len().max(1) as f64;
    let (sx, sy) = data
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    [sx / n, sy / n]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn separated_blobs() {
        let mut rng = Pcg64::seed_from_u64(3);
        let truth = [[0.0, 0.0], [100.0, 0.0], [50.0, 80.0]];
        let mut data = Vec::new();
        for t in truth {
            for _ in 0..200 {
                data.push([
                    t[0] + (rng.random::<f64>() - 0.5) * 10.0,
                    t[1] + (rng.random::<f64>() - 0.5) * 10.0,
                ]);
            }
        }
        let c = fcm(&data, 3, 2.0, 200, &mut rng);
        assert_eq!(c.len(), 3);
        for t in truth {
            let best = c
                .iter()
                .map(|p| ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1.5, "centre near {t:?} missing: {c:?}");
        }
    }

    #[test]
    fn one_cluster_is_mean() {
        let mut rng = Pcg64::seed_from_u64(1);
        let c = fcm(&[[0.0, 0.0], [2.0, 4.0]], 1, 2.0, 10, &mut rng);
        assert!((c[0][0] - 1.0).abs() < 1e-12 && (c[0][1] - 2.0).abs() < 1e-12);
    }
}
