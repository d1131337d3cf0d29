//! The fit's searches, on a cost over an encoded parameter vector:
//! Nelder–Mead from a start point, separable CMA-ES, and the small seeded
//! generator the random restarts draw from.

pub fn nelder_mead(
    f: &dyn Fn(&[f64]) -> f64,
    x0: &[f64],
    step: f64,
    iters: usize,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut simplex: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step;
        simplex.push(x);
    }
    let mut values: Vec<f64> = simplex.iter().map(|x| f(x)).collect();
    for _ in 0..iters {
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        values = order.iter().map(|&i| values[i]).collect();
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|x| x[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (simplex[n][j] - centroid[j]))
                .collect()
        };
        let reflected = along(-1.0);
        let fr = f(&reflected);
        if fr < values[0] {
            let expanded = along(-2.0);
            let fe = f(&expanded);
            if fe < fr {
                simplex[n] = expanded;
                values[n] = fe;
            } else {
                simplex[n] = reflected;
                values[n] = fr;
            }
        } else if fr < values[n - 1] {
            simplex[n] = reflected;
            values[n] = fr;
        } else {
            let contracted = along(0.5);
            let fc = f(&contracted);
            if fc < values[n] {
                simplex[n] = contracted;
                values[n] = fc;
            } else {
                for i in 1..=n {
                    simplex[i] = (0..n)
                        .map(|j| simplex[0][j] + 0.5 * (simplex[i][j] - simplex[0][j]))
                        .collect();
                    values[i] = f(&simplex[i]);
                }
            }
        }
    }
    let best = (0..=n)
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    (simplex[best].clone(), values[best])
}

/// Separable CMA-ES (a diagonal covariance, Ros & Hansen 2008): a global
/// search for rugged objectives where Nelder–Mead stalls. Starts at `x0`
/// with step `sigma` in every coordinate, runs `generations`, prints the
/// best every 25, and returns the best point it evaluated.
pub fn separable_cma(
    f: &dyn Fn(&[f64]) -> f64,
    x0: &[f64],
    sigma: f64,
    generations: usize,
    random: &mut Xorshift,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let nf = n as f64;
    let lambda = 4 + (3.0 * nf.ln()).floor() as usize;
    let mu = lambda / 2;
    let raw: Vec<f64> = (0..mu)
        .map(|i| (mu as f64 + 0.5).ln() - ((i + 1) as f64).ln())
        .collect();
    let total: f64 = raw.iter().sum();
    let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
    let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
    let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
    let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
    let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
    let separable = (nf + 2.0) / 3.0;
    let c_1 = (2.0 / ((nf + 1.3).powi(2) + mu_eff) * separable).min(0.5);
    let c_mu = (2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff) * separable)
        .min(1.0 - c_1);
    let expected_norm = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

    let mut mean = x0.to_vec();
    let mut sigma = sigma;
    let mut variance = vec![1.0f64; n];
    let mut path_sigma = vec![0.0f64; n];
    let mut path_c = vec![0.0f64; n];
    let mut best = (x0.to_vec(), f(x0));
    for generation in 0..generations {
        let mut population: Vec<(f64, Vec<f64>, Vec<f64>)> = (0..lambda)
            .map(|_| {
                let y: Vec<f64> = variance
                    .iter()
                    .map(|v| v.sqrt() * random.normal())
                    .collect();
                let x: Vec<f64> = mean.iter().zip(&y).map(|(m, y)| m + sigma * y).collect();
                (f(&x), x, y)
            })
            .collect();
        population.sort_by(|a, b| a.0.total_cmp(&b.0));
        if population[0].0 < best.1 {
            best = (population[0].1.clone(), population[0].0);
        }
        let mut y_w = vec![0.0f64; n];
        for (w, (_, _, y)) in weights.iter().zip(&population) {
            for j in 0..n {
                y_w[j] += w * y[j];
            }
        }
        for j in 0..n {
            mean[j] += sigma * y_w[j];
        }
        let norm_factor = (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt();
        for j in 0..n {
            path_sigma[j] =
                (1.0 - c_sigma) * path_sigma[j] + norm_factor * y_w[j] / variance[j].sqrt();
        }
        let path_norm = path_sigma.iter().map(|p| p * p).sum::<f64>().sqrt();
        let decay = (1.0 - (1.0 - c_sigma).powi(2 * (generation as i32 + 1))).sqrt();
        let h_sigma = path_norm / decay < (1.4 + 2.0 / (nf + 1.0)) * expected_norm;
        let h = if h_sigma { 1.0 } else { 0.0 };
        for j in 0..n {
            path_c[j] = (1.0 - c_c) * path_c[j] + h * (c_c * (2.0 - c_c) * mu_eff).sqrt() * y_w[j];
            let rank_mu: f64 = weights
                .iter()
                .zip(&population)
                .map(|(w, (_, _, y))| w * y[j] * y[j])
                .sum();
            variance[j] = (1.0 - c_1 - c_mu) * variance[j]
                + c_1 * (path_c[j] * path_c[j] + (1.0 - h) * c_c * (2.0 - c_c) * variance[j])
                + c_mu * rank_mu;
        }
        sigma *= ((c_sigma / d_sigma) * (path_norm / expected_norm - 1.0)).exp();
        if generation % 25 == 24 {
            println!(
                "  generation {}: best {:.4}, sigma {sigma:.4}",
                generation + 1,
                best.1
            );
        }
    }
    best
}

/// A small seeded generator for the hops' perturbations.
pub struct Xorshift(pub u64);

impl Xorshift {
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-12);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}
