//! Leave-one-group-out evaluation: the logs are grouped (by trial, walker, phone, floor,
//! placement), and each group is tracked with parameters fitted on the OTHER groups only,
//! so every figure is measured on walks that did not choose the parameters.
//!
//! What is fitted is what a user would calibrate for a walker: the step-length model, from
//! the training logs' stretches of known length between checkpoints (the same stretches as
//! step-length calibration, [`crate::correct::calibrate`]). Everything else in the engine
//! adapts to each log's own signal.

use crate::correct::calibrate::{self, Stretch};
use crate::correct::frame::TrackFrame;
use crate::evaluation::Run;
use crate::session::Session;
use crate::step_length::StepLengthModel;
use crate::track::{System, Track};
use serde::{Deserialize, Serialize};

/// What the logs are grouped by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FoldBy {
    /// IPIN trial (`TrialNN` in the name); otherwise each log is its own trial.
    Trial,
    /// The walker (session metadata, or the dataset's naming: Oxford `<Phone>_<Walker>_…`,
    /// HuMoLiRe `imus/<walker>/…`).
    Walker,
    /// The phone model the log names.
    Phone,
    /// Site and floor (MSFT header), else the floor of the first checkpoint.
    Floor,
    /// The phone's placement (Oxford `…_<Placement>_<n>`).
    Placement,
    /// Each log alone (leave-one-log-out).
    Log,
}

impl FoldBy {
    pub const ALL: [FoldBy; 6] = [FoldBy::Trial, FoldBy::Walker, FoldBy::Phone, FoldBy::Floor, FoldBy::Placement, FoldBy::Log];

    pub fn name(self) -> &'static str {
        match self {
            FoldBy::Trial => "trial",
            FoldBy::Walker => "walker",
            FoldBy::Phone => "phone",
            FoldBy::Floor => "floor",
            FoldBy::Placement => "placement",
            FoldBy::Log => "log",
        }
    }
}

impl std::fmt::Display for FoldBy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for FoldBy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        FoldBy::ALL.into_iter().find(|b| b.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
            let known: Vec<&str> = FoldBy::ALL.iter().map(|b| b.name()).collect();
            format!("unknown fold grouping `{s}` (expected {})", known.join(", "))
        })
    }
}

/// Path components of a log's name, `/` or `\` separated.
fn components(path: &str) -> Vec<&str> {
    path.split(['/', '\\']).filter(|c| !c.is_empty()).collect()
}

/// A log's name without folders, `.gz`, `.txt`, `.zip`.
fn stem(path: &str) -> &str {
    let last = components(path).last().copied().unwrap_or(path);
    let last = last.strip_suffix(".gz").unwrap_or(last);
    last.strip_suffix(".txt").or_else(|| last.strip_suffix(".zip")).unwrap_or(last)
}

/// A log's own key: a file's stem, a folder's last two components (HuMoLiRe's
/// `<walker>/forward`: folder logs of one dataset share their names).
fn log_key(path: &str) -> String {
    let c = components(path);
    let last = c.last().copied().unwrap_or(path);
    if [".txt", ".gz", ".zip", ".csv"].iter().any(|e| last.ends_with(e)) || c.len() < 2 {
        stem(path).to_string()
    } else {
        format!("{}/{}", c[c.len() - 2], last)
    }
}

/// `TrialNN` of an IPIN log name.
fn ipin_trial(path: &str) -> Option<String> {
    let s = stem(path);
    let i = s.find("Trial")? + "Trial".len();
    let digits: String = s[i..].chars().take_while(char::is_ascii_digit).collect();
    (!digits.is_empty()).then(|| format!("trial {digits}"))
}

/// The Oxford step-counter folder name `<Phone>_<Walker>_<Surface>_<Placement>_<n>`, split.
fn oxford_parts(path: &str) -> Option<[&str; 5]> {
    components(path).iter().rev().find_map(|c| {
        let p: Vec<&str> = c.split('_').collect();
        let surface = p.get(2)?;
        (p.len() == 5 && (*surface == "Hard" || *surface == "Carpet") && p[4].chars().all(|c| c.is_ascii_digit())).then(|| [p[0], p[1], p[2], p[3], p[4]])
    })
}

