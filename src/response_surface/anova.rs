//! Analysis of variance of a least-squares [`Fit`]: model F test, each term's partial test,
//! lack of fit against pure error, R², adjusted and predicted R², CV %; and backward
//! elimination of insignificant terms that keeps the model hierarchical.

use crate::error::{Error, Result};
use crate::response_surface::regression::{Fit, Term, fit};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

const SOURCE: &str = "ANOVA";

/// One line of an ANOVA table (the same row as the two-way ANOVA's; here the sources are
/// `Model`, a term name, `Residual`, `Lack of fit`, `Pure error`, `Corrected total`).
pub use crate::stats::AnovaRow;

/// The partial (type III) test of one coefficient: the term added last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TermTest {
    /// Term name (`x1`, `x1*x2`, `x1^2` or with factor names).
    pub name: String,
    /// The term.
    pub term: Term,
    /// Coefficient.
    pub coefficient: f64,
    /// Standard error of the coefficient.
    pub std_error: f64,
    /// t = coefficient / standard error.
    pub t: Option<f64>,
    /// Partial F = t² (one degree of freedom).
    pub f: Option<f64>,
    /// Two-sided p-value of t (equal to that of F).
    pub p: Option<f64>,
}

/// Fit statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// Number of runs.
    pub n_runs: usize,
    /// Residual standard deviation √MS_residual.
    pub std_dev: f64,
    /// Mean response.
    pub mean: f64,
    /// Coefficient of variation 100·std_dev/|mean|, % (none for a zero mean).
    pub cv_percent: Option<f64>,
    /// R² = 1 − SS_residual/SS_total.
    pub r_squared: f64,
    /// R² adjusted for the model's degrees of freedom.
    pub adj_r_squared: Option<f64>,
    /// Predicted R² = 1 − PRESS/SS_total (none when a run has leverage 1).
    pub pred_r_squared: Option<f64>,
    /// Prediction error sum of squares Σ(e_i/(1 − h_ii))².
    pub press: Option<f64>,
}

/// ANOVA of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Anova {
    /// The model as a whole against the mean.
    pub model: AnovaRow,
    /// Each term's partial test, in the fit's term order (intercept excluded).
    pub terms: Vec<TermTest>,
    /// Residual.
    pub residual: AnovaRow,
    /// Lack of fit, where replicated runs give pure error and distinct runs outnumber terms.
    pub lack_of_fit: Option<AnovaRow>,
    /// Pure error from replicated runs (e.g. centre points).
    pub pure_error: Option<AnovaRow>,
    /// Corrected total.
    pub total: AnovaRow,
    /// R², CV % and the rest.
    pub summary: FitSummary,
}

fn f_row(source: &str, ss: f64, df: usize, error_ms: Option<f64>, error_df: usize) -> AnovaRow {
    let ms = (df > 0).then(|| ss / df as f64);
    let f = match (ms, error_ms) {
        (Some(m), Some(e)) if e > 0.0 => Some(m / e),
        _ => None,
    };
    let p = f.and_then(|f| {
        FisherSnedecor::new(df as f64, error_df as f64)
            .ok()
            .map(|dist| dist.sf(f))
    });
    AnovaRow {
        source: source.into(),
        ss,
        df,
        ms,
        f,
        p,
    }
}

