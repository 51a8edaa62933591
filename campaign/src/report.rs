//! What a campaign reports: table cells, the pooled success after improvement, the measured cost
//! of looks planned on assumed pauses, and the HTML report with its plots.

use crate::rounds::RoundStats;
use crate::truth::TruthRow;
use std::collections::BTreeMap;

/// The planned check overhead, starred when the plan's looks were planned before any alarm was
/// logged ([`assumed_pauses`]).
pub fn overhead_cell(s: &RoundStats) -> String {
    format!("{:.1}%{}", 100.0 * s.check_overhead, if s.pause_assumed { "*" } else { "" })
}

/// What a starred overhead means.
pub fn assumed_note() -> String {
    format!(
        "planned before any alarm was logged: the looks' false alarms are priced at the assumed intervention \
         pause ({:.0} s) and false-alarm rate ({:.0}%), included in the planned overhead (alarms r/f: repairs / \
         false alarms)",
        planner::assemble::ASSUMED_INTERVENTION_S,
        100.0 * planner::assemble::CHECK_FALSE_ALARM
    )
}

/// Per round whose looks were planned before any alarm was logged: what their false alarms cost,
/// measured ("tower after1: 2 false alarm(s) in 24 runs paused the cell 2.5 s per run, 13.2% of
/// the plan without checks").
pub fn assumed_pauses(designs: &[&str], stats: &[Vec<RoundStats>]) -> Vec<String> {
    let mut out = vec![];
    for (d, rounds) in designs.iter().zip(stats) {
        for (r, s) in rounds.iter().enumerate().filter(|(_, s)| s.pause_assumed) {
            let per_run = f64::from(s.false_alarms) * s.pause_s / f64::from(s.runs.max(1));
            out.push(format!(
                "{} after{r}: {} false alarm(s) in {} runs paused the cell {per_run:.1} s per run, {:.1}% of the plan \
                 without checks (planned overhead {:.1}%)",
                d,
                s.false_alarms,
                s.runs,
                100.0 * per_run / s.bare_makespan.max(1e-9),
                100.0 * s.check_overhead
            ));
        }
    }
    out
}

/// The planned success of a round as a table cell ("–" without one), marked "!" when it lies
/// outside the 95% interval of what the round observed ([`predicted_inside`]).
pub fn planned_cell(s: &RoundStats) -> String {
    let mark = if predicted_inside(s) == Some(false) { "!" } else { "" };
    s.planned.map(|p| format!("{:.0}%{mark}", 100.0 * p)).unwrap_or_else(|| "–".into())
}

/// What a "!" on a planned success means.
pub const OUTSIDE_NOTE: &str =
    "! the planned success lies outside the 95% Wilson interval of the round's observed success";

/// Whether a round's predicted success lies in the 95% Wilson interval of what it observed
/// (None without a prediction).
pub fn predicted_inside(s: &RoundStats) -> Option<bool> {
    let p = s.planned?;
    let (lo, hi) = query::udf::wilson(f64::from(s.successes), f64::from(s.runs), 0.95)?;
    Some(lo - 1e-9 <= p && p <= hi + 1e-9)
}

/// Runs of one policy pooled over rounds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pooled {
    /// Runs.
    pub runs: u32,
    /// Successful runs.
    pub successes: u32,
    /// Cell time, a reset after each failed run (s).
    pub attempt_s: f64,
    /// Summed run time (s).
    pub run_s: f64,
    /// Summed predicted success over rounds with a prediction, and their count.
    pub planned: (f64, u32),
    /// Summed check overhead (fraction) and checks, over the rounds.
    pub overhead: (f64, usize),
    /// Rounds pooled.
    pub rounds: u32,
}

impl Pooled {
    /// Adds one round of the chosen policy.
    pub fn add_round(&mut self, s: &RoundStats) {
        self.add(s.runs, s.successes, (s.attempt_s, s.makespan_tpg * f64::from(s.runs)), s.planned);
        self.overhead.0 += s.check_overhead;
        self.overhead.1 += s.checks;
    }