/// HuMoLiRe's `…/imus/<walker>/<walk>`.
fn humolire_walker(path: &str) -> Option<&str> {
    let c = components(path);
    let i = c.iter().position(|x| *x == "imus")?;
    c.get(i + 1).copied().filter(|_| c.len() > i + 2)
}

/// The group of a log (`path`: as given on the command line, so folder names count), or
/// `None` when the log does not say.
pub fn group_key(by: FoldBy, path: &str, session: &Session) -> Option<String> {
    let meta = &session.meta;
    match by {
        FoldBy::Log => Some(log_key(path)),
        FoldBy::Trial => Some(ipin_trial(path).unwrap_or_else(|| stem(path).to_string())),
        FoldBy::Walker => {
            meta.walker.as_deref().or_else(|| humolire_walker(path)).map(|w| format!("walker {w}")).or_else(|| oxford_parts(path).map(|p| p[1].to_string()))
        }
        FoldBy::Phone => oxford_parts(path).map(|p| p[0].to_string()).or_else(|| meta.device.clone()),
        FoldBy::Placement => oxford_parts(path).map(|p| p[3].to_string()),
        FoldBy::Floor => match (&meta.site, &meta.floor_name) {
            (Some(s), Some(f)) => Some(format!("{s}/{f}")),
            (None, Some(f)) => Some(f.clone()),
            _ => session.checkpoints.first().and_then(|c| c.floor).map(|f| format!("floor {f}")),
        },
    }
}

/// The stretches of known length in one log, its step lengths divided by `stature` (the
/// walker's [`crate::step_length::height_scale`], as the track was made with it) so walkers
/// of different heights pool.
pub fn stretches(session: &Session, pdr: &Track, stature: f64) -> Vec<Stretch> {
    let frame = TrackFrame::of(pdr);
    let anchors: Vec<(f64, f64, f64)> = session.checkpoints.iter().filter_map(|c| frame.place(&c.pos).map(|(e, n)| (c.t, e, n))).collect();
    calibrate::stretches(&pdr.points, &anchors, 0.0).into_iter().map(|s| Stretch { truth_m: s.truth_m / stature, pdr_m: s.pdr_m / stature, ..s }).collect()
}

/// Plausible fitted linear models: a walker at 1.5–2.3 Hz makes steps of 0.35–1.1 m.
fn plausible(a: f64, b: f64) -> bool {
    let at = |f: f64| a + b * f;
    b >= 0.0 && (0.35..=1.1).contains(&at(1.5)) && (0.35..=1.1).contains(&at(2.3))
}

/// How a fold's model was fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitKind {
    /// `a` and `b` by least squares (the stretches' paces differ enough).
    Linear,
    /// The base model's lengths scaled by true / PDR distance.
    Scale,
    /// Nothing to fit from (no stretch of known length): the base model as is.
    Unchanged,
}

/// A step-length model fitted on training stretches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepFit {
    pub model: StepLengthModel,
    pub kind: FitKind,
    pub stretches: usize,
    pub true_distance_m: f64,
    /// RMS of the fitted model's relative error over the training stretches, % (weighted by
    /// their true length): how well the model explains the training walks.
    pub residual_pct: f64,
    /// The same error, each training group predicted by the model fitted on the other
    /// training groups (where there are two or more): how well the model transfers to a
    /// walker / trial / floor it was not fitted on, which is what chose it.
    pub transfer_pct: Option<f64>,
    /// True / PDR distance of a [`FitKind::Scale`] fit (1 otherwise).
    pub scale: f64,
}

impl StepFit {
    /// What the fitted model predicts for a stretch whose PDR length came from the base model.
    fn predict(&self, r: &Stretch) -> f64 {
        match (self.kind, self.model) {
            (FitKind::Linear, StepLengthModel::Linear { a, b }) => a * r.steps + b * r.sum_freq_hz,
            _ => self.scale * r.pdr_m,
        }
    }
}

