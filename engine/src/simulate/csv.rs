//! Fast CSV row formatting: fixed decimals without `format!` (a 1-hour log has ~2 M rows).

/// Append `v` with exactly `decimals` decimals (≤ 9). Non-finite values become an empty cell
/// ("unknown" in the native format).
pub(crate) fn push_fixed(out: &mut String, v: f64, decimals: u32) {
    const POW: [f64; 10] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
    let d = decimals.min(9);
    let scaled = (v * POW[d as usize]).round();
    if !scaled.is_finite() || scaled.abs() >= 9.0e18 {
        return;
    }
    let mut r = scaled as i64;
    if r < 0 {
        out.push('-');
        r = -r;
    }
    let p = 10i64.pow(d);
    push_u64(out, (r / p) as u64);
    if d > 0 {
        out.push('.');
        let frac = (r % p) as u64;
        let mut buf = [b'0'; 9];
        let mut f = frac;
        for i in (0..d as usize).rev() {
            buf[i] = b'0' + (f % 10) as u8;
            f /= 10;
        }
        // Only ASCII digits were written.
        out.push_str(std::str::from_utf8(&buf[..d as usize]).unwrap_or(""));
    }
}

pub(crate) fn push_u64(out: &mut String, mut v: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.push_str(std::str::from_utf8(&buf[i..]).unwrap_or(""));
}

pub(crate) fn push_i64(out: &mut String, v: i64) {
    if v < 0 {
        out.push('-');
    }
    push_u64(out, v.unsigned_abs());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_formatting_matches_std() {
        for &(v, d) in &[(0.0, 3), (-0.0004, 3), (9.855, 4), (-12.5, 1), (123456.789012, 6), (1e-9, 9)] {
            let mut s = String::new();
            push_fixed(&mut s, v, d);
            let want = format!("{:.*}", d as usize, v);
            // std prints "-0.000" for tiny negatives; the value is the same number.
            let want = if want.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') { want.trim_start_matches('-').to_string() } else { want };
            assert_eq!(s, want, "{v} with {d} decimals");
        }
        let mut s = String::new();
        push_fixed(&mut s, f64::NAN, 3);
        assert_eq!(s, "");
        push_i64(&mut s, -1_493_893_267_000_000_001);
        assert_eq!(s, "-1493893267000000001");
    }
}