    /// Adds one round of a reference policy.
    pub fn add_reference(&mut self, r: &crate::rounds::PolicyRuns) {
        self.add(r.runs, r.successes, (r.attempt_s, r.run_s), r.planned);
        self.overhead.0 += r.check_overhead;
        self.overhead.1 += r.checks;
    }

    fn add(&mut self, runs: u32, successes: u32, (attempt_s, run_s): (f64, f64), planned: Option<f64>) {
        self.runs += runs;
        self.successes += successes;
        self.attempt_s += attempt_s;
        self.run_s += run_s;
        if let Some(p) = planned {
            self.planned.0 += p;
            self.planned.1 += 1;
        }
        self.rounds += 1;
    }

    /// Success rate.
    pub fn success(&self) -> f64 {
        f64::from(self.successes) / f64::from(self.runs.max(1))
    }

    /// The success rate's 95% Wilson interval.
    pub fn interval(&self) -> Option<(f64, f64)> {
        query::udf::wilson(f64::from(self.successes), f64::from(self.runs), 0.95)
    }

    /// Successful builds per hour.
    pub fn throughput(&self) -> f64 {
        crate::rounds::throughput(self.successes, self.attempt_s)
    }

    /// Mean run time (s).
    pub fn makespan(&self) -> f64 {
        self.run_s / f64::from(self.runs.max(1))
    }

    /// Mean predicted success of the rounds.
    pub fn planned(&self) -> Option<f64> {
        (self.planned.1 > 0).then(|| self.planned.0 / f64::from(self.planned.1))
    }

    /// Mean check overhead of the rounds (fraction).
    pub fn overhead(&self) -> f64 {
        self.overhead.0 / f64::from(self.rounds.max(1))
    }
}

/// One design's loop, judged: the baseline, the learning round (the first improved round: its
/// evaluators saw baseline runs only), the improved rounds after it pooled, and the reference
/// policies pooled over the same rounds.
#[derive(Debug, Clone)]
pub struct Judged {
    /// The design.
    pub design: String,
    /// The baseline round.
    pub baseline: Pooled,
    /// The learning round (None without improved rounds).
    pub learning: Option<Pooled>,
    /// The improved rounds after the learning round, pooled (None with fewer than two improved
    /// rounds).
    pub pooled: Option<Pooled>,
    /// Which rounds `pooled` holds (1-based improved rounds).
    pub pooled_rounds: (usize, usize),
    /// The reference policies over the pooled rounds (or the learning round without them).
    pub references: Vec<(crate::planning::Policy, Pooled)>,
}

/// Runs the judgement needs pooled per design after the learning round.
pub const JUDGED_RUNS: u32 = 48;

/// Each design's loop judged (see [`Judged`]).
pub fn judge(designs: &[&str], stats: &[Vec<RoundStats>]) -> Vec<Judged> {
    designs
        .iter()
        .zip(stats)
        .filter(|(_, rounds)| !rounds.is_empty())
        .map(|(d, rounds)| {
            let one = |s: &RoundStats| {
                let mut p = Pooled::default();
                p.add_round(s);
                p
            };
            let later = rounds.get(2..).unwrap_or_default();
            let pooled = (!later.is_empty()).then(|| {
                let mut p = Pooled::default();
                later.iter().for_each(|s| p.add_round(s));
                p
            });
            let ref_rounds = if later.is_empty() { rounds.get(1..2).unwrap_or_default() } else { later };
            let references = crate::planning::Policy::REFERENCES
                .iter()
                .filter(|_| !ref_rounds.is_empty())
                .map(|policy| {
                    let mut p = Pooled::default();
                    let runs = ref_rounds.iter().flat_map(|s| &s.references).filter(|r| r.policy == *policy);
                    runs.for_each(|r| p.add_reference(r));
                    (*policy, p)
                })
                .collect();
            Judged {
                design: d.to_string(),
                baseline: one(&rounds[0]),
                learning: rounds.get(1).map(one),
                pooled,
                pooled_rounds: (2, rounds.len().saturating_sub(1)),
                references,
            }
        })
        .collect()
}