/// Squared relative error and weight (true metres) of `fit` over `rows`.
fn error_sums(fit: &StepFit, rows: &[Stretch]) -> (f64, f64) {
    rows.iter().filter(|r| r.truth_m > 0.0).fold((0.0, 0.0), |(se, w), r| {
        let e = fit.predict(r) / r.truth_m - 1.0;
        (se + r.truth_m * e * e, w + r.truth_m)
    })
}

fn rms_pct((se, w): (f64, f64)) -> f64 {
    if w > 0.0 { 100.0 * (se / w).sqrt() } else { f64::NAN }
}

/// Choose and fit the step-length model from the training groups: `by_group[g][m]` holds
/// training group `g`'s stretches with candidate `m`'s PDR lengths.
///
/// Each candidate is fitted on all the groups; with two or more groups, it is also scored
/// on each group by the fit on the others ([`StepFit::transfer_pct`]) and the candidate
/// that transfers best wins: how well a model explains the walks it was fitted on says
/// little about a walker it has not seen (HuMoLiRe: a linear model scaled on one walker
/// explained him to 2.7 % and missed the other by 10 %). With one training group
/// transfer cannot be measured, and the candidate that takes each step's length from that
/// step's own signal (Weinberg) is kept over a pace-to-length line fitted on one group.
pub fn select_model(by_group: &[Vec<Vec<Stretch>>], candidates: &[StepLengthModel]) -> Option<StepFit> {
    let rows_of = |m: usize, skip: Option<usize>| -> Vec<Stretch> {
        by_group.iter().enumerate().filter(|(g, _)| Some(*g) != skip).flat_map(|(_, c)| c.get(m).into_iter().flatten().copied()).collect()
    };
    let fits: Vec<StepFit> = candidates
        .iter()
        .enumerate()
        .map(|(m, &model)| {
            let mut fit = fit_step_model(&rows_of(m, None), model);
            if by_group.len() >= 2 {
                let sums = (0..by_group.len()).fold((0.0, 0.0), |(se, w), h| {
                    let inner = fit_step_model(&rows_of(m, Some(h)), model);
                    let (s, v) = error_sums(&inner, by_group[h].get(m).map_or(&[][..], |r| &r[..]));
                    (se + s, w + v)
                });
                fit.transfer_pct = Some(rms_pct(sums)).filter(|v| v.is_finite());
            }
            fit
        })
        .collect();
    let fitted = || fits.iter().copied().filter(|f| f.kind != FitKind::Unchanged);
    let by_transfer = fitted().filter_map(|f| f.transfer_pct.map(|t| (t, f))).min_by(|a, b| a.0.total_cmp(&b.0)).map(|(_, f)| f);
    by_transfer.or_else(|| fitted().find(|f| matches!(f.model, StepLengthModel::Weinberg { .. }))).or_else(|| best_fit(&fits))
}

/// Of several fits on the same training walks (one per candidate model), the one whose
/// model explains them best; fits with nothing to fit from lose.
pub fn best_fit(fits: &[StepFit]) -> Option<StepFit> {
    fits.iter()
        .copied()
        .filter(|f| f.kind != FitKind::Unchanged && f.residual_pct.is_finite())
        .min_by(|a, b| a.residual_pct.total_cmp(&b.residual_pct))
        .or_else(|| fits.first().copied())
}

/// The stretches' mean step frequencies must span at least this (Hz, 10th to 90th
/// percentile) before `a` and `b` are fitted separately: walks at one natural pace pin the
/// line's level, not its slope (on the MSFT floors a slope fitted from a 0.2 Hz spread came
/// out near zero, 0.65 + 0.03·f, and made the held-out floor worse).
pub const MIN_PACE_SPAN_HZ: f64 = 0.4;

/// The 10th–90th percentile span of the stretches' mean step frequencies, Hz.
fn pace_span(rows: &[Stretch]) -> f64 {
    let f: Vec<f64> = rows.iter().filter(|r| r.steps > 0.0).map(|r| r.sum_freq_hz / r.steps).collect();
    match (crate::stats::percentile(&f, 10.0), crate::stats::percentile(&f, 90.0)) {
        (Some(lo), Some(hi)) => hi - lo,
        _ => 0.0,
    }
}

