//! Telling the format from content: each file's first lines are sniffed; names only say
//! which sensor a folder format's file holds.

use super::lines::{Lines, is_blank, split_csv, trim};
use super::{IngestError, LogFile};
use crate::session::Format;

/// How far into a file sniffing looks (a GnssLogger header is ~30 lines, MSFT ~10).
const SNIFF_LINES: usize = 200;

const IPIN_TAGS: [&[u8]; 21] = [
    b"ACCE", b"GYRO", b"MAGN", b"AHRS", b"PRES", b"GNSS", b"WIFI", b"BLE4", b"POSI", b"LIGH", b"PROX", b"SOUN", b"HUMI", b"TEMP", b"BLUE", b"RFID", b"IMUX",
    b"IMUL", b"IMUI", b"GSBS", b"GOBJ",
];

pub(crate) const GNSSLOGGER_TYPES: [&[u8]; 14] = [
    b"Raw",
    b"Fix",
    b"Status",
    b"Agc",
    b"Nav",
    b"Accel",
    b"Gyro",
    b"Mag",
    b"UncalAccel",
    b"UncalGyro",
    b"UncalMag",
    b"OrientationDeg",
    b"GameRotationVector",
    b"RotationVector",
];

/// The format one file's content looks like, if any.
pub(crate) fn sniff(data: &[u8]) -> Option<Format> {
    // Senslogs files open with their own name, which no CSV rule below would take.
    if super::humolire::sniff(data) {
        return Some(Format::Humolire);
    }
    let mut fields = Vec::new();
    for (seen, (_, line)) in Lines::new(data).enumerate() {
        if seen >= SNIFF_LINES {
            break;
        }
        let line = trim(line);
        if line.is_empty() || is_blank(line, b',') {
            continue;
        }
        // Header/comment lines.
        if let Some(rest) = line.strip_prefix(b"#") {
            let rest = trim(rest);
            if rest.starts_with(b"startTime:") || rest.starts_with(b"SiteID:") {
                return Some(Format::Msft);
            }
            if rest.starts_with(b"Header Description") || rest.starts_with(b"Version: v") {
                return Some(Format::Gnsslogger);
            }
            if let Some(i) = rest.iter().position(|&b| b == b',')
                && GNSSLOGGER_TYPES.contains(&&rest[..i])
            {
                return Some(Format::Gnsslogger);
            }
            continue;
        }
        if line.starts_with(b"%") {
            if memchr::memmem::find(line, b"GetSensorData").is_some() {
                return Some(Format::Ipin);
            }
            continue;
        }
        // MSFT data: unix_ms<TAB>TYPE_…
        if let Some(i) = memchr::memchr(b'\t', line)
            && i > 0
            && line[..i].iter().all(u8::is_ascii_digit)
            && line[i + 1..].starts_with(b"TYPE_")
        {
            return Some(Format::Msft);
        }
        // IPIN data: TAG;number;…
        if line.len() > 5 && line[4] == b';' && IPIN_TAGS.contains(&&line[..4]) {
            return Some(Format::Ipin);
        }
        // GnssLogger data: Type,number,…
        if let Some(i) = memchr::memchr(b',', line)
            && GNSSLOGGER_TYPES.contains(&&line[..i])
        {
            return Some(Format::Gnsslogger);
        }
        if super::oxford::sniff_line(line) {
            return Some(Format::Oxford);
        }
        // CSV with a header row: the first non-blank line decides.
        split_csv(line, b',', &mut fields);
        let has = |n: &str| fields.iter().any(|f| trim(f).eq_ignore_ascii_case(n.as_bytes()));
        if has("timestamp_ns") {
            return Some(Format::Native);
        }
        if (has("time") && has("seconds_elapsed")) || (has("version") && has("device name")) {
            return Some(Format::Sensorlogger);
        }
        return None;
    }
    None
}

fn is_folder_format(f: Format) -> bool {
    matches!(f, Format::Native | Format::Sensorlogger | Format::Oxford | Format::Humolire)
}

/// What to parse: the format and the indices of the files that hold it.
pub(crate) struct Detected {
    pub(crate) format: Format,
    pub(crate) files: Vec<usize>,
}

pub(crate) const LOOKED_FOR: &str = "looked for MSFT path lines (`unix_ms<TAB>TYPE_…`), IPIN GetSensorData lines \
(`% … GetSensorData` header, `ACCE;…`), GnssLogger records (`# Header Description`, `# Fix,…`, `Fix,…`), native CSV \
files (a `timestamp_ns` header column), Sensor Logger CSV files (a `time,seconds_elapsed` header), Oxford Step Counter \
files (headerless `timestamp_ns,accuracy,x,y,z` / `timestamp_ns,left,right`) and HuMoLiRe Senslogs files \
(`accelerometer-calibrated.txt`, `keypoints.json`, `record.properties`)";

