//! The comparison's Markdown sections (ANOVA, steadiness, trend, paired and pooled differences,
//! force split, replication) and the paired differences' CSV files.

use super::*;

/// The draft's two-way ANOVA (design × speed) as a Markdown section.
/// The scatter of one pass's draft at a speed, and where it comes from: the pooled sd between
/// the passes of a cell where some cell has replicates, else the root mean square of the
/// passes' batch-means SEs (the noise within a pass: a lower bound of the scatter between beds).
pub(super) fn pass_scatter(row: &[Option<Cell>]) -> Option<(f64, &'static str)> {
    let cells: Vec<&Cell> = row.iter().flatten().collect();
    let df: usize = cells.iter().map(|c| c.r().saturating_sub(1)).sum();
    if df > 0 {
        let ss: f64 = cells.iter().map(|c| c.within_ss(|p| p.draft_n)).sum();
        return Some(((ss / df as f64).sqrt(), "sd between passes"));
    }
    let se: Vec<f64> = cells
        .iter()
        .filter_map(|c| c.passes[0].draft_se_n)
        .collect();
    rms(&se).map(|v| (v, "rms batch-means SE of one pass"))
}

/// Root mean square (`None` for no values).
pub(super) fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// How many passes per case would detect a [`PLANNED_DIFFERENCE`] in draft, from the noise
/// measured at each speed ([`crate::stats::power`]).
pub(super) fn replication_section(
    speeds: &[f64],
    cells: &[Vec<Option<Cell>>],
    reference: Option<usize>,
    paired: &[PairedDifference],
) -> String {
    let alpha = 1.0 - CONFIDENCE;
    let mut md = format!(
        "\n## Replication needed\n\nPasses per design and speed that would detect a draft difference \
         of {:.0} % of CSS's between two designs (two-sided, α = {alpha:.2}, power {:.0} %; one \
         pair's test — a simultaneous comparison of three designs needs somewhat more), from the \
         scatter of one pass measured here. Where that scatter is the noise within a pass, the \
         scatter between beds can only add to it. The last column plans for designs compared \
         paired on shared beds (every design through each bed, as here), from the rms standard \
         error of one bed's paired difference: that counts the noise within a bed, not a \
         difference that changes from bed to bed.\n\n\
         | speed (km/h) | scatter of one pass (N) | from | {:.0} % of CSS (N) | passes per case | \
         smallest difference detectable now | beds, paired |\n|---|---|---|---|---|---|---|\n",
        100.0 * PLANNED_DIFFERENCE,
        100.0 * PLANNED_POWER,
        100.0 * PLANNED_DIFFERENCE,
    );
    for (s, row) in cells.iter().enumerate() {
        let Some((sigma, source)) = pass_scatter(row) else {
            continue;
        };
        let present: Vec<&Cell> = row.iter().flatten().collect();
        let base = match reference.and_then(|r| row[r].as_ref()) {
            Some(c) => c.mean(|p| p.draft_n),
            None => {
                present.iter().map(|c| c.mean(|p| p.draft_n)).sum::<f64>() / present.len() as f64
            }
        };
        let delta = PLANNED_DIFFERENCE * base;
        let now = present.iter().map(|c| c.r()).min().unwrap_or(1);
        let (Ok(n), Ok(mdd)) = (
            passes_for_difference(sigma, delta, alpha, PLANNED_POWER),
            detectable_difference(sigma, now, alpha, PLANNED_POWER),
        ) else {
            continue;
        };
        let se: Vec<f64> = paired
            .iter()
            .filter(|d| d.speed_kmh == speeds[s])
            .map(|d| d.se_n)
            .collect();
        let beds = rms(&se)
            .and_then(|v| beds_for_paired_difference(v, delta, alpha, PLANNED_POWER).ok())
            .map_or("—".to_string(), |n| n.to_string());
        let _ = writeln!(
            md,
            "| {} | {sigma:.0} | {source} | {delta:.0} | {n} | {mdd:.0} N ({:.1} %) with {now} | {beds} |",
            speeds[s],
            100.0 * mdd / base
        );
    }
    md
}