/// Fit the step-length model on `rows` (pooled over the training logs), starting from
/// `base`: a least-squares `a + b·f` when the paces span [`MIN_PACE_SPAN_HZ`] and the line
/// is plausible, else `base` scaled to the true distance, else `base` unchanged. The rows'
/// PDR lengths must come from `base`.
pub fn fit_step_model(rows: &[Stretch], base: StepLengthModel) -> StepFit {
    let Some(cal) = calibrate::fit(rows) else {
        return StepFit { model: base, kind: FitKind::Unchanged, stretches: 0, true_distance_m: 0.0, residual_pct: f64::NAN, transfer_pct: None, scale: 1.0 };
    };
    let spread = pace_span(rows) >= MIN_PACE_SPAN_HZ;
    let (model, kind) = match (cal.a, cal.b, base) {
        (Some(a), Some(b), StepLengthModel::Linear { .. }) if spread && plausible(a, b) => (StepLengthModel::Linear { a, b }, FitKind::Linear),
        (_, _, StepLengthModel::Linear { a, b }) => (StepLengthModel::Linear { a: a * cal.scale, b: b * cal.scale }, FitKind::Scale),
        (_, _, StepLengthModel::Weinberg { k }) => (StepLengthModel::Weinberg { k: k * cal.scale }, FitKind::Scale),
    };
    let scale = if kind == FitKind::Scale { cal.scale } else { 1.0 };
    let mut fit = StepFit { model, kind, stretches: cal.segments, true_distance_m: cal.true_distance_m, residual_pct: f64::NAN, transfer_pct: None, scale };
    fit.residual_pct = rms_pct(error_sums(&fit, rows));
    fit
}

/// One held-out group of one system: what its model was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoldReport {
    pub group: String,
    pub system: System,
    /// Logs in the group (held out) and in the training set.
    pub logs: usize,
    pub training_logs: usize,
    pub fit: StepFit,
}

fn model_text(m: &StepLengthModel) -> String {
    match *m {
        StepLengthModel::Linear { a, b } => format!("{a:.3} + {b:.3}·f"),
        StepLengthModel::Weinberg { k } => format!("Weinberg K {k:.3}"),
    }
}

fn median(v: &[f64]) -> Option<f64> {
    crate::stats::percentile(v, 50.0)
}

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |v| format!("{v:.2}"))
}

/// The figures of one set of runs: steps (mean), step-count error (mean / max |%|, where
/// the logs have step truth), median |distance error| per walk (%), pooled median / P75 of
/// the checkpoint errors, median IPIN score per walk.
fn figures(runs: &[&Run]) -> [String; 5] {
    let steps: Vec<f64> =
        runs.iter().filter_map(|r| r.eval.as_ref().map(|e| e.steps).or(r.step_count.as_ref().map(|c| c.detected))).map(|n| n as f64).collect();
    let step_err: Vec<f64> = runs.iter().filter_map(|r| r.step_count.as_ref().map(|c| c.error_pct.abs())).collect();
    let dist: Vec<f64> = runs.iter().filter_map(|r| r.eval.as_ref()?.distance.map(|d| d.error_pct.abs())).collect();
    let errs: Vec<f64> = runs.iter().flat_map(|r| r.scored().iter().map(|c| c.error_m)).collect();
    let ipin: Vec<f64> = runs.iter().filter_map(|r| r.eval.as_ref()?.ipin_score_m).collect();
    [
        fmt(crate::stats::mean(&steps)),
        match (crate::stats::mean(&step_err), step_err.iter().copied().reduce(f64::max)) {
            (Some(m), Some(x)) => format!("{m:.2} / {x:.2}"),
            _ => "–".into(),
        },
        fmt(median(&dist)),
        match (median(&errs), crate::stats::percentile(&errs, 75.0)) {
            (Some(m), Some(p)) => format!("{m:.2} / {p:.2}"),
            _ => "–".into(),
        },
        fmt(median(&ipin)),
    ]
}

