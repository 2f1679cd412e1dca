//! Reading floor plans for `--floor-plan` (and the plans beside MSFT logs for `krok evaluate`).

use anyhow::{Context, Result};
use krok_engine::correct::{FloorPlan, floor_info_size};
use std::path::{Path, PathBuf};

/// `W,H` in metres.
pub fn parse_size(s: &str) -> Result<(f64, f64), String> {
    let (w, h) = s.split_once(',').ok_or_else(|| format!("`{s}`: expected WIDTH,HEIGHT in metres"))?;
    let p = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(w)?, p(h)?))
}

/// Read a GeoJSON plan. Without `size`, a `floor_info.json` beside it (MSFT: `{"map_info":
/// {"width": W, "height": H}}`) says the plan is in the log's local metres of that size.
pub fn load(path: &Path, size: Option<(f64, f64)>) -> Result<FloorPlan> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let size = match size {
        Some(s) => Some(s),
        None => msft_size(&path.with_file_name("floor_info.json"))?,
    };
    FloorPlan::from_geojson(&text, size).with_context(|| path.display().to_string())
}

fn msft_size(info: &Path) -> Result<Option<(f64, f64)>> {
    let Ok(text) = std::fs::read_to_string(info) else { return Ok(None) };
    Ok(Some(floor_info_size(&text).with_context(|| info.display().to_string())?))
}

/// The plan of an MSFT log's floor: `<floor>/geojson_map.json` for a log in
/// `<floor>/path_data_files/`, or a `geojson_map.json` in the log's own folder.
pub fn beside(log: &Path) -> Option<PathBuf> {
    let dir = log.parent()?;
    [dir.join("geojson_map.json"), dir.parent()?.join("geojson_map.json")].into_iter().find(|p| p.is_file())
}