/// Where on the tool the draft acts: each pass's steady-window draft on the edge, the rest of
/// the shank and the tine (passes without the split are left out; empty when none has it).
pub(super) fn parts_section(cases: &[TillResult]) -> String {
    let mut rows = String::new();
    for c in cases {
        let Some(parts) = &c.parts else { continue };
        let cells: String = parts
            .iter()
            .map(|p| {
                format!(
                    " {:.0} ± {:.0} ({:.0} %) |",
                    p.draft_n,
                    p.draft_se_n,
                    100.0 * p.draft_n / c.draft_n
                )
            })
            .collect();
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {:.0} |{cells}",
            c.design, c.speed_kmh, c.seed, c.draft_n
        );
    }
    if rows.is_empty() {
        return rows;
    }
    let names: String = ToolPart::ALL
        .iter()
        .map(|p| format!(" {} (N, share) |", p.name()))
        .collect();
    format!(
        "\n## Draft by tool part\n\nSteady-window draft on the shank's leading edge (bevel strips), \
         the rest of the shank and the tine, each ± its batch-means SE; the parts sum to the \
         draft.\n\n| design | speed (km/h) | bed (seed) | draft (N) |{names}\n|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// The steady rule's verdict on every pass: its steady window, or the candidate closest to
/// passing for a pass that is not steady.
pub(super) fn steadiness_section(cases: &[TillResult]) -> String {
    let mut rows = String::new();
    for c in cases {
        let Some(s) = &c.steadiness else {
            let _ = writeln!(
                rows,
                "| {} | {} | {} | not judged | | | | |",
                c.design, c.speed_kmh, c.seed
            );
            continue;
        };
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {} | {:.0}–{:.0} | {} ± {:.0} | {:.0} | {:.2} |",
            c.design,
            c.speed_kmh,
            c.seed,
            if s.steady { "steady" } else { "not steady" },
            s.from_travel_mm,
            s.to_travel_mm,
            signed(s.slope_n_per_100mm, 0),
            s.slope_half_width_n_per_100mm,
            s.limit_n_per_100mm,
            s.ratio(),
        );
    }
    format!(
        "\n## Steadiness\n\nThe steady rule (`docs/convergence.md`): a window of at least 300 mm of \
         travel is steady when the draft's trend along it, with its 95 % interval, stays inside \
         ±2 % of the window's mean per 100 mm. Shown: the steady window, or for a pass that is \
         not steady the window closest to passing; ratio = (|slope| + half width) / limit, \
         steady at ≤ 1.\n\n\
         | design | speed (km/h) | bed (seed) | verdict | travel (mm) | slope ± 95 % (N per 100 mm) | \
         limit (N per 100 mm) | ratio |\n|---|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// Whether each pass's draft is still rising through its steady window: the least-squares
/// slope against the tool's travel ([`crate::stats::trend`]).
pub(super) fn trend_section(cases: &[TillResult], series: &[Vec<ForceSample>]) -> String {
    let mut rows = String::new();
    for (c, s) in cases.iter().zip(series) {
        let (x, y): (Vec<f64>, Vec<f64>) = s
            .iter()
            .filter(|r| r.t_s >= c.window_s[0] - 1e-9 && r.t_s <= c.window_s[1] + 1e-9)
            .map(|r| (1e3 * r.tool_x_m, -r.force_n[0]))
            .unzip();
        let Ok(t) = linear_trend(&x, &y) else {
            continue;
        };
        let _ = writeln!(
            rows,
            "| {} | {} | {} | {} | {:.0}–{:.0} | {} ± {:.0} | {} | {:.0} → {:.0} |",
            c.design,
            c.speed_kmh,
            c.seed,
            x.len(),
            x[0],
            x[x.len() - 1],
            signed(100.0 * t.slope, 0),
            100.0 * t.se,
            p_value(t.p()).trim_start_matches("= "),
            t.start,
            t.end,
        );
    }
    if rows.is_empty() {
        return rows;
    }
    format!(
        "\n## Draft along the reported window\n\nLeast-squares slope of the draft against the \
         tool's travel over each pass's reported window (its SE allows for correlated residuals, \
         `docs/statistics.md#trend`). A slope well away from zero says the draft was still \
         changing: the window mean then depends on where the window lies.\n\n\
         | design | speed (km/h) | bed (seed) | records | travel (mm) | slope (N per 100 mm) | p | \
         line, start → end (N) |\n|---|---|---|---|---|---|---|---|\n{rows}"
    )
}

/// `paired.csv`: one row per paired difference (none: the file is not written).
pub(super) fn write_paired_csv(path: &Path, paired: &[PairedDifference]) -> Result<()> {
    if paired.is_empty() {
        return Ok(());
    }
    let header = [
        "design",
        "speed_kmh",
        "seed",
        "records",
        "window_t0_s",
        "window_t1_s",
        "css_draft_n",
        "difference_n",
        "difference_se_n",
        "difference_se_df",
        "conservative",
        "comparisons",
        "interval_lo_n",
        "interval_hi_n",
        "p_bonferroni",
    ];
    let rows = paired.iter().map(|d| {
        vec![
            d.design.clone(),
            d.speed_kmh.to_string(),
            d.seed.to_string(),
            d.samples.to_string(),
            format!("{:.6}", d.window_s[0]),
            format!("{:.6}", d.window_s[1]),
            format!("{:.3}", d.reference_n),
            format!("{:.3}", d.mean_n),
            format!("{:.3}", d.se_n),
            d.df.to_string(),
            d.conservative.to_string(),
            d.comparisons.to_string(),
            format!("{:.3}", d.interval_n[0]),
            format!("{:.3}", d.interval_n[1]),
            format!("{:.6}", d.p),
        ]
    });
    crate::io::write_csv(path, &header, rows)
}

pub(super) fn write_pooled_csv(path: &Path, pooled: &[PooledDifference]) -> Result<()> {
    if pooled.is_empty() {
        // A folder that had replicate beds before must not keep their stale table.
        return match std::fs::remove_file(path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
            _ => Ok(()),
        };
    }
    let header = [
        "design",
        "speed_kmh",
        "seeds",
        "css_draft_n",
        "difference_n",
        "difference_se_n",
        "difference_se_df",
        "heterogeneity_p",
        "comparisons",
        "interval_lo_n",
        "interval_hi_n",
        "p_bonferroni",
    ];
    let rows = pooled.iter().map(|d| {
        let seeds: Vec<String> = d.seeds.iter().map(u64::to_string).collect();
        vec![
            d.design.clone(),
            d.speed_kmh.to_string(),
            seeds.join(" "),
            format!("{:.3}", d.reference_n),
            format!("{:.3}", d.mean_n),
            format!("{:.3}", d.se_n),
            format!("{:.3}", d.df),
            format!("{:.6}", d.heterogeneity_p),
            d.comparisons.to_string(),
            format!("{:.3}", d.interval_n[0]),
            format!("{:.3}", d.interval_n[1]),
            format!("{:.6}", d.p),
        ]
    });
    crate::io::write_csv(path, &header, rows)
}

/// What a difference's interval says of design − CSS.
pub(super) fn verdict(interval: [f64; 2]) -> &'static str {
    if interval[1] < 0.0 {
        "lower draft"
    } else if interval[0] > 0.0 {
        "higher draft"
    } else {
        "no difference resolved"
    }
}

/// The paired differences pooled over replicate beds ([`super::paired::pooled_over_beds`]).
pub(super) fn pooled_section(pooled: &[PooledDifference]) -> String {
    if pooled.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\n## Paired, pooled over the beds\n\nThe mean over the beds of each bed's paired \
         difference (each bed weighs the same), its SE from the noise within the passes \
         (√(Σ SE²) / beds, Welch–Satterthwaite df), {:.0} % intervals Bonferroni over the designs \
         at a speed. Cochran's Q asks whether the beds agree: where they do not (p < 0.05), the \
         difference changes from bed to bed and more beds are needed before it is a property \
         of the design.\n\n\
         | speed (km/h) | design | beds | CSS there (N) | design − CSS (N) | % of CSS | \
         interval (N) | p | beds agree (Q p) | verdict |\n|---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * CONFIDENCE
    );
    for d in pooled {
        let verdict = if d.heterogeneity_p < 0.05 {
            "beds disagree"
        } else {
            verdict(d.interval_n)
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.0} | {} ± {:.0} | {} | [{}, {}] | {} | {:.2} | {verdict} |",
            d.speed_kmh,
            d.design,
            d.seeds.len(),
            d.reference_n,
            signed(d.mean_n, 0),
            d.se_n,
            signed(100.0 * d.mean_n / d.reference_n, 1),
            signed(d.interval_n[0], 0),
            signed(d.interval_n[1], 0),
            p_value(d.p).trim_start_matches("= "),
            d.heterogeneity_p,
        );
    }
    md
}