/// Groups of runs at identical settings (exact equality: designs generate identical rows).
fn replicate_groups(x: &[Vec<f64>]) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (i, row) in x.iter().enumerate() {
        match groups.iter_mut().find(|g| x[g[0]] == *row) {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    groups
}

/// ANOVA of `fit`. The model must have an intercept (sums of squares are about the mean).
pub fn anova(fit: &Fit) -> Result<Anova> {
    if !fit.terms.contains(&Term::Intercept) {
        return Err(Error::Input {
            file: SOURCE.into(),
            message:
                "the model has no intercept; the ANOVA here tests against the mean and needs one"
                    .into(),
        });
    }
    let n = fit.y.len();
    let p = fit.terms.len();
    let mean = fit.y.iter().sum::<f64>() / n as f64;
    let ss_total: f64 = fit.y.iter().map(|v| (v - mean).powi(2)).sum();
    let ss_res: f64 = fit.residuals.iter().map(|e| e * e).sum();
    let ss_model: f64 = fit.fitted.iter().map(|v| (v - mean).powi(2)).sum();
    let df_res = n - p;
    let df_model = p - 1;
    let ms_res = (df_res > 0).then(|| ss_res / df_res as f64);

    let model = f_row("Model", ss_model, df_model, ms_res, df_res);
    let residual = f_row("Residual", ss_res, df_res, None, 0);
    let total = f_row("Corrected total", ss_total, n - 1, None, 0);

    let student = (df_res > 0)
        .then(|| StudentsT::new(0.0, 1.0, df_res as f64).ok())
        .flatten();
    let names = fit.term_names();
    let terms = fit
        .terms
        .iter()
        .enumerate()
        .filter(|(_, t)| **t != Term::Intercept)
        .map(|(i, t)| {
            let coefficient = fit.coefficients[i];
            let std_error = ms_res.map_or(f64::NAN, |m| (m * fit.unscaled_covariance[i][i]).sqrt());
            let t_value = (std_error > 0.0).then(|| coefficient / std_error);
            let p_value = t_value.and_then(|t| student.as_ref().map(|d| 2.0 * d.sf(t.abs())));
            TermTest {
                name: names[i].clone(),
                term: *t,
                coefficient,
                std_error,
                t: t_value,
                f: t_value.map(|t| t * t),
                p: p_value,
            }
        })
        .collect();

    let groups = replicate_groups(&fit.x);
    let ss_pe: f64 = groups
        .iter()
        .map(|g| {
            let m = g.iter().map(|&i| fit.y[i]).sum::<f64>() / g.len() as f64;
            g.iter().map(|&i| (fit.y[i] - m).powi(2)).sum::<f64>()
        })
        .sum();
    let df_pe = n - groups.len();
    let df_lof = groups.len().saturating_sub(p);
    let (lack_of_fit, pure_error) = if df_pe > 0 && df_lof > 0 {
        let pe = f_row("Pure error", ss_pe, df_pe, None, 0);
        // SS_res − SS_pe can go a hair below zero by rounding when the model fits the means exactly.
        let lof = f_row(
            "Lack of fit",
            (ss_res - ss_pe).max(0.0),
            df_lof,
            pe.ms,
            df_pe,
        );
        (Some(lof), Some(pe))
    } else {
        (None, None)
    };

    let press = fit
        .residuals
        .iter()
        .zip(&fit.leverage)
        .try_fold(0.0, |acc, (e, h)| {
            (1.0 - h > 1e-10).then(|| acc + (e / (1.0 - h)).powi(2))
        });
    let std_dev = ms_res.map_or(f64::NAN, f64::sqrt);
    let summary = FitSummary {
        n_runs: n,
        std_dev,
        mean,
        cv_percent: (mean != 0.0 && std_dev.is_finite()).then(|| 100.0 * std_dev / mean.abs()),
        r_squared: 1.0 - ss_res / ss_total,
        adj_r_squared: ms_res.map(|m| 1.0 - m / (ss_total / (n - 1) as f64)),
        pred_r_squared: press.map(|pr| 1.0 - pr / ss_total),
        press,
    };
    Ok(Anova {
        model,
        terms,
        residual,
        lack_of_fit,
        pure_error,
        total,
        summary,
    })
}

impl Anova {
    /// The table in reading order: model, terms, residual, lack of fit, pure error, total
    /// (one row per line, e.g. for a CSV file).
    pub fn table(&self) -> Vec<AnovaRow> {
        let ms_res = self.residual.ms;
        let mut rows = vec![self.model.clone()];
        rows.extend(self.terms.iter().map(|t| {
            let ss = t.f.zip(ms_res).map_or(f64::NAN, |(f, m)| f * m);
            AnovaRow {
                source: t.name.clone(),
                ss,
                df: 1,
                ms: Some(ss),
                f: t.f,
                p: t.p,
            }
        }));
        rows.push(self.residual.clone());
        rows.extend(self.lack_of_fit.iter().cloned());
        rows.extend(self.pure_error.iter().cloned());
        rows.push(self.total.clone());
        rows
    }

    /// The table and the fit statistics as Markdown.
    pub fn to_markdown(&self) -> String {
        let opt =
            |v: Option<f64>, digits: usize| v.map_or("".to_string(), |v| format!("{v:.digits$e}"));
        let mut s = String::from("| Source | SS | df | MS | F | p |\n|---|---|---|---|---|---|\n");
        for r in self.table() {
            s += &format!(
                "| {} | {:.4e} | {} | {} | {} | {} |\n",
                r.source,
                r.ss,
                r.df,
                opt(r.ms, 4),
                opt(r.f, 3),
                opt(r.p, 3)
            );
        }
        let m = &self.summary;
        s += &format!(
            "\nStd. dev. {:.4e}, mean {:.4e}, CV {} %, R² {:.4}, adjusted R² {}, predicted R² {}, PRESS {}\n",
            m.std_dev,
            m.mean,
            opt(m.cv_percent, 3),
            m.r_squared,
            opt(m.adj_r_squared, 4),
            opt(m.pred_r_squared, 4),
            opt(m.press, 4)
        );
        s
    }
}

/// A term removed by backward elimination.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DroppedTerm {
    /// Term name.
    pub name: String,
    /// Its p-value when it was removed.
    pub p: f64,
}

