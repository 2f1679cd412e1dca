//! The thesis's tables as Markdown, and every run as CSV.

use super::{Group, MeanStd, Metric, Run};
use std::fmt::Write;

fn ms(v: Option<MeanStd>, digits: usize) -> String {
    match v {
        Some(m) if m.n > 1 => format!("{:.*} ± {:.*}", digits, m.mean, digits, m.std),
        Some(m) => format!("{:.*}", digits, m.mean),
        None => "–".into(),
    }
}

fn digits(m: Metric) -> usize {
    if m == Metric::Steps { 1 } else { 2 }
}

/// Markdown: one whole-run table (Table 27 layout: metrics × strategy/system columns, mean ±
/// std over runs), then a per-segment table (Table 28) for each group whose runs share
/// their segments.
pub fn markdown(groups: &[Group]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## Whole run (mean ± std over runs)\n");
    let _ = write!(out, "| |");
    for g in groups {
        let _ = write!(out, " {} / System {} |", g.strategy, g.system.to_string().to_uppercase());
    }
    let _ = write!(out, "\n|---|");
    for _ in groups {
        let _ = write!(out, "---|");
    }
    let _ = writeln!(out);
    let _ = write!(out, "| runs |");
    for g in groups {
        let _ = write!(out, " {} |", g.runs);
    }
    let _ = writeln!(out);
    for m in Metric::ALL {
        if groups.iter().all(|g| g.metric(m).is_none()) {
            continue;
        }
        let _ = write!(out, "| {} |", m.label());
        for g in groups {
            let _ = write!(out, " {} |", ms(g.metric(m), digits(m)));
        }
        let _ = writeln!(out);
    }
    let _ = write!(out, "| pooled median / P75 over checkpoints (m) |");
    for g in groups {
        let _ = write!(out, " {:.2} / {:.2} |", g.pooled_median_m, g.pooled_p75_m);
    }
    let _ = writeln!(out);
    for g in groups.iter().filter(|g| !g.segments.is_empty()) {
        let _ = writeln!(out, "\n## Segments: {} / System {} ({} runs)\n", g.strategy, g.system.to_string().to_uppercase(), g.runs);
        let _ = writeln!(
            out,
            "| segment | measured (m) | truth walked (m) | straight line (m) | walked / straight | compared with | distance error (%) | azimuth (°) | true azimuth (°) | height change (m) | true height change (m) | end error (m) | end error (% of segment) | floor right |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for s in &g.segments {
            // A distance error only against a known walked length or a straight segment's
            // line (eval::distance_basis), as in `krok eval` and the API's report.
            let _ = writeln!(
                out,
                "| {}–{} | {} | {} | {:.2} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} | {} |",
                s.from,
                s.to,
                ms(Some(s.measured_m), 2),
                ms(s.truth_walked_m, 2),
                s.straight_m,
                ms(s.walked_straight_ratio, 2),
                match s.distance_basis {
                    Some(crate::eval::DistanceBasis::Walked) => "walked",
                    Some(crate::eval::DistanceBasis::Straight) => "straight",
                    None => "–",
                },
                ms(s.distance_error_pct, 1),
                ms(Some(s.azimuth_deg), 1),
                s.truth_azimuth_deg,
                ms(s.height_change_m, 2),
                s.truth_height_change_m.map_or("–".into(), |v| format!("{v:.2}")),
                ms(Some(s.end_error_m), 2),
                ms(Some(s.end_error_pct), 1),
                s.floor_correct.map_or("–".into(), |f| format!("{:.0} %", 100.0 * f)),
            );
        }
    }
    out
}

/// One CSV row per run.
pub fn runs_csv(runs: &[Run]) -> String {
    let mut out = String::from(
        "log,strategy,system,steps,walked_m,end_error_m,end_error_pct,mean_m,median_m,p75_m,p95_m,rmse_m,ipin_score_m,checkpoints,distance_error_pct,true_steps,step_error_pct,fold\n",
    );
    let f3 = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    for r in runs {
        let e = r.eval.as_ref();
        let steps = e.map(|e| e.steps).or(r.step_count.as_ref().map(|c| c.detected));
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_field(&r.log),
            r.strategy,
            r.system,
            steps.map_or(String::new(), |n| n.to_string()),
            f3(e.map(|e| e.walked_m)),
            f3(e.map(|e| e.end_error_m)),
            f3(e.map(|e| e.end_error_pct)),
            f3(e.map(|e| e.errors.mean)),
            f3(e.map(|e| e.errors.median)),
            f3(e.map(|e| e.errors.p75)),
            f3(e.map(|e| e.errors.p95)),
            f3(e.map(|e| e.errors.rmse)),
            f3(e.and_then(|e| e.ipin_score_m)),
            e.map_or(0, |e| e.checkpoints.len()),
            f3(e.and_then(|e| e.distance).map(|d| d.error_pct)),
            r.step_count.as_ref().map_or(String::new(), |c| c.truth.to_string()),
            f3(r.step_count.as_ref().map(|c| c.error_pct)),
            r.fold.as_deref().map(csv_field).unwrap_or_default()
        );
    }
    out
}

/// A CSV field, quoted when it holds a comma or a quote.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}
