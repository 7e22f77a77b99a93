//! `fmuResourceLocation`: a `file:` URI (`file:///path`, `file:/path`, `file://localhost/path`,
//! percent-encoded) turned into a directory path.

use std::path::PathBuf;

use url::Url;

/// The local directory a resource location URI names.
pub fn resource_directory(location: &str) -> Result<PathBuf, String> {
    let url = Url::parse(location)
        .map_err(|e| format!("resource location {location:?} is not a URI: {e}"))?;
    if url.scheme() != "file" {
        return Err(format!("resource location {location:?} is not a file: URI"));
    }
    url.to_file_path()
        .map_err(|()| format!("resource location {location:?} names no local path"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_forms_masters_send() {
        for (uri, path) in [
            ("file:///tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file:/tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file://localhost/tmp/fmu/resources", "/tmp/fmu/resources"),
            ("file:///tmp/my%20fmu/resources/", "/tmp/my fmu/resources/"),
            ("file:///tmp/my fmu/resources", "/tmp/my fmu/resources"),
        ] {
            assert_eq!(resource_directory(uri), Ok(PathBuf::from(path)), "{uri}");
        }
    }

    #[test]
    fn refuses_what_is_not_a_local_file() {
        assert!(resource_directory("http://example.org/r").is_err());
        assert!(resource_directory("/tmp/plain/path").is_err());
        assert!(resource_directory("file://remotehost/tmp").is_err());
    }
}