/// Throughput against the baseline's ("1.23×"; "–" when the baseline built nothing).
pub fn ratio_cell(p: &Pooled, baseline: &Pooled) -> String {
    if baseline.throughput() > 0.0 {
        format!("{:.2}×", p.throughput() / baseline.throughput())
    } else {
        "–".into()
    }
}

/// A success rate with its 95% Wilson interval: "s/n = x% [lo%, hi%]".
pub fn success_cell(p: &Pooled) -> String {
    let interval =
        p.interval().map(|(lo, hi)| format!(" [{:.1}%, {:.1}%]", 100.0 * lo, 100.0 * hi)).unwrap_or_default();
    format!("{}/{} = {:.1}%{interval}", p.successes, p.runs, 100.0 * p.success())
}

/// Per design, its improved rounds after the learning round pooled: "name: s/n = x% [lo%, hi%]
/// (rounds after2–afterK)", or the learning round alone, said to be too few to judge.
pub fn pooled_after(designs: &[&str], stats: &[Vec<RoundStats>]) -> Vec<String> {
    judge(designs, stats)
        .iter()
        .filter_map(|j| match (&j.pooled, &j.learning) {
            (Some(p), _) => {
                let (a, b) = j.pooled_rounds;
                let which = if a == b { format!("round after{a}") } else { format!("rounds after{a}–after{b}") };
                let few = if p.runs < JUDGED_RUNS {
                    format!("; fewer than {JUDGED_RUNS} runs: too few to judge")
                } else {
                    String::new()
                };
                Some(format!("{:<10} {} ({which}{few})", j.design, success_cell(p)))
            }
            (None, Some(l)) => Some(format!(
                "{:<10} {} (the learning round only: too few runs to judge the loop)",
                j.design,
                success_cell(l)
            )),
            (None, None) => None,
        })
        .collect()
}

/// The HTML report: success per round, estimate vs truth, Table I analog, pooled success, regret.
pub fn html(
    designs: &[&str],
    stats: &[Vec<RoundStats>],
    truth: &[TruthRow],
    regret: &BTreeMap<u32, (u64, f64)>,
) -> String {
    let svg1 = success_plot(designs, stats);
    let svg_tp = throughput_plot(designs, stats);
    let svg2 = truth_plot(truth);
    let judged = judged_rows(designs, stats);
    let rows = table_rows(designs, stats);
    let pooled: String = pooled_after(designs, stats).iter().map(|l| format!("<li>{l}</li>")).collect();
    let assumed: String = match assumed_pauses(designs, stats) {
        u if u.is_empty() => String::new(),
        u => format!(
            "<p>* {}. Measured:</p><ul>{}</ul>",
            assumed_note(),
            u.iter().map(|l| format!("<li>{l}</li>")).collect::<String>()
        ),
    };
    let reg: String = regret
        .iter()
        .map(|(r, (n, g))| format!("<li>round {r}: {n} transits, cumulative regret {g:.2}</li>"))
        .collect();
    format!(
        "<!doctype html><html><head><meta charset='utf-8'><title>skillbase demo</title>\
         <style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:right}}</style></head><body>\
         <h1>skillbase closed-loop demo</h1>\
         <h2>Success rate per round</h2>{svg1}\
         <h2>Throughput per round (successful builds per hour, a reset after each failed run)</h2>{svg_tp}\
         <h2>The loop judged: baseline, learning round, the rounds after it pooled, and the reference policies on the same seeds</h2>\
         <table><tr><th>design</th><th>policy</th><th>runs</th><th>success (95% Wilson)</th><th>planned</th><th>mean run s</th><th>builds/h</th><th>× baseline</th><th>checks</th><th>check overhead</th></tr>{judged}</table>\
         <h2>Per-skill failure probability: estimate (95% interval) vs hidden truth</h2>{svg2}\
         <h2>Table I analog</h2><table><tr><th>design</th><th>round</th><th>runs</th><th>success</th><th>planned</th><th>survival</th><th>seq s</th><th>TPG s</th><th>checks</th><th>check overhead</th><th>alarms: repairs / false</th><th>misaligned / places</th><th>lost: aborted / collapsed / defects</th><th>new bricks</th></tr>{rows}</table>\
         {assumed}<p>Success after improvement, the improved rounds pooled (95% Wilson interval):</p><ul>{pooled}</ul>\
         <h2>Transit algorithm regret</h2><ul>{reg}</ul></body></html>"
    )
}

