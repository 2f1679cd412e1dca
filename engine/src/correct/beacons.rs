//! Bluetooth LE beacons as transmitters of the radio map.
//!
//! A beacon is a short-range transmitter fixed in the building, so how loud it is says where
//! the phone is as a WiFi access point does, only more locally. Phones log beacon sightings
//! one at a time (IPIN `BLE4`, MSFT `TYPE_BEACON`), not in scans, so each WiFi scan takes the
//! sightings of the `beacon_window_s` before it as more readings (a beacon seen twice keeps
//! its strongest), under the id `ble:…`. Map building and lookup both read the scans through
//! [`radio_scans`], with the map's own [`ScanFilter`], so the two always agree.

use super::radiomap::ScanFilter;
use crate::session::{BleReading, WifiReading, WifiScan};
use std::borrow::Cow;
use std::collections::BTreeMap;

/// The prefix of a beacon's id among the access points' BSSIDs.
pub const BEACON_PREFIX: &str = "ble:";

/// A beacon's id: its iBeacon identity (uuid, major, minor) where it has one, which outlives a
/// changing MAC address; else its logged id; else its MAC.
pub fn beacon_key(b: &BleReading) -> String {
    let uuid = b.uuid.as_deref().unwrap_or("").to_ascii_lowercase();
    let id = match (b.major, b.minor, &b.beacon_id) {
        (Some(major), Some(minor), _) => format!("{uuid}:{major}:{minor}"),
        (_, _, Some(id)) => format!("{uuid}:{}", id.to_ascii_lowercase()),
        _ => b.mac.to_ascii_lowercase(),
    };
    format!("{BEACON_PREFIX}{id}")
}

/// The session's WiFi scans with the beacon sightings of the `filter.beacon_window_s` before
/// each scan added (the scans as they are when the window is 0 or there are no sightings).
/// `ble` need not be in time order.
pub fn radio_scans<'a>(wifi: &'a [WifiScan], ble: &[BleReading], filter: &ScanFilter) -> Cow<'a, [WifiScan]> {
    let w = filter.beacon_window_s;
    if w.is_nan() || w <= 0.0 || ble.is_empty() || wifi.is_empty() {
        return Cow::Borrowed(wifi);
    }
    let mut seen: Vec<(f64, String, f64)> =
        ble.iter().filter(|b| b.t.is_finite() && b.rssi_dbm.is_finite()).map(|b| (b.t, beacon_key(b), b.rssi_dbm)).collect();
    seen.sort_by(|a, b| a.0.total_cmp(&b.0));
    let times: Vec<f64> = seen.iter().map(|s| s.0).collect();
    let scans = wifi
        .iter()
        .map(|scan| {
            let (from, to) = (times.partition_point(|&t| t <= scan.t - w), times.partition_point(|&t| t <= scan.t));
            let mut loudest: BTreeMap<&str, f64> = BTreeMap::new();
            for (_, key, rssi) in &seen[from..to] {
                let e = loudest.entry(key.as_str()).or_insert(*rssi);
                *e = e.max(*rssi);
            }
            let mut out = scan.clone();
            out.readings.extend(loudest.into_iter().map(|(key, rssi)| WifiReading {
                bssid: key.to_string(),
                ssid: String::new(),
                rssi_dbm: rssi,
                frequency_mhz: None,
                age_s: None,
            }));
            out
        })
        .collect();
    Cow::Owned(scans)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ble(t: f64, minor: u32, rssi: f64) -> BleReading {
        BleReading {
            t,
            mac: format!("BE:AC:00:00:00:{minor:02}"),
            uuid: Some("ABC".into()),
            major: Some(1),
            minor: Some(minor),
            rssi_dbm: rssi,
            tx_power_dbm: None,
            beacon_id: None,
        }
    }

    fn scan(t: f64) -> WifiScan {
        WifiScan { t, readings: vec![WifiReading { bssid: "aa".into(), ssid: String::new(), rssi_dbm: -60.0, frequency_mhz: None, age_s: None }] }
    }

    #[test]
    fn a_scan_takes_the_window_before_it_each_beacon_at_its_loudest() {
        let f = ScanFilter { beacon_window_s: 3.0, ..ScanFilter::default() };
        // Out of order on purpose; 0.5 s is outside the window of the scan at 4 s, 4.5 s after it.
        let sightings = [ble(2.0, 1, -80.0), ble(0.5, 1, -50.0), ble(3.5, 1, -70.0), ble(1.5, 2, -90.0), ble(4.5, 2, -60.0)];
        let scans = [scan(4.0)];
        let out = radio_scans(&scans, &sightings, &f);
        let got: Vec<(&str, f64)> = out[0].readings.iter().map(|r| (r.bssid.as_str(), r.rssi_dbm)).collect();
        assert_eq!(got, vec![("aa", -60.0), ("ble:abc:1:1", -70.0), ("ble:abc:1:2", -90.0)]);
    }

    #[test]
    fn no_window_or_no_sightings_leaves_the_scans_as_they_are() {
        let scans = [scan(4.0)];
        let off = ScanFilter { beacon_window_s: 0.0, ..ScanFilter::default() };
        assert!(matches!(radio_scans(&scans, &[ble(3.0, 1, -60.0)], &off), Cow::Borrowed(_)));
        assert!(matches!(radio_scans(&scans, &[], &ScanFilter::default()), Cow::Borrowed(_)));
    }

    #[test]
    fn a_beacon_is_known_by_its_identity_else_its_id_else_its_mac() {
        let mut b = ble(0.0, 7, -60.0);
        assert_eq!(beacon_key(&b), "ble:abc:1:7");
        (b.major, b.minor, b.beacon_id) = (None, None, Some("6CA9E5A1_9F0B11D2".into()));
        assert_eq!(beacon_key(&b), "ble:abc:6ca9e5a1_9f0b11d2");
        b.beacon_id = None;
        assert_eq!(beacon_key(&b), "ble:be:ac:00:00:00:07");
    }
}