/// The paired differences against CSS on the shared bed ([`super::paired`]).
pub(super) fn paired_section(paired: &[PairedDifference]) -> String {
    if paired.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "\n## Paired on the shared bed\n\nEvery design went through the same bed at each speed, \
         so its force records line up with CSS's, time for time. Design − CSS record by record \
         over the two passes' common steady window: what the bed does to the draft (a denser \
         patch, the rise as the soil ahead is pushed towards the far wall) cancels, and the \
         difference's batch-means SE is that of the difference series. {:.0} % intervals, \
         Bonferroni over the designs at a speed on a bed. The verdict holds for that bed; \
         replicate beds say whether it holds for others.\n\n\
         | speed (km/h) | design | bed (seed) | records | window (s) | CSS there (N) | \
         design − CSS (N) | % of CSS | interval (N) | p | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        100.0 * CONFIDENCE
    );
    for d in paired {
        let verdict = verdict(d.interval_n);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3}–{:.3} | {:.0} | {} ± {:.0}{} | {} | [{}, {}] | {} | {verdict} |",
            d.speed_kmh,
            d.design,
            d.seed,
            d.samples,
            d.window_s[0],
            d.window_s[1],
            d.reference_n,
            signed(d.mean_n, 0),
            d.se_n,
            if d.conservative { " †" } else { "" },
            signed(100.0 * d.mean_n / d.reference_n, 1),
            signed(d.interval_n[0], 0),
            signed(d.interval_n[1], 0),
            p_value(d.p).trim_start_matches("= "),
        );
    }
    md
}