/// Plot size and padding (px).
const W: f64 = 520.0;
const H: f64 = 260.0;
const PAD: f64 = 40.0;

/// Success rate per round, a line per design.
fn success_plot(designs: &[&str], stats: &[Vec<RoundStats>]) -> String {
    let ticks = [0.0, 0.5, 0.9, 1.0].map(|t| (t, format!("{:.0}%", 100.0 * t)));
    round_plot(designs, stats, &|s| s.success_rate(), 1.0, &ticks)
}

/// Throughput (successful builds per hour) per round, a line per design.
fn throughput_plot(designs: &[&str], stats: &[Vec<RoundStats>]) -> String {
    let top = stats.iter().flatten().map(RoundStats::throughput).fold(1.0, f64::max) * 1.1;
    let ticks = [0.0, 0.25, 0.5, 0.75, 1.0].map(|t| (t * top, format!("{:.0}/h", t * top)));
    round_plot(designs, stats, &|s| s.throughput(), top, &ticks)
}

/// A value per round, a line per design, on a scale from 0 to `top` with labelled `ticks`.
fn round_plot(
    designs: &[&str],
    stats: &[Vec<RoundStats>],
    value: &dyn Fn(&RoundStats) -> f64,
    top: f64,
    ticks: &[(f64, String)],
) -> String {
    let (w, h, pad) = (W, H, PAD);
    let colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
    let rounds = stats.iter().map(|s| s.len()).max().unwrap_or(1).max(2);
    let legend = 90.0; // room right of the success plot for the design names
    let x = |r: usize| pad + (w - 2.0 * pad - legend) * r as f64 / (rounds - 1) as f64;
    let y = |v: f64| h - pad - (h - 2.0 * pad) * v / top.max(1e-9);
    let mut svg1 = format!("<svg width='{w}' height='{h}' xmlns='http://www.w3.org/2000/svg'>");
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{}' y2='{}' stroke='black'/>", y(0.0), w - pad - legend, y(0.0));
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{pad}' y2='{}' stroke='black'/>", y(0.0), y(top));
    for (t, label) in ticks {
        svg1 += &format!(
            "<text x='4' y='{}' font-size='10'>{label}</text><line x1='{pad}' x2='{}' y1='{}' y2='{}' stroke='#ddd'/>",
            y(*t) + 3.0,
            w - pad - legend,
            y(*t),
            y(*t)
        );
    }
    for r in 0..rounds {
        svg1 += &format!(
            "<text x='{}' y='{}' font-size='10' text-anchor='middle'>{}</text>",
            x(r),
            h - pad + 14.0,
            if r == 0 { "baseline".to_string() } else { format!("round {r}") }
        );
    }
    for (k, (d, s)) in designs.iter().zip(stats).enumerate() {
        let c = colors[k % colors.len()];
        let pts: Vec<String> = s.iter().enumerate().map(|(r, st)| format!("{:.1},{:.1}", x(r), y(value(st)))).collect();
        svg1 += &format!("<polyline fill='none' stroke='{c}' stroke-width='2' points='{}'/>", pts.join(" "));
        svg1 += &format!(
            "<text x='{}' y='{}' font-size='11' fill='{c}'>{}</text>",
            w - pad - legend + 10.0,
            20.0 + 14.0 * k as f64,
            d
        );
    }
    svg1 += "</svg>";
    svg1
}