/// Markdown: for every strategy × system, one row per held-out group (its logs scored with
/// the model fitted on the other groups), the pooled held-out row, and the in-sample row
/// (the model fitted on every log, scored on those same logs: labelled so).
pub fn markdown(by: FoldBy, folds: &[FoldReport], held_out: &[Run], in_sample: &[Run], in_sample_fits: &[(System, StepFit)]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "## Leave one {by} out
"
    );
    let _ = writeln!(
        out,
        "Each {by}'s logs are tracked with the step-length model fitted on the other {by}s' checkpoints; \
         the last row of each table is fitted on every log and scored on the same logs (in-sample, for comparison only).\n"
    );
    let mut keys: Vec<(String, System)> = Vec::new();
    for r in held_out {
        if !keys.contains(&(r.strategy.clone(), r.system)) {
            keys.push((r.strategy.clone(), r.system));
        }
    }
    for (strategy, system) in keys {
        let _ = writeln!(out, "### {strategy} / System {}\n", system.to_string().to_uppercase());
        let _ = writeln!(
            out,
            "| held-out {by} | logs | step model (fitted on the others) | fit | steps (mean) | step count error, mean / max (%) | distance error, median per walk (%) | error median / P75 (m) | IPIN score, median per walk (m) |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
        let of = |set: &[Run], group: Option<&str>| -> Vec<Run> {
            set.iter().filter(|r| r.strategy == strategy && r.system == system && group.is_none_or(|g| r.fold.as_deref() == Some(g))).cloned().collect()
        };
        for f in folds.iter().filter(|f| f.system == system) {
            let rs = of(held_out, Some(&f.group));
            let refs: Vec<&Run> = rs.iter().collect();
            let [steps, step_err, dist, err, ipin] = figures(&refs);
            let transfer = f.fit.transfer_pct.map_or_else(String::new, |t| format!(", {t:.1} % on each training {by} from the others"));
            let kind = match f.fit.kind {
                FitKind::Linear => format!("a, b from {} stretches (residual {:.1} %{transfer})", f.fit.stretches, f.fit.residual_pct),
                FitKind::Scale => format!("scale from {} stretches (residual {:.1} %{transfer})", f.fit.stretches, f.fit.residual_pct),
                FitKind::Unchanged => "none (no stretch of known length)".into(),
            };
            let _ = writeln!(out, "| {} | {} | {} | {kind} | {steps} | {step_err} | {dist} | {err} | {ipin} |", f.group, rs.len(), model_text(&f.fit.model));
        }
        let all = of(held_out, None);
        let refs: Vec<&Run> = all.iter().collect();
        let [steps, step_err, dist, err, ipin] = figures(&refs);
        let _ = writeln!(out, "| **all, held out** | {} | | | {steps} | {step_err} | {dist} | {err} | {ipin} |", all.len());
        let ins = of(in_sample, None);
        if !ins.is_empty() {
            let refs: Vec<&Run> = ins.iter().collect();
            let [steps, step_err, dist, err, ipin] = figures(&refs);
            let model = in_sample_fits.iter().find(|(s, _)| *s == system).map(|(_, f)| model_text(&f.model)).unwrap_or_default();
            let _ = writeln!(out, "| all, in-sample (fitted on these logs) | {} | {model} | | {steps} | {step_err} | {dist} | {err} | {ipin} |", ins.len());
        }
        let _ = writeln!(out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::{Checkpoint, CheckpointPos, SessionMeta};

    fn session(device: Option<&str>, site: Option<&str>, floor: Option<&str>, cp_floor: Option<i32>) -> Session {
        Session {
            meta: SessionMeta { device: device.map(String::from), site: site.map(String::from), floor_name: floor.map(String::from), ..SessionMeta::default() },
            checkpoints: vec![Checkpoint {
                t: 0.0,
                pos: CheckpointPos::Local { east_m: 0.0, north_m: 0.0 },
                floor: cp_floor,
                label: None,
                up_m: None,
                walked_m: None,
            }],
            ..Session::default()
        }
    }

    #[test]
    fn groups_from_the_datasets_names_and_metadata() {
        let ipin = session(Some("samsung SM-A520F"), None, None, Some(-2));
        let p = "data/ipin2023/more/IPIN2023_T3_TrainingTrial23_repetition02.txt.gz";
        assert_eq!(group_key(FoldBy::Trial, p, &ipin).as_deref(), Some("trial 23"));
        assert_eq!(group_key(FoldBy::Phone, p, &ipin).as_deref(), Some("samsung SM-A520F"));
        assert_eq!(group_key(FoldBy::Floor, p, &ipin).as_deref(), Some("floor -2"));
        assert_eq!(group_key(FoldBy::Log, p, &ipin).as_deref(), Some("IPIN2023_T3_TrainingTrial23_repetition02"));
        assert_eq!(group_key(FoldBy::Walker, p, &ipin), None);

        let msft = session(Some("OPPO PBCM10"), Some("5d2709a003f801723c3251bf"), Some("F4"), None);
        let p = "msft-indoor/site2/F4/path_data_files/5dd3a33227889b0006b76d2d.txt";
        assert_eq!(group_key(FoldBy::Floor, p, &msft).as_deref(), Some("5d2709a003f801723c3251bf/F4"));
        assert_eq!(group_key(FoldBy::Trial, p, &msft).as_deref(), Some("5dd3a33227889b0006b76d2d"));

        let none = session(None, None, None, None);
        let p = "/d/Oxford-step-counter-DataSet/optimisation/data/Samsung_Carmelo_Hard_NeckPouch_2";
        assert_eq!(group_key(FoldBy::Walker, p, &none).as_deref(), Some("Carmelo"));
        assert_eq!(group_key(FoldBy::Phone, p, &none).as_deref(), Some("Samsung"));
        assert_eq!(group_key(FoldBy::Placement, p, &none).as_deref(), Some("NeckPouch"));
        assert_eq!(group_key(FoldBy::Floor, p, &none), None);

        let p = "humolire/data/imus/3/forward";
        assert_eq!(group_key(FoldBy::Walker, p, &none).as_deref(), Some("walker 3"));
        assert_eq!(group_key(FoldBy::Log, p, &none).as_deref(), Some("3/forward"));
        assert_eq!(group_key(FoldBy::Walker, "humolire/data/imus/README.MD", &none), None);
    }

    #[test]
    fn fold_names_round_trip() {
        for b in FoldBy::ALL {
            assert_eq!(b.name().parse::<FoldBy>().unwrap(), b);
        }
        assert!("site".parse::<FoldBy>().unwrap_err().contains("walker"));
    }

    fn rows(pts: &[(f64, f64)], a: f64, b: f64, base: (f64, f64)) -> Vec<Stretch> {
        // Stretches of 20 steps at frequency f: truth from (a, b), PDR from the base model.
        pts.iter().map(|&(f, _)| Stretch { steps: 20.0, sum_freq_hz: 20.0 * f, pdr_m: 20.0 * (base.0 + base.1 * f), truth_m: 20.0 * (a + b * f) }).collect()
    }

    #[test]
    fn fits_a_line_when_paces_differ_and_a_scale_when_they_do_not() {
        let base = StepLengthModel::Linear { a: 0.26, b: 0.22 };
        let f = rows(&[(1.6, 0.0), (1.9, 0.0), (2.2, 0.0)], 0.30, 0.20, (0.26, 0.22));
        let fit = fit_step_model(&f, base);
        assert_eq!(fit.kind, FitKind::Linear);
        // A narrower spread of paces (1.8–2.1 Hz) pins the level only: a scale.
        let narrow = rows(&[(1.8, 0.0), (1.95, 0.0), (2.1, 0.0)], 0.30, 0.20, (0.26, 0.22));
        assert_eq!(fit_step_model(&narrow, base).kind, FitKind::Scale);
        match fit.model {
            StepLengthModel::Linear { a, b } => assert!((a - 0.30).abs() < 1e-9 && (b - 0.20).abs() < 1e-9, "{a} {b}"),
            m => panic!("{m:?}"),
        }
        // One pace only: truth 10 % longer than the base says → the base × 1.1.
        let one: Vec<Stretch> = rows(&[(1.8, 0.0), (1.8, 0.0), (1.8, 0.0)], 0.26 * 1.1, 0.22 * 1.1, (0.26, 0.22));
        let fit = fit_step_model(&one, base);
        assert_eq!(fit.kind, FitKind::Scale);
        match fit.model {
            StepLengthModel::Linear { a, b } => assert!((a - 0.286).abs() < 1e-9 && (b - 0.242).abs() < 1e-9),
            m => panic!("{m:?}"),
        }
        assert_eq!(fit_step_model(&[], base).kind, FitKind::Unchanged);
    }

    #[test]
    fn the_model_that_explains_the_training_walks_wins() {
        // Truth follows the base line exactly: the linear fit's residual is 0; a candidate
        // whose PDR lengths scatter ±10 % around the truth keeps a 10 % residual.
        let base = StepLengthModel::Linear { a: 0.26, b: 0.22 };
        let exact = rows(&[(1.8, 0.0), (1.9, 0.0), (2.0, 0.0)], 0.26, 0.22, (0.26, 0.22));
        let lin = fit_step_model(&exact, base);
        assert!(lin.residual_pct < 1e-9, "{lin:?}");
        let scattered: Vec<Stretch> = exact.iter().zip([0.9, 1.1, 1.0]).map(|(r, k)| Stretch { pdr_m: r.truth_m * k, ..*r }).collect();
        let wb = fit_step_model(&scattered, StepLengthModel::Weinberg { k: 0.5 });
        assert!(wb.residual_pct > 5.0, "{wb:?}");
        assert_eq!(best_fit(&[wb, lin]).unwrap().model, lin.model);
        let none = fit_step_model(&[], base);
        assert_eq!(best_fit(&[none, wb]).unwrap().model, wb.model);
    }

    #[test]
    fn the_model_that_transfers_between_groups_wins() {
        // Two walkers whose true step length is 0.70 m and 0.80 m at the same pace. The
        // "linear" candidate's PDR lengths do not see the difference (0.70 m for both); the
        // "Weinberg" candidate's follow each walker's truth within ±1 %.
        let walker = |truth: f64, lin_pdr: f64, wb_pdr: f64| -> Vec<Vec<Stretch>> {
            let st = |pdr: f64| (0..4).map(|_| Stretch { steps: 20.0, sum_freq_hz: 36.0, pdr_m: 20.0 * pdr, truth_m: 20.0 * truth }).collect();
            vec![st(lin_pdr), st(wb_pdr)]
        };
        let cands = [StepLengthModel::Linear { a: 0.26, b: 0.22 }, StepLengthModel::Weinberg { k: 0.5 }];
        let groups = vec![walker(0.70, 0.70, 0.70 * 1.01), walker(0.80, 0.70, 0.80 * 0.99)];
        let fit = select_model(&groups, &cands).unwrap();
        assert!(matches!(fit.model, StepLengthModel::Weinberg { .. }), "{fit:?}");
        assert!(fit.transfer_pct.unwrap() < 3.0, "{fit:?}");
        // One training group: both explain it exactly, transfer is unmeasured, and the
        // per-step (Weinberg) model is kept over the line.
        let one = vec![walker(0.70, 0.70, 0.70)];
        let fit = select_model(&one, &cands).unwrap();
        assert!(matches!(fit.model, StepLengthModel::Weinberg { .. }) && fit.transfer_pct.is_none(), "{fit:?}");
        // A single candidate is fitted whatever the groups.
        assert!(matches!(select_model(&one, &cands[..1]).unwrap().model, StepLengthModel::Linear { .. }));
    }

    #[test]
    fn an_implausible_line_falls_back_to_the_scale() {
        // Paces differ but the truth runs backwards with frequency (b < 0): scale only.
        let base = StepLengthModel::Linear { a: 0.26, b: 0.22 };
        let f = rows(&[(1.6, 0.0), (1.9, 0.0), (2.2, 0.0)], 1.2, -0.25, (0.26, 0.22));
        assert_eq!(fit_step_model(&f, base).kind, FitKind::Scale);
    }
}
