//! Reading a log from disk: as the engine's input (for replay) or as one upload body (a
//! folder is zipped in memory, since the server takes one body per log).

use krok_engine::ingest::{LogFile, LogInput};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("reading {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}: the folder holds no files")]
    EmptyFolder(PathBuf),
    #[error("zipping {path}: {reason}")]
    Zip { path: PathBuf, reason: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LogError + '_ {
    move |e| LogError::Io { path: path.into(), source: e }
}

/// The files of a folder, recursively, as (name relative to the folder with `/`, bytes),
/// sorted by name so the zip (and so the upload) is the same every time.
fn folder_files(dir: &Path) -> Result<Vec<(String, Vec<u8>)>, LogError> {
    let mut out = Vec::new();
    let mut stack = vec![(dir.to_path_buf(), String::new())];
    while let Some((d, prefix)) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(io(&d))? {
            let entry = entry.map_err(io(&d))?;
            let p = entry.path();
            let name = format!("{prefix}{}", entry.file_name().to_string_lossy());
            let ft = entry.file_type().map_err(io(&p))?;
            if ft.is_dir() {
                stack.push((p, format!("{name}/")));
            } else if p.is_file() {
                let data = std::fs::read(&p).map_err(io(&p))?;
                out.push((name, data));
            }
        }
    }
    if out.is_empty() {
        return Err(LogError::EmptyFolder(dir.into()));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// A log as the engine reads it: a file (text, .gz, .zip) or a folder's files.
pub fn read_input(path: &Path) -> Result<LogInput<'static>, LogError> {
    if path.is_dir() {
        let files = folder_files(path)?.into_iter().map(|(name, data)| LogFile { name, data: data.into() }).collect();
        Ok(LogInput { files })
    } else {
        let data = std::fs::read(path).map_err(io(path))?;
        Ok(LogInput::single(file_name(path), data))
    }
}

fn file_name(path: &Path) -> String {
    let path = path.components().as_path();
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// One upload body.
#[derive(Debug, Clone, PartialEq)]
pub struct UploadBody {
    pub data: Vec<u8>,
    pub content_type: &'static str,
    /// The file's name; a folder's name with `.zip`.
    pub name: String,
}

/// The bytes to upload for a log: a file as it is, a folder as a zip built in memory.
pub fn read_upload(path: &Path) -> Result<UploadBody, LogError> {
    if path.is_dir() {
        let files = folder_files(path)?;
        let data = zip_files(&files).map_err(|e| LogError::Zip { path: path.into(), reason: e.to_string() })?;
        return Ok(UploadBody { data, content_type: "application/zip", name: format!("{}.zip", file_name(path)) });
    }
    let data = std::fs::read(path).map_err(io(path))?;
    Ok(UploadBody { content_type: sniff_content_type(&data), data, name: file_name(path) })
}

/// The content type from the bytes themselves (the server detects the format from content
/// too; this only labels the body honestly).
pub fn sniff_content_type(data: &[u8]) -> &'static str {
    if data.starts_with(b"PK\x03\x04") || data.starts_with(b"PK\x05\x06") {
        "application/zip"
    } else if data.starts_with(&[0x1f, 0x8b]) {
        "application/gzip"
    } else {
        "text/plain"
    }
}

fn zip_files(files: &[(String, Vec<u8>)]) -> Result<Vec<u8>, zip::result::ZipError> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    for (name, data) in files {
        w.start_file(name.as_str(), opts)?;
        w.write_all(data)?;
    }
    Ok(w.finish()?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_zips_with_every_file_and_reads_back() {
        let d = krok_testdata::scratch("client-zip");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("b.csv"), b"2,3\n").unwrap();
        std::fs::write(d.join("a.csv"), b"1,2\n").unwrap();
        std::fs::write(d.join("sub/c.csv"), b"x").unwrap();
        let up = read_upload(&d).unwrap();
        assert_eq!(up.content_type, "application/zip");
        let mut z = zip::ZipArchive::new(std::io::Cursor::new(up.data)).unwrap();
        let names: Vec<String> = (0..z.len()).map(|i| z.by_index(i).unwrap().name().to_string()).collect();
        assert_eq!(names, ["a.csv", "b.csv", "sub/c.csv"]);
        let mut s = String::new();
        std::io::Read::read_to_string(&mut z.by_name("b.csv").unwrap(), &mut s).unwrap();
        assert_eq!(s, "2,3\n");
        let input = read_input(&d).unwrap();
        assert_eq!(input.files.len(), 3);
    }

    #[test]
    fn empty_folder_and_missing_file_are_errors() {
        let d = krok_testdata::scratch("client-empty");
        assert!(matches!(read_upload(&d), Err(LogError::EmptyFolder(_))));
        assert!(matches!(read_upload(&d.join("nope")), Err(LogError::Io { .. })));
    }

    #[test]
    fn content_type_is_sniffed() {
        assert_eq!(sniff_content_type(b"PK\x03\x04rest"), "application/zip");
        assert_eq!(sniff_content_type(&[0x1f, 0x8b, 8]), "application/gzip");
        assert_eq!(sniff_content_type(b"#\tTYPE"), "text/plain");
    }
}