pub(super) fn anova_section(designs: &[String], cells: &[Vec<Option<Cell>>]) -> String {
    let mut md = String::from("## Two-way ANOVA of the draft (design × speed)\n\n");
    let table: Option<Vec<Vec<Vec<f64>>>> = (0..designs.len())
        .map(|d| {
            cells
                .iter()
                .map(|row| {
                    row[d]
                        .as_ref()
                        .map(|c| c.passes.iter().map(|p| p.draft_n).collect())
                })
                .collect()
        })
        .collect();
    let result: std::result::Result<TwoWayAnova, String> = match table {
        None => Err("not every design was run at every speed".into()),
        Some(t) => two_way_anova(&t, ("design", "speed")).map_err(|e| e.to_string()),
    };
    let anova = match result {
        Ok(a) => a,
        Err(why) => {
            let _ = writeln!(md, "Not formed: {why}.");
            return md;
        }
    };
    if anova.has_interaction() {
        let _ = writeln!(
            md,
            "{} passes per cell: the model with the interaction; the error is the scatter \
             between passes of a cell.\n",
            anova.replicates
        );
    } else {
        md.push_str(
            "One pass per cell: the additive model, the design × speed interaction serving as \
             the error (an interaction, if there is one, counts as noise here and hides effects; \
             the batch-means SEs do not enter).\n\n",
        );
    }
    md.push_str("| source | SS (N²) | df | MS (N²) | F | p |\n|---|---|---|---|---|---|\n");
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or(String::new(), f);
    for r in &anova.rows {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {} | {} | {} | {} |",
            r.source,
            r.ss,
            r.df,
            opt(r.ms, &|v| format!("{v:.0}")),
            opt(r.f, &|v| format!("{v:.2}")),
            opt(r.p, &|v| p_value(v).trim_start_matches("= ").to_string()),
        );
    }
    md
}