/// Pick the format of the input. Folder formats take every file (their parsers skip and
/// count the files they do not know); a single-file format takes its one file.
pub(crate) fn detect(files: &[LogFile<'_>]) -> Result<Detected, IngestError> {
    let kinds: Vec<Option<Format>> = files.iter().map(|f| sniff(&f.data)).collect();
    let count = |fmt: Format| kinds.iter().filter(|k| **k == Some(fmt)).count();
    let (native, sl, hm) = (count(Format::Native), count(Format::Sensorlogger), count(Format::Humolire));
    if native + sl + hm == 0 && count(Format::Oxford) > 0 {
        return Ok(Detected { format: Format::Oxford, files: (0..files.len()).collect() });
    }
    if native + sl + hm > 0 {
        // A folder log; if several kinds appear, the one with more files wins (the others'
        // files are then skipped as unknown).
        let format = if native >= sl.max(hm) {
            Format::Native
        } else if sl >= hm {
            Format::Sensorlogger
        } else {
            Format::Humolire
        };
        return Ok(Detected { format, files: (0..files.len()).collect() });
    }
    let singles: Vec<usize> = (0..files.len()).filter(|&i| kinds[i].is_some_and(|k| !is_folder_format(k))).collect();
    match singles.as_slice() {
        [] => {
            let names: Vec<&str> = files.iter().map(|f| f.name.as_str()).collect();
            let what = if files.iter().all(|f| f.data.iter().all(u8::is_ascii_whitespace)) {
                "the input is empty".to_string()
            } else {
                format!("nothing recognisable in {}", names.join(", "))
            };
            Err(IngestError::UnknownFormat(format!("{what}; {LOOKED_FOR}")))
        }
        [i] => Ok(Detected { format: kinds[*i].unwrap_or(Format::Msft), files: vec![*i] }),
        many => {
            let names: Vec<String> = many.iter().map(|&i| format!("{} ({})", files[i].name, kinds[i].map_or("?", Format::name))).collect();
            Err(IngestError::Invalid { file: names.join(", "), reason: format!("the input holds {} separate logs; give one log at a time", many.len()) })
        }
    }
}

/// A native file name `YYYY-MM-DD--HH-MM-SS-SENSORNAME.csv` split into (prefix, sensor),
/// from the file's base name (folders in a zip are fine).
pub(crate) fn native_name(path: &str) -> Option<(&str, &str)> {
    let base = path.rsplit(['/', '\\']).next().unwrap_or(path);
    let stem = base.len().checked_sub(4).filter(|&n| base.is_char_boundary(n) && base[n..].eq_ignore_ascii_case(".csv"))?;
    let stem = &base[..stem];
    let b = stem.as_bytes();
    // 0123456789012345678901
    // 2017-05-04--10-21-07-x
    if b.len() < 22 {
        return None;
    }
    let digits = [0, 1, 2, 3, 5, 6, 8, 9, 12, 13, 15, 16, 18, 19];
    let dashes = [4, 7, 10, 11, 14, 17, 20];
    if digits.iter().all(|&i| b[i].is_ascii_digit()) && dashes.iter().all(|&i| b[i] == b'-') { Some((&stem[..20], &stem[21..])) } else { None }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sniffs_each_format_from_its_first_lines() {
        assert_eq!(sniff(b"#\tstartTime:1574559495255\n1574559495260\tTYPE_DIST1\t1\t2\t3\n"), Some(Format::Msft));
        assert_eq!(sniff(b"1574559495260\tTYPE_ACCELEROMETER\t1\t2\t3\t3\n"), Some(Format::Msft));
        assert_eq!(sniff(b"% LogFile created by the 'GetSensorData' App for Android.\n"), Some(Format::Ipin));
        assert_eq!(sniff(b"ACCE;0.0542;65093.5471;-1.0;8.2;6.2;3\n"), Some(Format::Ipin));
        assert_eq!(sniff(b"# \n# Header Description:\n"), Some(Format::Gnsslogger));
        assert_eq!(sniff(b"Fix,GPS,37.4,-122.1,23.6,0.0,4.2,,1699400582000\n"), Some(Format::Gnsslogger));
        assert_eq!(sniff(b"\xEF\xBB\xBFtimestamp_ns,x,y,z\n1,2,3,4\n"), Some(Format::Native));
        assert_eq!(sniff(b"time,seconds_elapsed,z,y,x\n1,0,1,2,3\n"), Some(Format::Sensorlogger));
        assert_eq!(sniff(b"version,device name,recording epoch time,platform\n"), Some(Format::Sensorlogger));
        assert_eq!(sniff(b"263239144953734,2,1.9400482,5.161789,10.162003\n"), Some(Format::Oxford));
        assert_eq!(sniff(b"hello,world\n"), None);
        assert_eq!(sniff(b"\x00\x01\x02garbage\xff"), None);
        assert_eq!(sniff(b""), None);
    }

    #[test]
    fn native_names_split_into_prefix_and_sensor() {
        assert_eq!(native_name("rec/2017-05-04--10-21-07-accelerometer.csv"), Some(("2017-05-04--10-21-07", "accelerometer")));
        assert_eq!(native_name("2017-05-04--10-21-07-truth.CSV"), Some(("2017-05-04--10-21-07", "truth")));
        assert_eq!(native_name("2017-05-04-10-21-07-accelerometer.csv"), None);
        assert_eq!(native_name("accelerometer.csv"), None);
        assert_eq!(native_name("2017-05-04--10-21-07-é.txt"), None);
    }
}
