//! `fmuResourceLocation` is a URI, not a path. Real masters send `file:///DIR/resources`,
//! `file:////DIR/resources` (four slashes), `file://localhost/DIR/resources`, with or without a trailing slash,
//! percent-encoded; this module turns each of them into the folder it names, and a folder into the URI a master
//! passes (for the crate's own master).

use std::path::{Path, PathBuf};

/// The folder a `file:` URI names, or why it names none.
pub fn file_uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file:")
        .ok_or_else(|| format!("'{uri}' is not a file: URI"))?;
    // After "file:" come an authority ("//", then a host: empty or localhost) and the path, or the path alone.
    let path = match rest.strip_prefix("//") {
        Some(after) if after.starts_with('/') => after.trim_start_matches('/'),
        Some(after) => match after.split_once('/') {
            Some(("localhost", path)) => path,
            Some((host, _)) => return Err(format!("'{uri}' names the host '{host}', not this machine")),
            None => return Err(format!("'{uri}' has no path")),
        },
        None => rest.trim_start_matches('/'),
    };
    let decoded = percent_decode(path).ok_or_else(|| format!("'{uri}' has a bad percent escape or is not UTF-8"))?;
    // "C:/x" is a Windows drive path; anything else is absolute from the root. A drive's colon is written as it is
    // (RFC 8089, appendix E.2), so an escaped one ("/c%3A/x", a folder named "c:" under the root) names no drive.
    let is_drive = path.len() >= 2 && path.as_bytes()[1] == b':' && path.as_bytes()[0].is_ascii_alphabetic();
    let text = if is_drive { decoded } else { format!("/{decoded}") };
    // A trailing slash names the same folder; the root stays the root ("file:/%2F" is "//": the root too).
    let trimmed = match text.trim_end_matches('/') {
        "" => "/",
        folder => folder,
    };
    Ok(PathBuf::from(trimmed))
}

fn percent_decode(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The `file:` URI of a folder, as a master passes it (three slashes, percent-encoded).
pub fn path_to_file_uri(path: &Path) -> String {
    let mut uri = String::from("file://");
    let text = path.to_string_lossy().replace('\\', "/");
    if !text.starts_with('/') {
        uri.push('/');
    }
    // Only a drive's colon stays as it is: in a path from the root, "/c:/x", it would read back as the drive C:.
    let is_drive = !text.starts_with('/');
    for byte in text.bytes() {
        match byte {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' | b'/' => uri.push(byte as char),
            b':' if is_drive => uri.push(':'),
            _ => uri.push_str(&format!("%{byte:02X}")),
        }
    }
    uri
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_real_masters_send_names_the_folder() {
        let want = Path::new("/models/plant/resources");
        for uri in [
            "file:///models/plant/resources",
            "file:////models/plant/resources",
            "file:///models/plant/resources/",
            "file://localhost/models/plant/resources",
            "file:/models/plant/resources",
        ] {
            assert_eq!(file_uri_to_path(uri).as_deref(), Ok(want), "{uri}");
        }
        assert_eq!(
            file_uri_to_path("file:///C:/My%20Models/plant%E2%82%AC/resources").as_deref(),
            Ok(Path::new("C:/My Models/plant€/resources"))
        );
    }

    #[test]
    fn what_names_no_folder_here_is_refused_with_the_reason() {
        for (uri, why) in [
            ("http://example.org/resources", "not a file: URI"),
            ("/models/plant/resources", "not a file: URI"),
            ("file://server/share/resources", "host 'server'"),
            ("file:///a%2", "percent escape"),
            ("file:///a%ff", "not UTF-8"),
        ] {
            let error = file_uri_to_path(uri).unwrap_err();
            assert!(error.contains(why), "{uri}: {error}");
        }
    }

    #[test]
    fn a_folder_goes_to_its_uri_and_back() {
        let folder = Path::new("/models/a b/résources");
        let uri = path_to_file_uri(folder);
        assert_eq!(uri, "file:///models/a%20b/r%C3%A9sources");
        assert_eq!(file_uri_to_path(&uri).as_deref(), Ok(folder));
        // A folder named like a drive under the root is no drive (found by the `uri` fuzz target: "//e:/x" came
        // back as the drive E:), and a drive stays one.
        for folder in ["/c:/resources", "//e://localhost/x", "/a:b/c", "C:/My Models/resources"] {
            let uri = path_to_file_uri(Path::new(folder));
            assert_eq!(file_uri_to_path(&uri).as_deref(), Ok(Path::new(folder)), "{folder} -> {uri}");
        }
        assert_eq!(file_uri_to_path("file:///c%3A/x").as_deref(), Ok(Path::new("/c:/x")));
        // The root, however many slashes name it (found by the fuzz target: "file:/%2f" named no folder at all).
        for uri in ["file:///", "file:/%2f", "file:////", "file:/"] {
            assert_eq!(file_uri_to_path(uri).as_deref(), Ok(Path::new("/")), "{uri}");
        }
    }
}