/// Per skill key: the estimate with its 95% interval against the hidden truth.
fn truth_plot(truth: &[TruthRow]) -> String {
    let (w, h, pad) = (W, H, PAD);
    let maxp = truth.iter().map(|t| t.hi.max(t.truth)).fold(0.02, f64::max) * 1.1;
    let sx = |v: f64| pad + (w - 2.0 * pad) * v / maxp;
    let sy = |v: f64| h - pad - (h - 2.0 * pad) * v / maxp;
    let mut svg2 = format!("<svg width='{w}' height='{h}' xmlns='http://www.w3.org/2000/svg'>");
    svg2 += &format!(
        "<line x1='{}' y1='{}' x2='{}' y2='{}' stroke='#999' stroke-dasharray='4'/>",
        sx(0.0),
        sy(0.0),
        sx(maxp),
        sy(maxp)
    );
    svg2 += &format!("<text x='{}' y='{}' font-size='10'>truth → (max {maxp:.3})</text>", w / 2.0, h - 8.0);
    svg2 += "<text x='4' y='14' font-size='10'>estimate ↑</text>";
    for t in truth {
        svg2 += &format!(
            "<line x1='{0:.1}' x2='{0:.1}' y1='{1:.1}' y2='{2:.1}' stroke='#1f77b4'/><circle cx='{0:.1}' cy='{3:.1}' r='3' fill='#1f77b4'/><text x='{4:.1}' y='{3:.1}' font-size='9'>{5}</text>",
            sx(t.truth),
            sy(t.lo),
            sy(t.hi),
            sy(t.estimate),
            sx(t.truth) + 5.0,
            t.key
        );
    }
    svg2 += "</svg>";
    svg2
}

/// The judged loop's rows (see [`judge`]).
fn judged_rows(designs: &[&str], stats: &[Vec<RoundStats>]) -> String {
    let mut rows = String::new();
    for j in judge(designs, stats) {
        for (label, p) in judged_lines(&j) {
            rows += &format!(
                "<tr><td>{}</td><td>{label}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{:.1}%</td></tr>",
                j.design,
                p.runs,
                success_cell(&p),
                p.planned().map(|x| format!("{:.0}%", 100.0 * x)).unwrap_or_else(|| "–".into()),
                p.makespan(),
                p.throughput(),
                ratio_cell(&p, &j.baseline),
                p.overhead.1 / (p.rounds.max(1) as usize),
                100.0 * p.overhead(),
            );
        }
    }
    rows
}

/// A judged design's lines: (label, pooled runs) for the baseline, the learning round, the pooled
/// rounds and the references.
pub fn judged_lines(j: &Judged) -> Vec<(String, Pooled)> {
    let mut out = vec![("baseline".to_string(), j.baseline)];
    if let Some(l) = j.learning {
        out.push(("learning (after1)".into(), l));
    }
    if let Some(p) = j.pooled {
        let (a, b) = j.pooled_rounds;
        out.push((if a == b { format!("after{a}") } else { format!("pooled after{a}–{b}") }, p));
    }
    for (policy, p) in &j.references {
        out.push((format!("ref: {}", policy.name()), *p));
    }
    out
}

