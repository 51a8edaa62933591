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

/// The planned success of a round as a table cell ("–" without one).
pub fn planned_cell(s: &RoundStats) -> String {
    s.planned.map(|p| format!("{:.0}%", 100.0 * p)).unwrap_or_else(|| "–".into())
}

/// Per design, its improved rounds' runs pooled: "name: s/n = x% [lo%, hi%] (rounds after1–afterK)".
pub fn pooled_after(designs: &[&str], stats: &[Vec<RoundStats>]) -> Vec<String> {
    designs
        .iter()
        .zip(stats)
        .filter(|(_, rounds)| rounds.len() > 1)
        .map(|(d, rounds)| {
            let (s, n) = rounds[1..].iter().fold((0u32, 0u32), |(s, n), r| (s + r.successes, n + r.runs));
            let pct = 100.0 * f64::from(s) / f64::from(n.max(1));
            let interval = query::udf::wilson(f64::from(s), f64::from(n), 0.95)
                .map(|(lo, hi)| format!(" [{:.1}%, {:.1}%]", 100.0 * lo, 100.0 * hi))
                .unwrap_or_default();
            let k = rounds.len() - 1;
            let which = if k == 1 { "round after1".to_string() } else { format!("rounds after1–after{k}") };
            format!("{:<10} {s}/{n} = {pct:.1}%{interval} ({which})", d)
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
    let svg2 = truth_plot(truth);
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
    let (w, h, pad) = (W, H, PAD);
    let colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];
    let rounds = stats.iter().map(|s| s.len()).max().unwrap_or(1).max(2);
    let legend = 90.0; // room right of the success plot for the design names
    let x = |r: usize| pad + (w - 2.0 * pad - legend) * r as f64 / (rounds - 1) as f64;
    let y = |v: f64| h - pad - (h - 2.0 * pad) * v;
    let mut svg1 = format!("<svg width='{w}' height='{h}' xmlns='http://www.w3.org/2000/svg'>");
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{}' y2='{}' stroke='black'/>", y(0.0), w - pad - legend, y(0.0));
    svg1 += &format!("<line x1='{pad}' y1='{}' x2='{pad}' y2='{}' stroke='black'/>", y(0.0), y(1.0));
    for t in [0.0, 0.5, 0.9, 1.0] {
        svg1 += &format!(
            "<text x='4' y='{}' font-size='10'>{:.0}%</text><line x1='{pad}' x2='{}' y1='{}' y2='{}' stroke='#ddd'/>",
            y(t) + 3.0,
            t * 100.0,
            w - pad - legend,
            y(t),
            y(t)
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
        let pts: Vec<String> = s
            .iter()
            .enumerate()
            .map(|(r, st)| format!("{:.1},{:.1}", x(r), y(f64::from(st.successes) / f64::from(st.runs.max(1)))))
            .collect();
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
