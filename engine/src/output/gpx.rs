//! GPX 1.1: one track segment with a point per step. `<time>` is UTC when the log's clock
//! maps to it, `<ele>` only when the absolute altitude is known; everything else Krok knows
//! of a point (relative time and height, floor, heading, a correction's fix verdicts) is in
//! `<extensions>` under [`KROK_NS`]. Written by hand: the `gpx` crate writes no extensions.

use super::OutputError;
use crate::clock::{Clock, iso_utc};
use crate::correct::{CorrectionNote, FixNote};
use crate::track::Track;
use std::io::Write;

/// Krok's GPX extension namespace (README "Exports").
pub const KROK_NS: &str = "https://krok.dev/gpx/1";

/// `&`, `<`, `>`, `"` and `'` as entities; control characters XML 1.0 forbids are dropped.
fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => {}
            c => o.push(c),
        }
    }
    o
}

/// `{:.N}` without a trailing `-0` or superfluous zeros (`1.500` → `1.5`).
fn num(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" { "0".into() } else { s }
}

pub fn write_gpx(track: &Track, out: &mut impl Write) -> Result<(), OutputError> {
    // Every point placed before anything is written: no anchor is an error, not half a file.
    let placed: Vec<(f64, f64)> = track.points.iter().map(|p| track.lat_lon(p)).collect::<Option<_>>().ok_or(OutputError::NoAnchor("GPX"))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 16, out);
    let name = format!("krok system {}", track.system);
    let t0 = track.points.first().map_or(0.0, |p| p.t);
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<gpx version="1.1" creator="krok" xmlns="http://www.topografix.com/GPX/1/1" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xmlns:krok="{KROK_NS}" xsi:schemaLocation="http://www.topografix.com/GPX/1/1 http://www.topografix.com/GPX/1/1/gpx.xsd">"#
    )?;
    writeln!(w, "  <metadata>")?;
    writeln!(w, "    <name>{}</name>", esc(&name))?;
    if let Some(t) = track.points.first().and_then(|p| track.unix_time(p)).and_then(iso_utc) {
        writeln!(w, "    <time>{t}</time>")?;
    }
    writeln!(w, "    <extensions>")?;
    write_meta_extensions(&mut w, track, t0)?;
    writeln!(w, "    </extensions>")?;
    writeln!(w, "  </metadata>")?;
    writeln!(w, "  <trk>")?;
    writeln!(w, "    <name>{}</name>", esc(&name))?;
    writeln!(w, "    <trkseg>")?;
    let fixes = track.correction.as_ref().map_or(&[][..], |c| &c.fixes[..]);
    let mut next_fix = 0;
    let n = track.points.len();
    for (i, (p, (lat, lon))) in track.points.iter().zip(&placed).enumerate() {
        writeln!(w, r#"      <trkpt lat="{}" lon="{}">"#, num(*lat, 8), num(*lon, 8))?;
        if let Some(e) = track.elevation(p) {
            writeln!(w, "        <ele>{}</ele>", num(e, 2))?;
        }
        if let Some(t) = track.unix_time(p).and_then(iso_utc) {
            writeln!(w, "        <time>{t}</time>")?;
        }
        writeln!(w, "        <extensions>")?;
        writeln!(w, "          <krok:relative_time_s>{}</krok:relative_time_s>", num(p.t - t0, 3))?;
        if let Some(u) = p.up_m {
            writeln!(w, "          <krok:up_m>{}</krok:up_m>", num(u, 3))?;
        }
        if let Some(f) = p.floor {
            writeln!(w, "          <krok:floor>{f}</krok:floor>")?;
        }
        writeln!(w, "          <krok:heading_deg>{}</krok:heading_deg>", num(p.heading_deg, 2))?;
        if let Some(l) = p.step_length_m {
            writeln!(w, "          <krok:step_length_m>{}</krok:step_length_m>", num(l, 3))?;
        }
        // The fixes that arrived since the previous point (the first point takes those
        // before it, the last those after).
        let end = if i + 1 == n { fixes.len() } else { next_fix + fixes[next_fix..].partition_point(|f| f.t <= p.t) };
        for f in &fixes[next_fix..end] {
            write_fix(&mut w, f, t0)?;
        }
        next_fix = end;
        writeln!(w, "        </extensions>")?;
        writeln!(w, "      </trkpt>")?;
    }
    writeln!(w, "    </trkseg>")?;
    writeln!(w, "  </trk>")?;
    writeln!(w, "</gpx>")?;
    w.flush()?;
    Ok(())
}

/// What the whole track is: its time base, elevation source, declination, correction.
fn write_meta_extensions(w: &mut impl Write, track: &Track, t0: f64) -> std::io::Result<()> {
    writeln!(w, "      <krok:system>{}</krok:system>", track.system)?;
    writeln!(w, "      <krok:time_source>{}</krok:time_source>", track.clock.source_name())?;
    writeln!(w, "      <krok:log_clock_start_s>{}</krok:log_clock_start_s>", num(t0, 3))?;
    match track.clock {
        Clock::Offset { offset_s, .. } => writeln!(w, "      <krok:clock_unix_offset_s>{}</krok:clock_unix_offset_s>", num(offset_s, 3))?,
        Clock::Relative => writeln!(
            w,
            "      <krok:note>{}</krok:note>",
            esc("The log's clock has no known UTC: points have no <time>; krok:relative_time_s is seconds since the first point on the log's own clock.")
        )?,
        Clock::Unix => {}
    }
    match track.start_altitude {
        Some(a) if track.points.first().is_some_and(|p| p.up_m.is_some()) => {
            writeln!(w, "      <krok:ele_source>{}</krok:ele_source>", a.source.name())?;
            writeln!(w, "      <krok:start_alt_m>{}</krok:start_alt_m>", num(a.m, 2))?;
        }
        _ => writeln!(
            w,
            "      <krok:note>{}</krok:note>",
            esc("No absolute altitude (a start altitude and a barometer are both needed): no <ele>; krok:up_m is the barometric height relative to the start.")
        )?,
    }
    if let Some(d) = track.declination_deg {
        writeln!(w, "      <krok:declination_deg>{}</krok:declination_deg>", num(d, 3))?;
    }
    if let Some(c) = &track.correction {
        write_correction(w, c)?;
    }
    Ok(())
}

fn write_correction(w: &mut impl Write, c: &CorrectionNote) -> std::io::Result<()> {
    use crate::correct::FixSource::{Gnss, Wifi};
    writeln!(w, "      <krok:strategy>{}</krok:strategy>", esc(c.strategy.name()))?;
    let (gu, gr) = c.counts(Gnss);
    let (wu, wr) = c.counts(Wifi);
    writeln!(w, r#"      <krok:fixes gnss_used="{gu}" gnss_rejected="{gr}" wifi_used="{wu}" wifi_rejected="{wr}"/>"#)
}

fn write_fix(w: &mut impl Write, f: &FixNote, t0: f64) -> std::io::Result<()> {
    let reason = f.reason.as_deref().map_or(String::new(), |r| format!(r#" reason="{}""#, esc(r)));
    writeln!(w, r#"          <krok:fix source="{}" relative_time_s="{}" used="{}"{reason}/>"#, f.source.name(), num(f.t - t0, 3), f.used)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_and_numbers_are_short() {
        assert_eq!(esc(r#"a<b>&"c'"#), "a&lt;b&gt;&amp;&quot;c&apos;");
        assert_eq!(esc("x\u{1}y"), "xy");
        assert_eq!(num(1.5, 3), "1.5");
        assert_eq!(num(-0.0001, 3), "0");
        assert_eq!(num(12.0, 2), "12");
    }
}