/// The Table I analog's rows.
fn table_rows(designs: &[&str], stats: &[Vec<RoundStats>]) -> String {
    let mut rows = String::new();
    for (d, s) in designs.iter().zip(stats) {
        for (r, st) in s.iter().enumerate() {
            rows += &format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.0}%</td><td>{}</td><td>{:.1}</td><td>{:.1}</td><td>{:.1}</td><td>{}</td><td>{}</td><td>{} / {}</td><td>{} / {}</td><td>{} / {} / {}</td><td>{}</td></tr>",
                d,
                if r == 0 { "before".into() } else { format!("after {r}") },
                st.runs,
                100.0 * f64::from(st.successes) / f64::from(st.runs.max(1)),
                planned_cell(st),
                st.survival,
                st.makespan_seq,
                st.makespan_tpg,
                st.checks,
                overhead_cell(st),
                st.repairs,
                st.false_alarms,
                st.misaligned,
                st.places,
                st.lost.0,
                st.lost.1,
                st.lost.2,
                st.replaced
            );
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::Policy;
    use crate::rounds::PolicyRuns;

    fn round(successes: u32, attempt_s: f64, refs: &[(u32, f64)]) -> RoundStats {
        let references = Policy::REFERENCES
            .iter()
            .zip(refs)
            .map(|(p, (s, t))| PolicyRuns {
                policy: *p,
                runs: 24,
                successes: *s,
                attempt_s: *t,
                run_s: *t,
                planned: Some(0.5),
                checks: 3,
                check_overhead: 0.1,
            })
            .collect();
        RoundStats {
            runs: 24,
            successes,
            attempt_s,
            makespan_tpg: 10.0,
            planned: Some(0.9),
            references,
            ..Default::default()
        }
    }

    /// The learning round stands alone; the rounds after it pool, and so do the references over
    /// the same rounds; throughput is successes per hour of the pooled cell time.
    #[test]
    fn the_rounds_after_the_learning_round_are_pooled_with_their_references() {
        let stats = vec![vec![
            round(12, 3600.0, &[]),
            round(20, 3600.0, &[(1, 100.0), (2, 100.0)]),
            round(23, 1800.0, &[(10, 3600.0), (24, 7200.0)]),
            round(24, 1800.0, &[(14, 3600.0), (24, 7200.0)]),
        ]];
        let j = &judge(&["d"], &stats)[0];
        assert_eq!(j.baseline.successes, 12);
        assert_eq!(j.learning.map(|l| l.successes), Some(20));
        let p = j.pooled.expect("two rounds after the learning round");
        assert_eq!((p.runs, p.successes, p.rounds), (48, 47, 2));
        assert!((p.throughput() - 47.0).abs() < 1e-9, "47 builds in 3600 s");
        assert_eq!(j.pooled_rounds, (2, 3));
        let (policy, none) = j.references[0];
        assert_eq!((policy, none.runs, none.successes), (Policy::NoChecks, 48, 24));
        assert!((none.throughput() - 12.0).abs() < 1e-9);
        assert_eq!(j.references[1].1.successes, 48);
        assert_eq!(ratio_cell(&p, &j.baseline), "3.92×");
        assert!(success_cell(&p).starts_with("47/48 = 97.9% ["), "{}", success_cell(&p));
        // one improved round: the learning round alone, said to be too few to judge
        let short = vec![stats[0][..2].to_vec()];
        assert!(judge(&["d"], &short)[0].pooled.is_none());
        assert!(pooled_after(&["d"], &short)[0].contains("the learning round only"));
        // a baseline that built nothing has no ratio
        let zero = Pooled { runs: 24, attempt_s: 100.0, ..Default::default() };
        assert_eq!(ratio_cell(&p, &zero), "–");
    }

    #[test]
    fn a_prediction_outside_the_rounds_interval_is_marked() {
        let mut s = round(12, 3600.0, &[]);
        assert_eq!(predicted_inside(&s), Some(false), "0.9 planned, 12/24 observed");
        assert!(planned_cell(&s).ends_with('!'));
        s.successes = 22;
        assert_eq!(predicted_inside(&s), Some(true));
        assert_eq!(planned_cell(&s), "90%");
    }
}
