//! Kaggle's copy of the MSFT indoor data ("Indoor Location & Navigation"), made from a real
//! MSFT path file at test time (Kaggle's files are not redistributed here): the same
//! `TYPE_` lines with the identifiers hashed into lower-case hex (WiFi ssid and bssid;
//! BEACON uuid, major, minor and mac), and, like Kaggle's test traces, the clock shifted to
//! start at 0 ms (record times, WiFi `lastseen`, the beacon's own time, the header's
//! `startTime`/`endTime`).

use sha2::{Digest, Sha256};

/// `bytes` hex digits of the SHA-256 of `s` (a stand-in for Kaggle's hash).
fn hashed(s: &str, hex_digits: usize) -> String {
    let d = Sha256::digest(s.as_bytes());
    d.iter().map(|b| format!("{b:02x}")).collect::<String>()[..hex_digits].to_string()
}

/// The Kaggle-style copy of an MSFT path file's text.
pub fn msft_as_kaggle(text: &str) -> String {
    let t0: i64 = text.lines().filter(|l| !l.starts_with('#')).filter_map(|l| l.split('\t').next()?.parse::<i64>().ok()).min().unwrap_or(0);
    let shift = |v: &str| v.parse::<i64>().map_or_else(|_| v.to_string(), |ms| (ms - t0).to_string());
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut f: Vec<String> = line.split('\t').map(str::to_string).collect();
        if line.starts_with('#') {
            for x in f.iter_mut() {
                for key in ["startTime:", "endTime:"] {
                    if let Some(v) = x.strip_prefix(key) {
                        *x = format!("{key}{}", shift(v));
                    }
                }
            }
        } else if f.len() > 1 {
            f[0] = shift(&f[0]);
            match f[1].as_str() {
                "TYPE_WIFI" if f.len() >= 7 => {
                    f[2] = hashed(&f[2], 40);
                    f[3] = hashed(&f[3], 40);
                    f[6] = shift(&f[6]);
                }
                "TYPE_BEACON" if f.len() >= 10 => {
                    f[2] = hashed(&f[2], 32);
                    f[3] = hashed(&format!("major{}", f[3]), 8);
                    f[4] = hashed(&format!("minor{}", f[4]), 8);
                    f[8] = hashed(&f[8], 40);
                    f[9] = shift(&f[9]);
                }
                _ => {}
            }
        }
        out.push_str(&f.join("\t"));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_ids_and_starts_the_clock_at_zero() {
        let msft = "#\tstartTime:1574559781435\n\
1574559781442\tTYPE_ACCELEROMETER\t1\t2\t3\t3\n\
1574559781500\tTYPE_WIFI\tcafe\t0e:74:9c:a7:b2:e4\t-52\t5785\t1574559780000\n\
1574559781600\tTYPE_BEACON\t9195B3AD-A9D0-4500-85FF-9FB0F65A5201\t0\t0\t-56\t-93\t45.0\tE0:78:A3:3D:B5:D6\t1574559781600\n";
        let k = msft_as_kaggle(msft);
        let lines: Vec<Vec<&str>> = k.lines().map(|l| l.split('\t').collect()).collect();
        assert_eq!(lines[0][1], "startTime:-7");
        assert_eq!((lines[1][0], lines[2][0], lines[2][6], lines[3][9]), ("0", "58", "-1442", "158"));
        let hex = |s: &str, n: usize| s.len() == n && s.bytes().all(|b| b.is_ascii_hexdigit());
        assert!(hex(lines[2][2], 40) && hex(lines[2][3], 40));
        assert!(hex(lines[3][2], 32) && hex(lines[3][3], 8) && hex(lines[3][4], 8) && hex(lines[3][8], 40));
        assert_ne!(lines[3][3], lines[3][4], "major 0 and minor 0 hash apart");
        assert_eq!(&lines[3][5..8], &["-56", "-93", "45.0"]);
    }
}