/// The reduced model and what was removed, in removal order.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Reduction {
    /// Refitted reduced model.
    pub fit: Fit,
    /// Its ANOVA.
    pub anova: Anova,
    /// Removed terms.
    pub dropped: Vec<DroppedTerm>,
}

/// Backward elimination: repeatedly remove the term with the largest p-value above `alpha` and
/// refit, never removing the intercept or a main effect that a remaining interaction or square
/// contains (hierarchy).
pub fn drop_insignificant(start: &Fit, alpha: f64) -> Result<Reduction> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(Error::field(
            SOURCE,
            "alpha",
            format!("is {alpha}; it must lie in (0, 1)"),
        ));
    }
    if start.y.len() <= start.terms.len() {
        return Err(Error::Input {
            file: SOURCE.into(),
            message: "the model leaves no residual degrees of freedom, so no term can be tested; \
                      add runs (e.g. centre points) or start from fewer terms"
                .into(),
        });
    }
    let mut current = start.clone();
    let mut dropped = Vec::new();
    loop {
        let table = anova(&current)?;
        let protected = |t: &Term| match *t {
            Term::Intercept => true,
            Term::Linear(i) => current.terms.iter().any(|o| {
                matches!(o, Term::Interaction(..) | Term::Square(_)) && o.factors().contains(&i)
            }),
            _ => false,
        };
        let worst = table
            .terms
            .iter()
            .filter(|t| !protected(&t.term))
            .filter_map(|t| t.p.map(|p| (t, p)))
            .filter(|(_, p)| *p > alpha)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((test, p)) = worst else {
            return Ok(Reduction {
                fit: current,
                anova: table,
                dropped,
            });
        };
        dropped.push(DroppedTerm {
            name: test.name.clone(),
            p,
        });
        let terms: Vec<Term> = current
            .terms
            .iter()
            .copied()
            .filter(|t| *t != test.term)
            .collect();
        let names = current.factor_names.clone();
        current = fit(&terms, &current.x, &current.y)?.with_factor_names(names)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::response_surface::doe::box_behnken;
    use crate::response_surface::regression::{linear_terms, quadratic_terms};

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    /// NIST StRD linear least squares, dataset "Pontius" (Pontius, P., NIST, load cell
    /// calibration; average difficulty; 40 observations, two replicates at each of 20 loads),
    /// https://www.itl.nist.gov/div898/strd/lls/data/Pontius.shtml. Model y = B0 + B1 x + B2 x².
    /// Certified values copied from the dataset file (matched in several independent test
    /// suites): B, SD(B), residual SD, R², and the ANOVA table.
    const PONTIUS_Y: [f64; 40] = [
        0.11019, 0.21956, 0.32949, 0.43899, 0.54803, 0.65694, 0.76562, 0.87487, 0.98292, 1.09146,
        1.20001, 1.30822, 1.41599, 1.52399, 1.63194, 1.73947, 1.84646, 1.95392, 2.06128, 2.16844,
        0.11052, 0.22018, 0.32939, 0.43886, 0.54798, 0.65739, 0.76596, 0.87474, 0.98300, 1.09150,
        1.20004, 1.30818, 1.41613, 1.52408, 1.63159, 1.73965, 1.84696, 1.95445, 2.06177, 2.16829,
    ];

    fn pontius_x() -> Vec<Vec<f64>> {
        (0..40)
            .map(|i| vec![150_000.0 * ((i % 20) + 1) as f64])
            .collect()
    }

    #[test]
    fn anova_matches_nist_pontius_certified_values() {
        let f = fit(
            &[Term::Intercept, Term::Linear(0), Term::Square(0)],
            &pontius_x(),
            &PONTIUS_Y,
        )
        .unwrap();
        let certified_b = [
            0.673565789473684E-03,
            0.732059160401003E-06,
            -0.316081871345029E-14,
        ];
        let certified_sd = [
            0.107938612033077E-03,
            0.157817399981659E-09,
            0.486652849992036E-16,
        ];
        for (i, (b, c)) in f.coefficients.iter().zip(certified_b).enumerate() {
            assert!(rel(*b, c) < 1e-6, "B{i} = {b}");
        }
        let a = anova(&f).unwrap();
        // The intercept is not a tested term; its SD comes from the unscaled covariance.
        let b0_sd = a.summary.std_dev * f.unscaled_covariance[0][0].sqrt();
        let sds = [b0_sd, a.terms[0].std_error, a.terms[1].std_error];
        for (i, (sd, c)) in sds.iter().zip(certified_sd).enumerate() {
            assert!(rel(*sd, c) < 1e-6, "SD(B{i}) = {sd}");
        }
        assert!(rel(a.summary.std_dev, 0.205177424076185E-03) < 1e-6);
        assert!(rel(a.summary.r_squared, 0.999999900178537) < 1e-12);
        assert_eq!((a.model.df, a.residual.df), (2, 37));
        assert!(rel(a.model.ss, 15.6040343244198) < 1e-6);
        assert!(rel(a.model.ms.unwrap(), 7.80201716220991) < 1e-6);
        assert!(rel(a.residual.ss, 0.155761768796992E-05) < 1e-5);
        assert!(rel(a.residual.ms.unwrap(), 0.420977753505385E-07) < 1e-5);
        assert!(rel(a.model.f.unwrap(), 185330865.995752) < 1e-5);
        // The 20 duplicated loads give pure error with 20 df and lack of fit with 17 df; NIST does
        // not certify these, so check them against the definition computed directly here.
        let pe = a.pure_error.as_ref().unwrap();
        let lof = a.lack_of_fit.as_ref().unwrap();
        assert_eq!((pe.df, lof.df), (20, 17));
        let direct_pe: f64 = (0..20)
            .map(|i| (PONTIUS_Y[i] - PONTIUS_Y[i + 20]).powi(2) / 2.0)
            .sum();
        assert!(rel(pe.ss, direct_pe) < 1e-9);
        assert!(rel(lof.ss + pe.ss, a.residual.ss) < 1e-9);
    }

    /// NIST StRD "Norris" (Norris, J., NIST, calibration of ozone monitors; lower difficulty;
    /// 36 observations), https://www.itl.nist.gov/div898/strd/lls/data/Norris.shtml.
    const NORRIS: [(f64, f64); 36] = [
        (0.1, 0.2),
        (338.8, 337.4),
        (118.1, 118.2),
        (888.0, 884.6),
        (9.2, 10.1),
        (228.1, 226.5),
        (668.5, 666.3),
        (998.5, 996.3),
        (449.1, 448.6),
        (778.9, 777.0),
        (559.2, 558.2),
        (0.3, 0.4),
        (0.1, 0.6),
        (778.1, 775.5),
        (668.8, 666.9),
        (339.3, 338.0),
        (448.9, 447.5),
        (10.8, 11.6),
        (557.7, 556.0),
        (228.3, 228.1),
        (998.0, 995.8),
        (888.8, 887.6),
        (119.6, 120.2),
        (0.3, 0.3),
        (0.6, 0.3),
        (557.6, 556.8),
        (339.3, 339.1),
        (888.0, 887.2),
        (998.5, 999.0),
        (778.9, 779.0),
        (10.2, 11.1),
        (117.6, 118.3),
        (228.9, 229.2),
        (668.4, 669.1),
        (449.2, 448.9),
        (0.2, 0.5),
    ]; // (y, x)

    #[test]
    fn anova_matches_nist_norris_certified_values() {
        let x: Vec<Vec<f64>> = NORRIS.iter().map(|(_, x)| vec![*x]).collect();
        let y: Vec<f64> = NORRIS.iter().map(|(y, _)| *y).collect();
        let f = fit(&linear_terms(1), &x, &y).unwrap();
        assert!(rel(f.coefficients[0], -0.262323073774029) < 1e-9);
        assert!(rel(f.coefficients[1], 1.00211681802045) < 1e-12);
        let a = anova(&f).unwrap();
        assert!(rel(a.terms[0].std_error, 0.429796848199937E-03) < 1e-9);
        assert!(rel(a.terms[0].t.unwrap(), 2331.60578589043) < 1e-9);
        assert!(rel(a.summary.std_dev, 0.884796396144373) < 1e-9);
        assert!(rel(a.summary.r_squared, 0.999993745883712) < 1e-12);
        assert!(rel(a.model.ss, 4255954.13232369) < 1e-9);
        assert!(rel(a.residual.ss, 26.6173985294224) < 1e-9);
        assert!(rel(a.model.f.unwrap(), 5436385.54079785) < 1e-9);
        assert!(a.model.p.unwrap() < 1e-12);
        // The intercept is not among the tested terms; its certified SD is 0.232818234301152.
        let b0_sd = a.summary.std_dev * f.unscaled_covariance[0][0].sqrt();
        assert!(rel(b0_sd, 0.232818234301152) < 1e-9);
    }

    fn bbd_with_noise(coefficients: [f64; 10]) -> Fit {
        let d = box_behnken(3, 5).unwrap();
        // Fixed ±0.1 pattern standing in for noise, reproducible and not orthogonal to the model.
        let noise = [
            0.1, -0.1, 0.05, -0.05, 0.1, 0.0, -0.1, 0.05, 0.1, -0.05, 0.0, 0.1, -0.1, 0.05, 0.0,
            -0.05, 0.1,
        ];
        let terms = quadratic_terms(3);
        let y: Vec<f64> = d
            .runs
            .iter()
            .zip(noise)
            .map(|(r, e)| {
                terms
                    .iter()
                    .zip(coefficients)
                    .map(|(t, b)| b * t.value(r))
                    .sum::<f64>()
                    + e
            })
            .collect();
        fit(&terms, &d.runs, &y).unwrap()
    }

    #[test]
    fn anova_statistics_agree_with_their_definitions_on_box_behnken() {
        let f = bbd_with_noise([30.0, 5.0, -3.0, 0.0, 0.0, 1.0, 0.0, -2.0, 0.0, 0.0]);
        let a = anova(&f).unwrap();
        assert_eq!((a.model.df, a.residual.df, a.total.df), (9, 7, 16));
        let lof = a.lack_of_fit.as_ref().unwrap();
        let pe = a.pure_error.as_ref().unwrap();
        assert_eq!((lof.df, pe.df), (3, 4));
        assert!((a.model.ss + a.residual.ss - a.total.ss).abs() < 1e-9 * a.total.ss);
        // PRESS by refitting without each run, against the hat-matrix shortcut.
        let mut press = 0.0;
        for i in 0..f.y.len() {
            let x: Vec<Vec<f64>> =
                f.x.iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, r)| r.clone())
                    .collect();
            let y: Vec<f64> =
                f.y.iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, v)| *v)
                    .collect();
            let loo = fit(&f.terms, &x, &y).unwrap();
            press += (f.y[i] - loo.predict(&f.x[i]).unwrap()).powi(2);
        }
        assert!(rel(a.summary.press.unwrap(), press) < 1e-9);
        let adj = 1.0 - (a.residual.ss / 7.0) / (a.total.ss / 16.0);
        assert!(rel(a.summary.adj_r_squared.unwrap(), adj) < 1e-12);
        assert!(a.terms[0].p.unwrap() < 1e-4, "x1 strongly significant");
        let f_model = (a.model.ss / 9.0) / (a.residual.ss / 7.0);
        assert!(rel(a.model.f.unwrap(), f_model) < 1e-12);
        let cv = 100.0 * a.summary.std_dev / a.summary.mean;
        assert!(rel(a.summary.cv_percent.unwrap(), cv) < 1e-12);
        assert_eq!(a.table().len(), 1 + 9 + 1 + 2 + 1);
        assert!(a.to_markdown().contains("| Lack of fit |"));
        let json = serde_json::to_string(&a).unwrap();
        assert!(json.contains("\"pred_r_squared\""));
    }

    #[test]
    fn backward_elimination_drops_noise_terms_and_keeps_hierarchy() {
        // True model: x1, x2, x1*x3 and x1^2; x3 alone has no effect but must stay for x1*x3.
        let f = bbd_with_noise([30.0, 5.0, -3.0, 0.0, 0.0, 1.0, 0.0, -2.0, 0.0, 0.0]);
        let r = drop_insignificant(&f, 0.05).unwrap();
        let names = r.fit.term_names();
        assert_eq!(names, vec!["intercept", "x1", "x2", "x3", "x1*x3", "x1^2"]);
        assert_eq!(r.dropped.len(), 4);
        assert!(r.dropped.iter().all(|d| d.p > 0.05));
        assert!(
            r.anova
                .terms
                .iter()
                .filter(|t| t.name != "x3")
                .all(|t| t.p.unwrap() < 0.05)
        );
        assert!((r.fit.coefficient(Term::Linear(0)).unwrap() - 5.0).abs() < 0.1);
        assert!(drop_insignificant(&f, 1.5).is_err());
    }
}
